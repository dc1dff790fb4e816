# Shrinks every count so the real entry points run in seconds (tests use it).
run_dir: runs/debug
hand:
  n_surface_points: 256
