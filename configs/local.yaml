# The laptop / two-core default. Only fields that differ from the dataclass defaults
# (dextog_dist/config.py) belong here.
run_dir: runs/local
hand:
  name: shadow
