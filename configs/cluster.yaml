# A Ray cluster of GPU nodes (see cluster/): join the running cluster, the whole benchmark set,
# more actors per role with GPUs for the samplers and the learner.
#   ray job submit --working-dir . -- python -m dextog_dist.loop --config configs/cluster.yaml
run_dir: runs/cluster
loop:
  ray_address: auto
  per_family: 16
  analytic_per_object: 512
  rounds: 5
  samples_per_task: 2048
  train_epochs: 50
  max_pending: 8192
  samplers: {count: 8, num_cpus: 4, num_gpus: 1}
  verifiers: {count: 32, num_cpus: 2, num_gpus: 0}
  learner: {count: 1, num_cpus: 8, num_gpus: 1}
  policy_learner: {count: 1, num_cpus: 8, num_gpus: 0}
  ppo_frames_per_round: 200000  # per task and round, over ppo.workers env processes
  store: {count: 1, num_cpus: 1, num_gpus: 0}
ppo:
  workers: 8  # env processes of the policy learner's collection
diffusion:
  object_points: 2048
  epochs: 200
