"""The DexTOG paper's reported figures (its Tables I-IV and the bootstrapping paragraph), keyed
like our tables so the report can set them side by side. Figures only; they were measured on
AKB-48 objects in RFUniverse, ours on generated objects in ManiSkill/SAPIEN."""

from __future__ import annotations

TASKS = ("stapler_click", "spray_press", "spray_trigger", "cap_twist", "pen_press")

# Table I, task-agnostic grasps: (Q1, penetration cm) on seen and unseen objects.
TASK_AGNOSTIC = {
    "GraspTTA-TOG": {"seen": (0.0391, 0.832), "unseen": (0.0178, 0.923)},
    "UniDexGrasp-TOG": {"seen": (0.0734, 0.201), "unseen": (0.0698, 0.255)},
    "DexDiffu": {"seen": (0.1067, 0.410), "unseen": (0.0930, 0.385)},
}

# Table II, task-oriented success with the RL policy (share of grasps), per task.
TASK_SUCCESS = {
    "dataset (seen)": dict(zip(TASKS, (0.85, 0.57, 0.70, 0.81, 0.26))),
    "GraspTTA-TOG (seen)": dict(zip(TASKS, (0.10, 0.12, 0.00, 0.00, 0.12))),
    "DexDiffu (seen)": dict(zip(TASKS, (0.67, 0.28, 0.54, 0.73, 0.19))),
    "GraspTTA-TOG (unseen)": dict(zip(TASKS, (0.04, 0.09, 0.00, 0.00, 0.03))),
    "DexDiffu (unseen)": dict(zip(TASKS, (0.46, 0.14, 0.27, 0.41, 0.15))),
}

# Table III, ablations: (Q1, penetration cm, eta_f) on seen and unseen objects.
ABLATION = {
    "w. Emb_H": {"seen": (0.0533, 0.578, 0.06), "unseen": (0.0416, 0.588, 0.07)},
    "w.o. Emb_H + T": {"seen": (0.0664, 0.872, 0.39), "unseen": (0.0693, 0.671, 0.39)},
    "w. Emb_H + T": {"seen": (0.1067, 0.410, 0.63), "unseen": (0.0930, 0.385, 0.505)},
}

# Table IV, RL success by the data the policy was trained on.
LOOP_EFFECT = {
    "raw": dict(zip(TASKS, (0.59, 0.35, 0.05, 0.15, 0.10))),
    "rule": dict(zip(TASKS, (0.84, 0.50, 0.64, 0.79, 0.20))),
    "loop": dict(zip(TASKS, (0.85, 0.57, 0.70, 0.81, 0.26))),
}

# Bootstrapping: normalised joint variance and range, and valid grasps, first -> last iteration.
DIVERSITY = {"mean_variance": (5.6e-3, 6.4e-3), "mean_range": (0.12, 0.42), "valid": (3, 519)}
