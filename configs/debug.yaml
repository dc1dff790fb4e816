# Shrinks every count so the real entry points run in seconds (tests use it).
run_dir: runs/debug
hand:
  n_surface_points: 256
synthesis:
  steps: 30
  batch: 8
  accept_fc: 100.0
  accept_contact_mm: 1000.0
  accept_pen_sum_mm: 1000.0
  accept_spen_mm: 1000.0
  lift_filter: false
rules:
  cap_cm: 30.0  # every grasp passes: the debug loop must have candidates to verify
diffusion:
  object_points: 64
  hand_points: 16
  hidden: 64
  units: 1
  batch: 8
  object_clouds: 2
  sample_steps: 3
  refine_steps: 3
ppo:  # a tiny policy: the loop's PPO fit is one short batch per task and round
  frames_per_batch: 100
  minibatch: 50
  epochs: 1
  hidden: 32
verify:
  starts: 2
loop:
  ppo_frames_per_round: 100
  shipped_policies: false  # the tiny test policy above, fresh
  families: [bottle]
  tasks: [cap_twist]
  analytic_per_object: 8
  rounds: 1
  samples_per_task: 4
  train_epochs: 2
  train_min_steps: 10
eval:
  ppo_frames: 100
