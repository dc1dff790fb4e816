# A Ray cluster of GPU nodes (see cluster/): join the running cluster, the whole benchmark set,
# more actors per role with GPUs for the samplers and the learner.
#   ray job submit --working-dir . -- python -m dextog_dist.loop --config configs/cluster.yaml
# The run folder (store segments, checkpoints, policies, the exported dataset, the report) must be
# on storage every node mounts at the same path: the store, the learners and the driver write it
# from whichever node they run on, and a store restarted on another node replays its segments
# from there. cluster/ray-cluster.yaml mounts an EFS volume and cluster/rayjob.yaml a
# ReadWriteMany volume at /shared; change both (and this line) together.
run_dir: /shared/dextog/runs/cluster
loop:
  ray_address: auto
  per_family: 16
  analytic_per_object: 512
  rounds: 5
  samples_per_task: 2048
  train_epochs: 50
  max_pending: 8192
  # Custom resources place each role on its node type (declared in both cluster files):
  # samplers and the learner on GPU nodes, verifiers (physics, CPU only) on CPU nodes, the
  # store and the policy learner on the head.
  samplers: {count: 8, num_cpus: 4, num_gpus: 1, resources: {sampler: 1}}
  verifiers: {count: 32, num_cpus: 2, num_gpus: 0, resources: {verifier: 1}}
  learner: {count: 1, num_cpus: 8, num_gpus: 1, resources: {learner: 1}}
  policy_learner: {count: 1, num_cpus: 8, num_gpus: 0, resources: {head: 1}}
  ppo_frames_per_round: 200000  # per task and round, over ppo.workers env processes
  store: {count: 1, num_cpus: 1, num_gpus: 0, resources: {head: 1}}
ppo:
  workers: 8  # env processes of the policy learner's collection
diffusion:
  object_points: 2048
  epochs: 200
