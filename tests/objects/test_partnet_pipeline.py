"""An imported PartNet-Mobility bottle through the engine's commands by its id: synthesize,
train, generate (with --task), verify; and the penetration stored with the generated grasps
agrees with one recomputed on the collision pieces (what the simulator collides with)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

DEBUG = str(Path(__file__).parents[2] / "configs" / "debug.yaml")


def _pen_on_pieces_cm(hand, obj, cols, n: int = 8192) -> np.ndarray:
    """Penetration (cm) recomputed without the object's SDF grid or cloud: hand collision points
    against the convex pieces' face planes (exact inside), and points sampled afresh on the
    pieces' exposed surface against the hand."""
    import trimesh

    from dextog_dist.objects.sdf import convex_planes, inside_convex
    from dextog_dist.pose import GraspPose

    rest = {l: np.zeros(3) if l == "base" else np.asarray(obj.joint.origin) for l in obj.links}
    pieces = [m.copy().apply_translation(rest[l]) for l in obj.links for m in obj.pieces[l]]
    planes = [convex_planes(m) for m in pieces]
    union = trimesh.util.concatenate(pieces)
    pts, face = trimesh.sample.sample_surface(union, 4 * n, seed=123)
    pts = np.asarray(pts)
    pts = pts[~inside_convex(pts + 2e-4 * np.asarray(union.face_normals)[face], planes)][:n]
    pose = GraspPose.from_matrix(torch.as_tensor(cols["rot"]), torch.as_tensor(cols["trans"]),
                                 torch.as_tensor(cols["qpos"]))
    lp = hand.link_poses(pose)
    with torch.no_grad():
        obj_in_hand = torch.relu(-hand.signed_distance(torch.as_tensor(pts, dtype=torch.float32), lp)).amax(-1).numpy()
        hp = hand.collision_points(lp).double().numpy()
    depth = np.zeros(hp.shape[:2])
    for nrm, off, _, _ in planes:  # inside a piece: the distance to its nearest face plane
        d = np.max(hp @ nrm.T - off, axis=-1)
        depth = np.maximum(depth, np.where(d < 0, -d, 0.0))
    return 100 * np.maximum(obj_in_hand, depth.max(-1))


def test_imported_bottle_runs_the_engine_by_its_id(partnet_bottle, tmp_path, capsys):
    from dextog_dist.cli import main
    from dextog_dist.dataset import read_dataset
    from dextog_dist.hand.model import HandModel
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.objects.partnet import import_partnet

    rep = import_partnet(partnet_bottle(), "bottle", collision="vhacd", object_id="pm_bottle_fixture")
    oid = rep.object_id
    assert main(["synthesize", "--objects", oid, "-n", "4", "--out", str(tmp_path / "syn"), "--config", DEBUG]) == 0
    syn = read_dataset(tmp_path / "syn").grasps(oid)
    assert len(syn["trans"]) > 0
    assert main(["train", str(tmp_path / "syn"), "--out", str(tmp_path / "ck"), "--epochs", "2", "--config", DEBUG]) == 0
    capsys.readouterr()
    assert main(["generate", "--checkpoint", str(tmp_path / "ck"), "--object", oid, "--text", "twist the cap off",
                 "--task", "cap_twist", "-n", "3", "--out", str(tmp_path / "gen"), "--config", DEBUG]) == 0
    assert "stored under task cap_twist: --task" in capsys.readouterr().out
    gen = read_dataset(tmp_path / "gen")
    cols = gen.grasps(oid)
    assert set(cols["task"]) == {"cap_twist"} and gen.objects[0]["family"] == "bottle"
    # The stored penetration is the one on the collision pieces (within the grid's and the
    # samples' millimetre or so), for every grasp.
    hand = HandModel.from_name("shadow")
    again = _pen_on_pieces_cm(hand, ObjectModel.load(gen.object_folder(oid)), cols)
    np.testing.assert_allclose(cols["pen_cm"], again, atol=0.2)
    # The synthesised grasps (the debug config accepts penetrating ones) test it away from zero.
    again = _pen_on_pieces_cm(hand, ObjectModel.load(gen.object_folder(oid)), syn)
    assert (again > 0.1).any()
    np.testing.assert_allclose(syn["pen_cm"], again, atol=0.2)
    assert main(["verify", str(tmp_path / "gen"), "--task", "cap_twist", "--out", str(tmp_path / "ver"),
                 "--config", DEBUG]) == 0
    ver = read_dataset(tmp_path / "ver").grasps(oid)
    assert len(ver["success"]) == 3 and set(np.unique(ver["success"])) <= {0, 1}
