"""HandSpec: everything hand-specific, as data.

A second hand is a new YAML file, not new code. The spec names the asset, the root link (the
floating wrist), the grasp joints in order, joints held fixed, the fingertips with their pad
frames, the contact-candidate links and how collision meshes become analytic primitives.
Shipped specs live beside this file (``specs/<name>.yaml``).
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from dextog_dist.hand.mjcf_to_urdf import HandAssetError
from dextog_dist.io import read_document

SPEC_DIR = Path(__file__).parent / "specs"
# Finger roles used by the task rules; a hand may lack some (Allegro has no little finger).
FINGER_ROLES = ("thumb", "index", "middle", "ring", "little")


class HandSpecError(ValueError):
    """A HandSpec is malformed or names something its asset does not have."""


@dataclass(frozen=True)
class AssetSpec:
    kind: str  # "mjcf" (converted by mjcf_to_urdf) or "urdf" (used as is)
    path: str  # file path, relative to `package`'s folder when `package` is set
    package: str | None = None  # an installed package that ships the asset
    # MJCF only:
    root_body: str | None = None
    strip_prefix: str = ""
    visual_groups: tuple[int, ...] = (1,)
    collision_groups: tuple[int, ...] = (4,)

    def __post_init__(self):
        if self.kind not in ("mjcf", "urdf"):
            raise HandSpecError(f"asset.kind must be 'mjcf' or 'urdf', got {self.kind!r}")
        if self.kind == "mjcf" and not self.root_body:
            raise HandSpecError("asset.root_body is required for an MJCF asset")

    def resolve(self) -> Path:
        if self.package is None:
            p = Path(self.path).expanduser()
        else:
            found = importlib.util.find_spec(self.package)
            if found is None or not found.submodule_search_locations:
                raise HandAssetError(f"package {self.package!r} (which ships the hand asset) is not installed")
            p = Path(list(found.submodule_search_locations)[0]) / self.path
        if not p.is_file():
            raise HandAssetError(f"hand asset file not found: {p}")
        return p


@dataclass(frozen=True)
class FingerSpec:
    """A fingertip: its distal link, the pad centre point and the pad's outward normal (link frame)."""

    link: str
    tip: tuple[float, float, float]
    normal: tuple[float, float, float]


@dataclass(frozen=True)
class ContactLinkSpec:
    """Contact candidates on one link: `n` points on the side of its collision surface facing `normal`."""

    n: int
    normal: tuple[float, float, float]
    min_cos: float = 0.3  # keep surface samples whose normal is within ~72 deg of `normal`


@dataclass(frozen=True)
class HandSpec:
    name: str
    asset: AssetSpec
    root_link: str
    grasp_joints: tuple[str, ...]
    fingers: dict[str, FingerSpec]
    palm_link: str
    palm_centre: tuple[float, float, float]  # palm link frame
    palm_normal: tuple[float, float, float]  # outward from the palm's grasping side
    contact_links: dict[str, ContactLinkSpec]
    fixed_joints: dict[str, float] = field(default_factory=dict)  # held at these values
    # How a link whose collision is a mesh gets an analytic primitive: "capsule" (fit to the
    # mesh's oriented bounding box), "box" (the box itself) or "error".
    mesh_collision: str = "capsule"
    self_collision_ignore: tuple[tuple[str, str], ...] = ()
    # Named joint configurations (joint -> radians; unnamed joints at 0), e.g. "fist".
    named_poses: dict[str, dict[str, float]] = field(default_factory=dict)

    def __post_init__(self):
        if not self.grasp_joints:
            raise HandSpecError(f"hand {self.name!r}: grasp_joints is empty")
        if len(set(self.grasp_joints)) != len(self.grasp_joints):
            raise HandSpecError(f"hand {self.name!r}: grasp_joints has duplicates")
        unknown = set(self.fingers) - set(FINGER_ROLES)
        if unknown:
            raise HandSpecError(f"hand {self.name!r}: unknown finger roles {sorted(unknown)}; use {FINGER_ROLES}")
        if "thumb" not in self.fingers or "index" not in self.fingers:
            raise HandSpecError(f"hand {self.name!r}: a thumb and an index finger are required")
        if self.mesh_collision not in ("capsule", "box", "error"):
            raise HandSpecError(f"hand {self.name!r}: mesh_collision must be capsule, box or error")
        for pose, joints in self.named_poses.items():
            bad = set(joints) - set(self.grasp_joints)
            if bad:
                raise HandSpecError(f"hand {self.name!r}: named pose {pose!r} sets non-grasp joints {sorted(bad)}")
        clash = set(self.fixed_joints) & set(self.grasp_joints)
        if clash:
            raise HandSpecError(f"hand {self.name!r}: joints both fixed and grasp joints: {sorted(clash)}")

    @property
    def finger_roles(self) -> tuple[str, ...]:
        return tuple(r for r in FINGER_ROLES if r in self.fingers)

    def check_against(self, links: set[str], joints: set[str]) -> None:
        """Fail with the missing name when the spec names a link or joint the URDF lacks."""
        for j in (*self.grasp_joints, *self.fixed_joints):
            if j not in joints:
                raise HandSpecError(f"hand {self.name!r}: joint {j!r} is not in the URDF")
        named_links = [self.root_link, self.palm_link, *(f.link for f in self.fingers.values()),
                       *self.contact_links, *(l for pair in self.self_collision_ignore for l in pair)]
        for l in named_links:
            if l not in links:
                raise HandSpecError(f"hand {self.name!r}: link {l!r} is not in the URDF")
        extra = joints - set(self.grasp_joints) - set(self.fixed_joints)
        if extra:
            raise HandSpecError(f"hand {self.name!r}: movable joints neither grasp nor fixed: {sorted(extra)}")


