# Ray cluster launcher (ray up cluster/ray-cluster.yaml) for the closed loop on AWS GPU nodes.
# Edit region, instance types, the image and the EFS file system to your account; the head runs
# the driver, the store and the policy learner, GPU workers run samplers and the learner, CPU
# workers run verifiers (physics). Each node type declares the custom resources the roles of
# configs/cluster.yaml ask for (tests/test_cluster_files.py checks that every role fits, all at once).
# Then: ray job submit --working-dir . -- python -m dextog_dist.loop --config configs/cluster.yaml
cluster_name: dextog
max_workers: 13
provider:
  type: aws
  region: us-west-2
docker:
  # Built from cluster/Dockerfile (the project and its pinned dependencies) and pushed to your registry.
  image: REGISTRY/dextog-dist:0.1.0
  container_name: ray_container
  # The run folder (configs/cluster.yaml run_dir) on the EFS volume every node mounts.
  run_options: ["--volume=/shared:/shared"]
# Every host mounts the shared file system before its container starts.
initialization_commands:
  - sudo mkdir -p /shared && (mountpoint -q /shared || sudo mount -t nfs4 -o nfsvers=4.1 fs-EDITME.efs.us-west-2.amazonaws.com:/ /shared)
available_node_types:
  head:
    node_config: {InstanceType: m6i.4xlarge}
    resources: {CPU: 16, GPU: 0, head: 2}
  gpu_worker:
    min_workers: 0
    max_workers: 9
    node_config: {InstanceType: g5.2xlarge}
    resources: {CPU: 8, GPU: 1, sampler: 1, learner: 1}
  cpu_worker:
    min_workers: 0
    max_workers: 4
    node_config: {InstanceType: c6i.16xlarge}
    resources: {CPU: 64, GPU: 0, verifier: 32}
head_node_type: head
