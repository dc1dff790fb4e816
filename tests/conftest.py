"""Shared fixtures: one private asset cache per test session, hand models built once."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import pytest

# A private cache, set before any dextog_dist import resolves it: tests exercise the conversion
# itself and never read a developer's stale cache. Made only where none is set (the xdist
# workers inherit the controller's) and removed when the process that made it exits, the
# controller, which outlives its workers: each run left ~160 MB in /tmp before.
if "DEXTOG_CACHE" not in os.environ:
    os.environ["DEXTOG_CACHE"] = tempfile.mkdtemp(prefix="dextog-test-cache-")
    atexit.register(shutil.rmtree, os.environ["DEXTOG_CACHE"], ignore_errors=True)

# Ray binds to loopback only when this is set before Ray is first imported; test modules import
# Ray at collection (importorskip), before any library module could set it.
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")

HANDS = ("shadow", "allegro")


def pytest_configure(config):
    """Under pytest-xdist (the README's ``-n 2``), each worker takes its share of the cores
    for torch: two workers each running 2-thread torch on 2 cores slow each other down far more
    than the parallelism gains (torch's default is one thread per core per process)."""
    workers = os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if workers:
        import torch

        torch.set_num_threads(max(1, (os.cpu_count() or 1) // int(workers)))


def pytest_collection_modifyitems(config, items):
    """The grouped Ray tests first (a stable sort): they run on one worker, one after another,
    and are the longest stretch of the suite, so the other worker fills in beside them instead
    of idling once they start late."""
    items.sort(key=lambda item: item.get_closest_marker("xdist_group") is None)


@pytest.fixture(scope="session")
def hand_models():
    from dextog_dist.hand.model import HandModel

    cache = {}

    def get(name: str, dtype=None):
        import torch

        key = (name, dtype or torch.float32)
        if key not in cache:
            cache[key] = HandModel.from_name(name, dtype=key[1])
        return cache[key]

    return get


@pytest.fixture(scope="session")
def shadow(hand_models):
    return hand_models("shadow")


def _random_pose(hand, n: int, seed: int = 0, wrist: bool = True):
    """Random grasp poses: joints uniform in their limits, random wrist rotation and translation."""
    import torch

    g = torch.Generator().manual_seed(seed)
    lo, hi = hand.joint_lower.cpu(), hand.joint_upper.cpu()
    q = lo + (hi - lo) * torch.rand(n, hand.num_joints, generator=g, dtype=lo.dtype)
    pose = hand.reference_pose(n)
    pose.qpos = q.to(hand.device)
    if wrist:
        pose.rot6d = torch.randn(n, 6, generator=g, dtype=lo.dtype).to(hand.device)
        pose.trans = (0.1 * torch.randn(n, 3, generator=g, dtype=lo.dtype)).to(hand.device)
    return pose


@pytest.fixture(scope="session")
def random_pose():
    """``random_pose(hand, n, seed=0, wrist=True)``: joints uniform in their limits, and (with
    ``wrist``) a random wrist rotation and translation."""
    return _random_pose


@pytest.fixture(scope="session")
def objects():
    """ObjectModel per (family, seed), built once per session (SDF grids on first query)."""
    from dextog_dist.objects.model import ObjectModel

    cache = {}

    def get(family: str, seed: int = 0):
        if (family, seed) not in cache:
            cache[family, seed] = ObjectModel.generated(family, seed)
        return cache[family, seed]

    return get


@pytest.fixture(scope="session")
def thumb_at():
    """``thumb_at(hand, target B,3)``: the open hand translated so its thumb tip sits at target."""

    def make(hand, target):
        B = target.shape[0]
        pose = hand.named_pose("open", B)
        tips, _ = hand.fingertips(hand.link_poses(pose))
        pose.trans = target - tips[:, hand.finger_roles.index("thumb")]
        return pose

    return make


@pytest.fixture(scope="session")
def broken_object():
    """``broken_object(tmp_path, how)``: a copy of stapler_000 broken one way (missing_mesh,
    no_joint, parts_list, mass_zero, bad_id, bad_label, nan_vertex, concave, huge, tiny) for the
    importer's refusals."""
    return _broken_copy


def _broken_copy(tmp_path, how: str):
    import json

    from dextog_dist.objects.export import generated_object

    src = tmp_path / how
    shutil.copytree(generated_object("stapler", 0), src)
    parts = json.loads((src / "parts.json").read_text())
    if how == "missing_mesh":
        (src / "meshes" / "arm_0.obj").unlink()
    elif how == "no_joint":
        text = (src / "object.urdf").read_text().replace('type="revolute"', 'type="fixed"')
        (src / "object.urdf").write_text(text)
    elif how == "parts_list":
        parts["parts"] = list(parts["parts"].values())
    elif how == "mass_zero":
        parts["mass_kg"] = 0
    elif how == "bad_id":
        parts["id"] = "../../x"
    elif how == "bad_label":
        parts["parts"]["top_surface"]["link"] = "lever"
    elif how == "nan_vertex":
        mesh = src / "meshes" / "base_0.obj"
        lines = mesh.read_text().splitlines()
        lines[0] = "v nan 0.0 0.0"
        mesh.write_text("\n".join(lines) + "\n")
    elif how == "concave":  # an L-shaped collision piece
        import trimesh

        from dextog_dist.objects.export import obj_text

        L = trimesh.util.concatenate([trimesh.creation.box((0.1, 0.02, 0.02)),
                                      trimesh.creation.box((0.02, 0.02, 0.08)).apply_translation((0.04, 0, 0.04))])
        (src / "meshes" / "base_0.obj").write_text(obj_text(L.vertices, L.faces))
    elif how == "huge":
        for mesh in (src / "meshes").glob("*_*.obj"):
            mesh.write_text("\n".join(
                " ".join(["v"] + [f"{1000 * float(x):.3f}" for x in l.split()[1:]]) if l.startswith("v ") else l
                for l in mesh.read_text().splitlines()) + "\n")
    elif how == "tiny":
        for mesh in (src / "meshes").glob("*_*.obj"):
            mesh.write_text("\n".join(
                " ".join(["v"] + [f"{0.01 * float(x):.9f}" for x in l.split()[1:]]) if l.startswith("v ") else l
                for l in mesh.read_text().splitlines()) + "\n")
    (src / "parts.json").write_text(json.dumps(parts))
    return src


@pytest.fixture
def partnet_bottle(tmp_path):
    """``partnet_bottle(**changes)`` -> a new PartNet-Mobility-format bottle folder (``axis=``,
    ``mobility_axis=``, ``semantics=False`` break it one way); tests/objects/partnet_folders.py."""
    from tests.objects.partnet_folders import partnet_bottle_folder

    count = iter(range(1000))
    return lambda **kw: partnet_bottle_folder(tmp_path / f"bottle{next(count)}", **kw)


@pytest.fixture
def partnet_stapler(tmp_path):
    """``partnet_stapler()`` -> a PartNet-Mobility-format hinged stapler folder."""
    from tests.objects.partnet_folders import partnet_stapler_folder

    return lambda: partnet_stapler_folder(tmp_path / "stapler")
