# Ray cluster launcher (ray up cluster/ray-cluster.yaml) for the closed loop on AWS GPU nodes.
# Edit region, instance types and the image to your account; the head runs the driver and the
# store, GPU workers run samplers and the learner, CPU workers run verifiers (physics).
cluster_name: dextog
max_workers: 12
provider:
  type: aws
  region: us-west-2
docker:
  image: rayproject/ray-ml:2.60.0-py311-gpu
  container_name: ray_container
available_node_types:
  head:
    node_config: {InstanceType: m6i.4xlarge}
    resources: {}
  gpu_worker:
    min_workers: 0
    max_workers: 8
    node_config: {InstanceType: g5.2xlarge}
    resources: {}
  cpu_worker:
    min_workers: 0
    max_workers: 4
    node_config: {InstanceType: c6i.16xlarge}
    resources: {}
head_node_type: head
setup_commands:
  - pip install torch==2.13.0 && pip install -e ~/dextog_dist
file_mounts:
  ~/dextog_dist: .
