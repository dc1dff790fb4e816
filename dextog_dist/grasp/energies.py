"""Grasp energies: pure, batched, differentiable functions, one return type each (B,).

They are the terms of the analytic synthesiser's objective (DexGraspNet's formulation):
force closure over selected contact points, contact distance, penetration both ways, hand
self-penetration, joint-limit violation and ground penetration. Each takes tensors already
computed by the hand and object models, so nothing here holds state.
"""

from __future__ import annotations

import torch

_EPS = 1e-12


def force_closure(points: torch.Tensor, normals: torch.Tensor, centre: torch.Tensor | None = None,
                  torque_length: float = 1.0) -> torch.Tensor:
    """DexGraspNet's E_fc: the norm of the net wrench of unit forces along the contact normals.

    points, normals: B,C,3 (normals pointing into the object); centre: B,3 or 3 (the object's
    reference point for torques; default the origin); torque_length scales torques to forces.
    Zero when the normal forces balance in force and in torque (a necessary condition of force
    closure with small friction).
    """
    if centre is not None:
        points = points - centre.reshape(-1, 1, 3) if centre.dim() > 1 else points - centre
    force = normals.sum(1)
    torque = torch.cross(points, normals, dim=-1).sum(1) / torque_length
    return torch.sqrt((force ** 2).sum(-1) + (torque ** 2).sum(-1) + _EPS)


def table_press(pad_normals: torch.Tensor, near: torch.Tensor) -> torch.Tensor:
    """B,F outward fingertip pad normals (world, unit) and B,F weights (1 for the pads near the
    object, 0 for the others) -> B: relu(-sum of the near pads' normal z).

    The lift test squeezes every pad along its normal; pads that point down press the object
    into the table. This is the downward part of the squeeze the near pads would apply, in unit
    forces. (It was made against the lift test's former "pressed" failures; pressing turned out
    not to tell lifting grasps from failing ones: ``sim.lift``'s docstring.)"""
    return torch.relu(-(near * pad_normals[..., 2]).sum(-1))


def part_push(pad_normals: torch.Tensor, motion: torch.Tensor, near_part: torch.Tensor) -> torch.Tensor:
    """B,F outward pad normals, B,F,3 unit directions in which the object's moving part moves at
    the fingertips as its joint leaves rest (``ObjectModel.joint_motion``), B,F weights (1 for
    the pads near the object and on the moving part) -> B: relu(net push along the motion).

    The lift test squeezes every pad along its normal. A part rests at its lower joint limit, so
    a push against the motion meets the limit (rigid), but a net push along it meets only the
    return spring: a stapler's arm then shuts under the fingers, which lose their grip as it
    goes (most "loose" stapler failures). In unit forces, like ``table_press``."""
    return torch.relu((near_part * (pad_normals * motion).sum(-1)).sum(-1))


def contact_distance(object_sdf_at_contacts: torch.Tensor) -> torch.Tensor:
    """B,C object signed distance at the selected contact points -> B: sum of |d| (m)."""
    return object_sdf_at_contacts.abs().sum(-1)


def hand_in_object(object_sdf_at_hand_points: torch.Tensor) -> torch.Tensor:
    """B,P object signed distance at hand surface points -> B: summed depth inside the object."""
    return torch.relu(-object_sdf_at_hand_points).sum(-1)


def object_in_hand(hand_sdf_at_object_points: torch.Tensor) -> torch.Tensor:
    """B,P hand signed distance at object points -> B: summed depth of object points in the hand."""
    return torch.relu(-hand_sdf_at_object_points).sum(-1)


def joint_limit_violation(qpos: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor) -> torch.Tensor:
    """B,J -> B: summed distance outside [lower, upper] (rad)."""
    return (torch.relu(qpos - upper) + torch.relu(lower - qpos)).sum(-1)


def ground_penetration(lowest_z: torch.Tensor, ground_z: float = 0.0) -> torch.Tensor:
    """B,K lowest point of each hand collision primitive (``hand.primitives.lowest_z``) -> B:
    summed depth below the ground plane z = ground_z (the table)."""
    return torch.relu(ground_z - lowest_z).sum(-1)
