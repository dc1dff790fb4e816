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
