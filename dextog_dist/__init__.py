"""dextog_dist: a distributed engine that learns task-oriented dexterous grasps from language.

A reimplementation of DexTOG (DexDiffu + its data engine) on torch, TorchRL, SAPIEN/ManiSkill
and Ray. The library lives here; Ray adapters live in the top-level ``actors`` package.
"""

__version__ = "0.1.0"
