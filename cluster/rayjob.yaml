# KubeRay RayJob: the closed loop as one job on a Kubernetes cluster with GPU nodes.
#   kubectl apply -f cluster/rayjob.yaml
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: dextog-loop
spec:
  entrypoint: python -m dextog_dist.loop --config configs/cluster.yaml
  shutdownAfterJobFinishes: true
  runtimeEnvYAML: |
    working_dir: "."
  rayClusterSpec:
    rayVersion: "2.60.0"
    headGroupSpec:
      rayStartParams: {dashboard-host: "0.0.0.0"}
      template:
        spec:
          containers:
            - name: ray-head
              image: rayproject/ray-ml:2.60.0-py311-gpu
              resources: {limits: {cpu: "8", memory: 32Gi}}
    workerGroupSpecs:
      - groupName: gpu
        replicas: 4
        rayStartParams: {}
        template:
          spec:
            containers:
              - name: ray-worker
                image: rayproject/ray-ml:2.60.0-py311-gpu
                resources: {limits: {cpu: "8", memory: 64Gi, nvidia.com/gpu: "1"}}
      - groupName: cpu
        replicas: 2
        rayStartParams: {}
        template:
          spec:
            containers:
              - name: ray-worker
                image: rayproject/ray-ml:2.60.0-py311-gpu
                resources: {limits: {cpu: "32", memory: 64Gi}}
