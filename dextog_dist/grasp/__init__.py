"""Grasps: the pose representation (and, with later issues, energies, synthesis and metrics)."""
