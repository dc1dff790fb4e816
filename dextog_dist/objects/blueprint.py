"""What a procedural object is before it is written to disk: links of convex pieces, one joint,
labelled parts, and the shape parameters it was drawn from.

Conventions (every family): base frame z up, the object resting on the ground plane z = 0 in its
natural placement, origin under the footprint centre; lengths in metres (parameters are drawn
and recorded in millimetres, the unit product sheets use). The joint's q = 0 is the rest state
and ``theta = clip(q / q_one, 0, 1)`` is the paper's normalised joint value.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

BASE = "base"


@dataclass(frozen=True)
class Piece:
    part: str  # semantic part ("arm", "cap", "trigger", ...)
    mesh: object  # convex trimesh.Trimesh in its link's frame


@dataclass(frozen=True)
class JointDef:
    type: str  # "revolute" | "prismatic"
    child: str  # the moving link (its parent is the base)
    origin: tuple[float, float, float]  # child link frame in the base frame (no rotation)
    axis: tuple[float, float, float]  # unit, positive q = the task's motion
    upper: float  # rad or m; lower is 0 (rest)
    q_one: float  # q at which theta reaches 1
    damping: float = 0.05
    stiffness: float = 0.0  # a return spring (stapler, pump, pen button, trigger)


@dataclass(frozen=True)
class SurfaceLabel:
    """A labelled surface: faces of ``link``'s pieces of ``part`` facing ``direction``."""

    name: str
    link: str
    part: str
    direction: tuple[float, float, float] | None  # None: every face of the part
    min_cos: float = 0.8


@dataclass(frozen=True)
class PointLabel:
    name: str
    link: str
    position: tuple[float, float, float]  # in the link frame


@dataclass
class Blueprint:
    family: str
    seed: int
    params_mm: dict[str, float]
    links: dict[str, list[Piece]]  # BASE first
    joint: JointDef
    surfaces: list[SurfaceLabel]
    points: list[PointLabel] = field(default_factory=list)
    mass_kg: float = 0.3

    @property
    def object_id(self) -> str:
        return f"{self.family}_{self.seed:03d}"

    def placed(self, R: np.ndarray) -> "Blueprint":
        """The same object turned by the rotation R (3x3, about the base origin), then moved so
        it rests on z = 0 with the origin under its footprint centre again: another natural
        placement (a stapler on its side). Link frames keep the base's orientation, so every
        piece, the joint axis, the label directions and point labels turn by R; the child's
        origin turns and moves with the base."""
        import dataclasses

        R = np.asarray(R, dtype=float)
        T = np.eye(4)
        T[:3, :3] = R
        j = self.joint
        origin = R @ np.asarray(j.origin)
        turned = {link: [Piece(p.part, p.mesh.copy().apply_transform(T)) for p in pieces]
                  for link, pieces in self.links.items()}
        verts = np.concatenate([p.mesh.vertices + (0.0 if link == BASE else origin)
                                for link, pieces in turned.items() for p in pieces])
        lo, hi = verts.min(0), verts.max(0)
        shift = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
        S = np.eye(4)
        S[:3, 3] = shift
        turned[BASE] = [Piece(p.part, p.mesh.apply_transform(S)) for p in turned[BASE]]
        base_shift = {BASE: shift, j.child: np.zeros(3)}
        return dataclasses.replace(
            self, links=turned,
            joint=dataclasses.replace(j, origin=tuple(float(v) for v in origin + shift),
                                      axis=tuple(float(v) for v in R @ np.asarray(j.axis))),
            surfaces=[dataclasses.replace(s, direction=None if s.direction is None
                                          else tuple(float(v) for v in R @ np.asarray(s.direction)))
                      for s in self.surfaces],
            points=[dataclasses.replace(pl, position=tuple(float(v) for v in R @ np.asarray(pl.position)
                                                           + base_shift[pl.link]))
                    for pl in self.points])


class ParamSpace:
    """Named parameter ranges in millimetres (or unitless/degrees where a name says so)."""

    def __init__(self, ranges: dict[str, tuple[float, float]], choices: dict[str, tuple] | None = None):
        self.ranges = ranges
        self.choices = choices or {}

    def sample(self, seed: int, family: str) -> dict[str, float]:
        # A family-specific stream so stapler 3 and pen 3 do not share draws.
        rng = np.random.default_rng([seed, sum(map(ord, family))])
        out = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in self.ranges.items()}
        for k, options in self.choices.items():
            out[k] = options[int(rng.integers(len(options)))]
        return out

    def check(self, params: dict[str, float]) -> None:
        for k, (lo, hi) in self.ranges.items():
            if not lo <= params[k] <= hi:
                raise ValueError(f"parameter {k}={params[k]} outside [{lo}, {hi}]")