def _vec3(v: Any, what: str) -> tuple[float, float, float]:
    try:
        out = tuple(float(x) for x in v)
    except TypeError as e:
        raise HandSpecError(f"{what}: expected three numbers, got {v!r}") from e
    if len(out) != 3:
        raise HandSpecError(f"{what}: expected three numbers, got {v!r}")
    return out  # type: ignore[return-value]


def _only(d: dict, cls, what: str) -> dict:
    allowed = {f.name for f in fields(cls)}
    bad = set(d) - allowed
    if bad:
        raise HandSpecError(f"{what}: unknown keys {sorted(bad)}; allowed: {sorted(allowed)}")
    return d


def spec_from_dict(d: dict) -> HandSpec:
    if not isinstance(d, dict):
        raise HandSpecError(f"a hand spec must be a mapping, got {type(d).__name__}")
    d = dict(_only(d, HandSpec, "hand spec"))
    from dataclasses import MISSING

    required = [f.name for f in fields(HandSpec) if f.default is MISSING and f.default_factory is MISSING]
    missing = [k for k in required if k not in d]
    if missing:
        raise HandSpecError(f"hand spec is missing the keys {missing}")
    try:
        name = d["name"]
        a = dict(_only(d.pop("asset"), AssetSpec, f"{name}.asset"))
        for k in ("visual_groups", "collision_groups"):
            if k in a:
                a[k] = tuple(int(x) for x in a[k])
        d["asset"] = AssetSpec(**a)
        d["grasp_joints"] = tuple(d["grasp_joints"])
        d["fingers"] = {
            role: FingerSpec(link=f["link"], tip=_vec3(f["tip"], f"{name}.fingers.{role}.tip"),
                             normal=_vec3(f["normal"], f"{name}.fingers.{role}.normal"))
            for role, f in d["fingers"].items()
        }
        d["palm_centre"] = _vec3(d["palm_centre"], f"{name}.palm_centre")
        d["palm_normal"] = _vec3(d["palm_normal"], f"{name}.palm_normal")
        d["contact_links"] = {
            link: ContactLinkSpec(n=int(c["n"]), normal=_vec3(c["normal"], f"{name}.contact_links.{link}"),
                                  min_cos=float(c.get("min_cos", 0.3)))
            for link, c in d["contact_links"].items()
        }
        d["fixed_joints"] = {k: float(v) for k, v in (d.get("fixed_joints") or {}).items()}
        d["self_collision_ignore"] = tuple(tuple(p) for p in d.get("self_collision_ignore") or ())
        d["named_poses"] = {k: {j: float(v) for j, v in q.items()} for k, q in (d.get("named_poses") or {}).items()}
    except KeyError as e:
        raise HandSpecError(f"hand spec is missing the key {e.args[0]!r}") from e
    return HandSpec(**d)


def load_spec(name_or_path: str | Path) -> HandSpec:
    """A shipped spec by name ("shadow", "allegro") or a YAML file path."""
    p = Path(name_or_path)
    if not p.suffix:
        p = SPEC_DIR / f"{name_or_path}.yaml"
        if not p.is_file():
            shipped = sorted(q.stem for q in SPEC_DIR.glob("*.yaml"))
            raise HandSpecError(f"unknown hand {name_or_path!r}; shipped hands: {shipped}")
    return spec_from_dict(read_document(p, HandSpecError))
