"""The dextog command: hand info and headless pictures."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from dextog_dist.cli import main


@pytest.mark.parametrize("hand,qpos", [("shadow", "FFJ3=0.2"), ("allegro", "joint_0.0=0.2")])
def test_hand_show_writes_png_and_glb(tmp_path: Path, hand_models, hand, qpos):
    import trimesh

    png, glb = tmp_path / "hand.png", tmp_path / "hand.glb"
    assert main(["hand", "show", "--hand", hand, "--pose", "fist", "--qpos", qpos,
                 "--out", str(png), "--glb", str(glb)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    scene = trimesh.load(glb)
    assert len(scene.geometry) == len(hand_models(hand).visuals)


def test_hand_show_refuses_unknown_joint_and_pose(tmp_path: Path, capsys):
    try:
        main(["hand", "show", "--qpos", "XXJ9=1", "--out", str(tmp_path / "x.png")])
    except SystemExit as e:
        assert "XXJ9" in str(e)
    else:
        raise AssertionError("an unknown joint must be refused")
    assert main(["hand", "show", "--pose", "wave", "--out", str(tmp_path / "x.png")]) == 2
    assert "wave" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_console_command_runs_hand_info():
    out = subprocess.run([sys.executable, "-m", "dextog_dist.cli", "hand", "info", "--hand", "allegro"],
                         capture_output=True, text=True, check=True).stdout
    assert "grasp joints (16)" in out and "joint_15.0" in out
