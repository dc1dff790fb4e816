# The laptop / two-core default. Only fields that differ from the dataclass defaults
# (dextog_dist/config.py) belong here.
run_dir: runs/local
hand:
  name: shadow
loop:
  # Task-guided seeds (32 attempts per object and task): on two cores the paper's rule filter
  # alone (~0.1% of analytic grasps) leaves the bootstrapping nothing to start from.
  guided_per_task: 32
