"""Typed configs: defaults, YAML files, overrides, and errors that name the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from dextog_dist.config import Config, ConfigError, load_config

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_defaults_and_shipped_files():
    assert load_config() == Config()
    for f in sorted(CONFIGS.glob("*.yaml")):
        assert isinstance(load_config(f), Config), f
    assert load_config(CONFIGS / "debug.yaml").hand.n_surface_points == 256


def test_overrides_win_over_the_file_and_are_typed():
    cfg = load_config(CONFIGS / "debug.yaml", ["hand.n_surface_points=128", "hand.compile_sdf=true", "seed=7"])
    assert (cfg.hand.n_surface_points, cfg.hand.compile_sdf, cfg.seed) == (128, True, 7)
    assert cfg.hand.name == "shadow"  # untouched fields keep their defaults
    # YAML 1.1 reads 1e-3 as a string; a float field still takes it (and never a nan).
    assert load_config(None, ["diffusion.lr=1e-3", "diffusion.refine_contact_tol_m=2.5E-3"]).diffusion.lr == 1e-3
    # An optional number takes null (PhysX's default depenetration speed).
    assert load_config(None, ["ppo.max_depenetration_velocity=null"]).ppo.max_depenetration_velocity is None


@pytest.mark.parametrize("overrides,match", [
    (["hand.n_surface_point=5"], "hand.n_surface_point"),
    (["hand.n_surface_points=many"], "hand.n_surface_points: expected an integer"),
    (["hand.n_surface_points=-3"], "must be positive"),
    (["hand.compile_sdf=1"], "true or false"),
    (["diffusion.lr=nan"], "diffusion.lr: expected a number"),
    (["diffusion.lr=1e-3x"], "diffusion.lr: expected a number"),
    (["colour=red"], "colour"),
    (["seed"], "section.field=value"),
    (["synthesis.task_weights.juggle.w_spen=1"], "'juggle' is not a task-oriented task"),
    (["synthesis.task_weights.cap_twist.w_fly=1"], "task_weights.cap_twist.w_fly"),
    (["synthesis.task_weights.cap_twist.w_spen=-1"], "task_weights.cap_twist.w_spen"),
    (["ppo.residual=sum"], "ppo.residual must be one of"),
    (["ppo.residual_scale=0"], "ppo.residual_scale must be positive"),
    (["ppo.max_depenetration_velocity=-1"], "ppo.max_depenetration_velocity must be positive"),
    (["lift.solver_position_iterations=0"], "lift.solver_position_iterations must be positive"),
    (["synthesis.workers=0"], "synthesis.workers must be positive"),
    (["synthesis.family_settings.teapot.w_pen=1"], "'teapot' is not an object family"),
    (["synthesis.family_settings.pen.batch=8"], "family_settings.pen.batch: not a per-family setting"),
    (["synthesis.family_settings.pen.w_pen=heavy"], "family_settings.pen.w_pen: expected a number"),
    (["synthesis.family_settings.pen.steps=0"], "family_settings.pen: synthesis.steps must be positive"),
    (["synthesis.w_pen=-1"], "synthesis.w_pen must be >= 0"),
    (["synthesis.family_settings.pen.w_spen=-0.5"], "family_settings.pen: synthesis.w_spen must be >= 0"),
])
def test_bad_values_name_the_field(overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_config(None, overrides)


def test_bad_files(tmp_path: Path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("hand: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(bad)


def test_config_show_command(capsys):
    from dextog_dist.cli import main

    assert main(["config", "show", "--config", str(CONFIGS / "debug.yaml"), "--set", "seed=3"]) == 0
    out = capsys.readouterr().out
    assert "n_surface_points: 256" in out and "seed: 3" in out
    assert main(["config", "show", "--set", "hand.bogus=1"]) == 2


def test_family_settings_apply_to_that_family_only():
    """A family's replacements are typed like the section's own fields (YAML lists become the
    tuples) and reach that family's configuration only; a task's weights still apply after."""
    cfg = load_config(None, ["synthesis.family_settings={pen: {contact_links: [thdistal, ffdistal], "
                             "init_distance: [0.01, 0.03], w_spen: 50}}"]).synthesis
    pen = cfg.for_family("pen")
    assert pen.contact_links == ("thdistal", "ffdistal") and pen.init_distance == (0.01, 0.03) and pen.w_spen == 50
    assert cfg.for_family("bottle") == cfg and cfg.for_family("external") == cfg
    assert pen.for_task("cap_twist").w_spen == 100.0  # the task's weight overrides the family's


def test_builtin_family_settings_step_aside_for_the_sections_own_changes():
    """Pens get the built-in pinch settings; a setting the section changes reaches pens too
    (the built-in value steps aside, the others stay); a family_settings given replaces them."""
    default = Config().synthesis
    pen = default.for_family("pen")
    assert pen.accept_fc == 3.0 and pen.contact_links == ("thumb", "index", "middle") and pen.init_preshape == "pinch"
    assert pen.contact_slots == ("thumb", "index", "middle") and pen.n_contacts == 3
    assert default.for_family("bottle") == default
    loose = load_config(None, ["synthesis.accept_fc=100"]).synthesis.for_family("pen")
    assert loose.accept_fc == 100 and loose.init_preshape == "pinch"
    plain = load_config(None, ["synthesis.family_settings={}"]).synthesis
    assert plain.for_family("pen") == plain and plain.accept_fc == 2.0


def test_task_weights_apply_to_that_task_only():
    """Guided synthesis of a task takes its weight overrides (cap twisting's by default); the
    task-agnostic synthesiser and other tasks keep the section's weights."""
    cfg = load_config(None, ["synthesis.task_weights.spray_press.w_task=50"]).synthesis
    assert cfg.for_task("spray_press").w_task == 50 and cfg.for_task("spray_press").w_spen == cfg.w_spen
    assert cfg.for_task(None) == cfg and cfg.for_task("stapler_click") == cfg
    default = Config().synthesis
    assert (default.for_task("cap_twist").w_spen, default.for_task("cap_twist").w_task) == (100.0, 300.0)
    assert default.for_task("cap_twist").accept_spen_mm == default.accept_spen_mm  # thresholds stay


def test_eval_baselines_must_be_known_kinds_once_each():
    from dextog_dist.config import ConfigError, EvalConfig

    assert EvalConfig(baselines=["cvae", "unidexgrasp"]).baselines == ["cvae", "unidexgrasp"]
    for bad in (["graspnet"], ["grasptta", "grasptta"]):
        with pytest.raises(ConfigError, match="eval.baselines"):
            EvalConfig(baselines=bad)
