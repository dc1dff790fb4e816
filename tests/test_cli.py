"""The dextog command's one error path: every failure is one line naming the command and the
input, exit 2 for bad input, 1 for a bug, a traceback only with --debug."""

from __future__ import annotations

import pytest


def _run(capsys, *argv) -> tuple[int, str]:
    from dextog_dist.cli import main

    capsys.readouterr()
    try:
        rc = main(list(argv))
    except SystemExit as e:  # argparse's own refusals (a bad count, an unknown choice)
        rc = e.code
    err = capsys.readouterr().err.strip()
    return rc, err


def test_counts_must_be_positive(capsys, tmp_path):
    for argv in (["synthesize", "--objects", "bottle_000", "-n", "-4", "--out", str(tmp_path / "a")],
                 ["synthesize", "--objects", "bottle_000", "-n", "0", "--out", str(tmp_path / "a")],
                 ["train", str(tmp_path), "--out", str(tmp_path / "b"), "--epochs", "-1"],
                 ["generate", "--checkpoint", str(tmp_path), "--object", "bottle_000", "-n", "0", "--out", str(tmp_path)]):
        rc, err = _run(capsys, *argv)
        assert rc == 2 and "must be positive" in err.splitlines()[-1]
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_config_errors_name_the_input(capsys, tmp_path):
    dup = tmp_path / "dup.yaml"
    dup.write_text("seed: 1\nseed: 2\n")
    rc, err = _run(capsys, "config", "show", "--config", str(dup))
    assert rc == 2 and err.count("\n") == 0 and str(dup) in err and "'seed' given twice" in err
    assert err.startswith("dextog config show: ")
    rc, err = _run(capsys, "config", "show", "--set", "loop.tasks=[cap_twist,")
    assert rc == 2 and "loop.tasks=[cap_twist," in err and "not valid YAML" in err and err.count("\n") == 0


def test_blank_text_is_refused(capsys, tmp_path):
    rc, err = _run(capsys, "generate", "--checkpoint", str(tmp_path / "none"), "--object", "bottle_000", "--text",
                   "   ", "--out", str(tmp_path / "g"))
    assert rc == 2 and "--text is blank" in err and not (tmp_path / "g").exists()


def test_a_bare_key_error_is_named_and_a_bug_is_one_line(capsys, monkeypatch):
    import dextog_dist.cli as cli

    assert cli.error_line("eval-model", KeyError("table_cm_before")) == \
        "dextog eval-model: missing field 'table_cm_before'"

    def bug(args):
        raise RuntimeError("something\nbroke")

    def missing(args):
        raise KeyError("name")

    monkeypatch.setattr(cli, "_config_show", bug)
    rc, err = _run(capsys, "config", "show")
    assert rc == 1 and err == "dextog config show: something broke (internal error RuntimeError; rerun with --debug)"
    with pytest.raises(RuntimeError):
        cli.main(["--debug", "config", "show"])
    monkeypatch.setattr(cli, "_config_show", missing)
    rc, err = _run(capsys, "config", "show")
    assert rc == 2 and err == "dextog config show: missing field 'name'"


@pytest.mark.parametrize("text,family,task", [
    ("twist the cap", "bottle", "cap_twist"),
    ("unscrew the lid", "bottle", "cap_twist"),
    ("grasp the cap", "bottle", "lift_and_hold"),  # names the cap, asks no twist
    ("", "bottle", "lift_and_hold"),
    ("click the pen", "pen", "pen_press"),
    ("staple the papers", "stapler", "stapler_click"),
    ("pull the trigger", "spray_trigger", "spray_trigger"),
])
def test_generate_infers_the_task_from_the_text_and_family(text, family, task):
    from dextog_dist.cli import infer_task

    got, why = infer_task(text, family)
    assert got == task and why  # and says why


def test_generate_refuses_a_text_of_another_family(capsys, tmp_path, monkeypatch):
    import dextog_dist.diffusion.train as train

    # The checkpoint is read first: stand in for it, the text is what is under test.
    monkeypatch.setattr(train, "load_checkpoint", lambda *a, **k: (None, {"text_encoder": "x"}))
    rc, err = _run(capsys, "generate", "--checkpoint", str(tmp_path), "--object", "bottle_000", "--text",
                   "click the pen", "--out", str(tmp_path / "g"))
    assert rc == 2 and err.startswith("dextog generate: --text 'click the pen' reads as") and "\n" not in err


def test_import_partnet_is_one_line_either_way(capsys, partnet_stapler):
    src = partnet_stapler()
    rc, err = _run(capsys, "objects", "import", str(src))
    assert rc == 2 and "dextog objects import-partnet" in err and "\n" not in err
    rc, err = _run(capsys, "objects", "import-partnet", str(src), "--family", "stapler", "--mass-kg", "-1")
    assert rc == 2 and err == "dextog objects import-partnet: --mass-kg -1: the mass must be a positive number of kilograms"
    from dextog_dist.cli import main

    assert main(["objects", "import-partnet", str(src), "--family", "stapler", "--id", "cli_stapler"]) == 0
    out = capsys.readouterr().out
    assert "imported cli_stapler (stapler, joint joint_0" in out and "--objects cli_stapler" in out
