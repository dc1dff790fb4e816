"""Procedural families: determinism, parameter ranges, real-product envelopes, varied forms."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from dextog_dist.objects.blueprint import BASE
from dextog_dist.objects.export import write_object
from dextog_dist.objects.families import OVERALL_MM, PARAM_SPACES, blueprint
from tests.objects.conftest import FAMILY_NAMES


def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_same_seed_gives_byte_identical_files(tmp_path: Path, family):
    a, b, c = (write_object(blueprint(family, s), tmp_path / n) for s, n in ((4, "a"), (4, "b"), (5, "c")))
    assert _digest(a) == _digest(b)
    assert _digest(a)["parts.json"] != _digest(c)["parts.json"]
    assert {"object.urdf", "object_novisual.urdf", "parts.json"} <= set(_digest(a))


def _rest_bounds(bp) -> np.ndarray:
    import trimesh

    meshes = [p.mesh.copy().apply_translation(np.zeros(3) if link == BASE else bp.joint.origin)
              for link, ps in bp.links.items() for p in ps]
    return trimesh.util.concatenate(meshes).bounds


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_parameters_and_dimensions_stay_in_range(family):
    space = PARAM_SPACES[family]
    assert len(space.ranges) + len(space.choices) >= 8
    extents = []
    for seed in range(40):
        bp = blueprint(family, seed)
        space.check(bp.params_mm)
        lo, hi = _rest_bounds(bp)
        assert lo[2] > -1e-9, "objects rest on the ground plane z = 0"
        extents.append((hi - lo) * 1000)
    extents = np.array(extents)
    for axis, (lo, hi) in enumerate(OVERALL_MM[family]):
        assert lo <= extents[:, axis].min() and extents[:, axis].max() <= hi, (family, axis, extents[:, axis].min(),
                                                                                 extents[:, axis].max())


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_forms_vary_not_only_scale(family):
    bps = [blueprint(family, s) for s in range(16)]
    space = PARAM_SPACES[family]
    for name in space.choices:
        if len(space.choices[name]) > 1:
            assert len({bp.params_mm[name] for bp in bps}) > 1, name
    # Proportions vary: aspect ratios spread by over 5 % (a pure scaling would not spread them).
    ext = np.array([np.ptp(_rest_bounds(bp), axis=0) for bp in bps])
    ratios = ext / ext.max(1, keepdims=True)
    assert (ratios.std(0) / ratios.mean(0)).max() > 0.05


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_every_piece_is_convex_and_the_joint_starts_at_rest(family):
    bp = blueprint(family, 2)
    for pieces in bp.links.values():
        for p in pieces:
            assert p.mesh.is_convex and p.mesh.is_volume
    assert bp.joint.upper > 0 and bp.joint.q_one > 0
    assert abs(np.linalg.norm(bp.joint.axis) - 1) < 1e-9


def test_unknown_family_and_bad_seed():
    with pytest.raises(ValueError, match="unknown object family"):
        blueprint("teapot", 0)
    with pytest.raises(ValueError, match="non-negative"):
        blueprint("pen", -1)


def test_stapler_lies_on_its_side_with_reachable_top_and_bottom():
    """Turned a quarter about x: the hinge axis is vertical, the clicking surfaces face sideways
    (a hand from above can reach both), it rests on z = 0, and the turn is rigid (the same
    shape as the upright blueprint)."""
    from dextog_dist.objects.families import ON_SIDE
    from dextog_dist.objects.export import label_samples

    bp = blueprint("stapler", 2)
    np.testing.assert_allclose(bp.joint.axis, (0.0, 0.0, 1.0), atol=1e-12)
    top, _ = label_samples(bp, next(s for s in bp.surfaces if s.name == "top_surface"))
    bottom, _ = label_samples(bp, next(s for s in bp.surfaces if s.name == "bottom_surface"))
    assert [s.direction for s in bp.surfaces] == [(0.0, -1.0, 0.0), (0.0, 1.0, 0.0)]
    assert top[:, 1].mean() < bottom[:, 1].mean()  # the top faces -y, the bottom +y
    lo, hi = _rest_bounds(bp)
    assert abs(lo[2]) < 1e-9 and abs(lo[0] + hi[0]) < 1e-9 and abs(lo[1] + hi[1]) < 1e-9
    # Rigid: turning the placed object back gives the upright one's extents (y and z swap).
    up = bp.placed(ON_SIDE.T)
    np.testing.assert_allclose(np.ptp(_rest_bounds(up), axis=0), np.ptp(_rest_bounds(bp), axis=0)[[0, 2, 1]], atol=1e-9)
    assert abs(_rest_bounds(up)[0][2]) < 1e-9


def test_placed_moves_point_labels_and_joint_with_the_pieces():
    """Turning a bottle upside down: the cap centre label, the joint origin and axis turn with
    the meshes (the label stays on the cap's axis, now pointing down), and it rests on z = 0."""
    bp = blueprint("bottle", 1)
    flip = np.diag([1.0, -1.0, -1.0])  # half a turn about x
    up = bp.placed(flip)
    (label,) = [p for p in up.points if p.name == "cap_centre"]
    (before,) = [p for p in bp.points if p.name == "cap_centre"]
    np.testing.assert_allclose(up.joint.axis, (0.0, 0.0, -1.0), atol=1e-12)
    lo, hi = _rest_bounds(up)
    assert abs(lo[2]) < 1e-9
    # The cap (near the old top) is now near the ground; its centre still lies on the joint axis.
    offset = {"base": np.zeros(3)}.get(label.link, np.asarray(up.joint.origin))
    centre = np.asarray(label.position) + offset
    np.testing.assert_allclose(centre[:2], np.asarray(up.joint.origin)[:2], atol=1e-9)
    height = _rest_bounds(bp)[1][2]
    old_offset = {"base": np.zeros(3)}.get(before.link, np.asarray(bp.joint.origin))
    np.testing.assert_allclose(centre[2], height - (np.asarray(before.position) + old_offset)[2], atol=1e-9)
