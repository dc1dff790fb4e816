# The laptop / two-core default. Only fields that differ from the dataclass defaults
# (dextog_dist/config.py) belong here.
run_dir: runs/local
hand:
  name: shadow
loop:
  # Task-guided seeds (24 attempts per object and task): on two cores the paper's rule filter
  # alone (~0.1% of analytic grasps) leaves the bootstrapping nothing to start from.
  guided_per_task: 24
  # Each candidate costs 3 starts x 2 controllers (PPO labels, the scripted column beside it):
  # on two cores the loop verifies the first 5 kept samples of each (object, task) per round
  # (8 and 32 guided attempts: 17 min 46 s on 2026-12-22, docs/experiments/2026-12-12-main-job-runs.md).
  verify_per_job: 5
  ppo_frames_per_round: 1000  # per task: PPO runs on the core the DexDiffu fit leaves free
  # Both cores verify while the learners wait (the four roles' CPUs add up to loop.local_cpus).
  verifiers: {count: 2, num_cpus: 0.25}
