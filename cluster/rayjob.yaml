# KubeRay RayJob: the closed loop as one job on a Kubernetes cluster with GPU nodes.
#   kubectl apply -f cluster/rayjob.yaml
# Every pod runs the image built from cluster/Dockerfile (the project at /home/ray/dextog_dist and
# its pinned dependencies) and mounts the ReadWriteMany volume claim dextog-shared at /shared,
# where configs/cluster.yaml puts the run folder. Each group declares the custom resources the
# roles ask for; CPUs and GPUs come from the container limits.
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: dextog-loop
spec:
  # An absolute config path: the code is in the image, nothing is uploaded.
  entrypoint: python -m dextog_dist.loop --config /home/ray/dextog_dist/configs/cluster.yaml
  shutdownAfterJobFinishes: true
  rayClusterSpec:
    rayVersion: "2.61.0"
    headGroupSpec:
      rayStartParams: {dashboard-host: "0.0.0.0", resources: '"{\"head\": 2}"'}
      template:
        spec:
          containers:
            - name: ray-head
              image: REGISTRY/dextog-dist:0.1.0
              resources: {limits: {cpu: "16", memory: 64Gi}}
              volumeMounts: [{name: shared, mountPath: /shared}]
          volumes: [{name: shared, persistentVolumeClaim: {claimName: dextog-shared}}]
    workerGroupSpecs:
      - groupName: gpu
        replicas: 9
        rayStartParams: {resources: '"{\"sampler\": 1, \"learner\": 1}"'}
        template:
          spec:
            containers:
              - name: ray-worker
                image: REGISTRY/dextog-dist:0.1.0
                resources: {limits: {cpu: "8", memory: 64Gi, nvidia.com/gpu: "1"}}
                volumeMounts: [{name: shared, mountPath: /shared}]
            volumes: [{name: shared, persistentVolumeClaim: {claimName: dextog-shared}}]
      - groupName: cpu
        replicas: 2
        rayStartParams: {resources: '"{\"verifier\": 16}"'}
        template:
          spec:
            containers:
              - name: ray-worker
                image: REGISTRY/dextog-dist:0.1.0
                resources: {limits: {cpu: "32", memory: 64Gi}}
                volumeMounts: [{name: shared, mountPath: /shared}]
            volumes: [{name: shared, persistentVolumeClaim: {claimName: dextog-shared}}]
