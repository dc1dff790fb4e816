"""HandSpec: both hands from YAML, and clear errors for bad specs."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from dextog_dist.hand.model import HandModel
from dextog_dist.hand.spec import SPEC_DIR, HandSpecError, load_spec, spec_from_dict
from tests.conftest import HANDS


@pytest.mark.parametrize("name,joints,fingers", [("shadow", 22, 5), ("allegro", 16, 4)])
def test_shipped_hands_load(hand_models, name, joints, fingers):
    hand = hand_models(name)
    assert hand.num_joints == joints
    assert len(hand.finger_roles) == fingers
    assert (hand.joint_upper > hand.joint_lower).all()


def test_shadow_joint_order_and_wrist():
    spec = load_spec("shadow")
    assert spec.grasp_joints[:4] == ("FFJ3", "FFJ2", "FFJ1", "FFJ0")
    assert spec.grasp_joints[12:17] == ("LFJ4", "LFJ3", "LFJ2", "LFJ1", "LFJ0")
    assert spec.grasp_joints[-5:] == ("THJ4", "THJ3", "THJ2", "THJ1", "THJ0")
    assert spec.fixed_joints == {"WRJ1": 0.0, "WRJ0": 0.0}


def _raw(name: str) -> dict:
    return yaml.safe_load((SPEC_DIR / f"{name}.yaml").read_text())


@pytest.mark.parametrize("name", HANDS)
def test_missing_link_is_named(name):
    d = _raw(name)
    d["fingers"]["index"]["link"] = "no_such_link"
    with pytest.raises(HandSpecError, match="no_such_link"):
        HandModel(spec_from_dict(d))


@pytest.mark.parametrize("name", HANDS)
def test_missing_joint_is_named(name):
    d = _raw(name)
    d["grasp_joints"] = list(d["grasp_joints"][:-1]) + ["no_such_joint"]
    d["named_poses"] = {}
    with pytest.raises(HandSpecError, match="no_such_joint"):
        HandModel(spec_from_dict(d))


def test_unlisted_movable_joint_is_refused():
    d = _raw("shadow")
    d["fixed_joints"] = {"WRJ1": 0.0}  # WRJ0 neither fixed nor grasp
    with pytest.raises(HandSpecError, match="WRJ0"):
        HandModel(spec_from_dict(d))


@pytest.mark.parametrize("mutate,match", [
    (lambda d: d.pop("root_link"), "root_link"),
    (lambda d: d.update(colour="red"), "colour"),
    (lambda d: d["fingers"].update(pinky=d["fingers"]["index"]), "pinky"),
    (lambda d: d["fingers"]["index"].update(tip=[0, 1]), "three numbers"),
    (lambda d: d.update(grasp_joints=[]), "empty"),
    (lambda d: d["asset"].update(kind="sdf"), "asset.kind"),
    (lambda d: d.update(mesh_collision="spheres"), "mesh_collision"),
])
def test_malformed_spec_errors(mutate, match):
    d = _raw("shadow")
    mutate(d)
    with pytest.raises(HandSpecError, match=match):
        spec_from_dict(d)


def test_unknown_hand_and_bad_files(tmp_path: Path):
    with pytest.raises(HandSpecError, match="shipped hands"):
        load_spec("no_such_hand")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(HandSpecError, match="not valid YAML"):
        load_spec(bad)
    with pytest.raises(HandSpecError, match="not found"):
        load_spec(tmp_path / "missing.yaml")


def test_spec_from_a_user_yaml_file(tmp_path: Path):
    """A copy of a shipped spec under another name loads from its path: no code change."""
    d = _raw("allegro")
    d["name"] = "my_allegro"
    p = tmp_path / "my_allegro.yaml"
    p.write_text(yaml.safe_dump(d))
    hand = HandModel.from_name(p)
    assert hand.spec.name == "my_allegro" and hand.num_joints == 16


def test_hand_from_config_section():
    from dextog_dist.config import load_config

    cfg = load_config(None, ["hand.name=allegro", "hand.n_surface_points=200"])
    hand = HandModel.from_config(cfg.hand)
    assert hand.spec.name == "allegro" and hand.surface_local.shape == (200, 3)
