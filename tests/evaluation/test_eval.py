"""The benchmark on a tiny run: every table with finite numbers and the paper's row and column
names, the report renders, sampled metrics are reproducible per seed, bad run folders fail
clearly. The run is built directly (a dataset of bottle grasps, a briefly trained checkpoint)
rather than by the loop, so the test needs no Ray."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

SMALL = ["eval.n=3", "eval.seeds=[0,1]", "eval.train_epochs=2", "eval.train_min_steps=10", "eval.analytic_per_object=4", "eval.verify_max=2",
         "eval.sheet_grasps=1"]


def _cfg(*extra):
    from dextog_dist.config import load_config

    return load_config("configs/debug.yaml", [*SMALL, *extra])


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from dextog_dist.dataset import write_dataset
    from dextog_dist.records import to_columns
    from dextog_dist.diffusion.data import load_training_set
    from dextog_dist.diffusion.train import build_model, train
    from dextog_dist.grasp.examples import bottle_side_wrap
    from dextog_dist.hand.model import HandModel
    from dextog_dist.language.encoder import TextEncoder
    from dextog_dist.language.templates import TASK_AGNOSTIC
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.records import GraspRecord, Provenance

    cfg = _cfg()
    run = tmp_path_factory.mktemp("run")
    hand = HandModel.from_config(cfg.hand)
    bottle = ObjectModel.generated("bottle", 0)
    ana = GraspRecord.create(bottle_side_wrap(4, 0.003, 0.03, seed=1, hand=hand), hand="shadow", object_id=bottle.id,
                             task=TASK_AGNOSTIC, text="pick up the bottle", source=Provenance.ANALYTIC)
    rule = GraspRecord.create(bottle_side_wrap(3, 0.003, 0.03, seed=2, hand=hand), hand="shadow", object_id=bottle.id,
                              task="cap_twist", text="twist the cap off the bottle", source=Provenance.RULE)
    cols = {k: np.concatenate([a, b]) for (k, a), b in zip(to_columns(ana).items(),
                                                           to_columns(rule).values())}
    cols["kind"] = np.array(["task_agnostic"] * 4 + ["task_oriented"] * 3)
    write_dataset(run / "dataset", hand, [(bottle, "seen")], {bottle.id: cols}, [TASK_AGNOSTIC, "cap_twist"])
    enc = TextEncoder.from_config(cfg.text)
    d = cfg.diffusion
    data = load_training_set([run / "dataset"], hand, enc, d.object_points, d.object_clouds)
    train(build_model("dexdiffu", hand, d, enc.dim), data, d, run / "checkpoint", kind="dexdiffu",
          text_encoder=cfg.text.encoder, progress=False, epochs=2)
    (run / "loop_log.csv").write_text("round,valid,mean_variance,mean_range\n0,3,0.001,0.05\n1,5,0.002,0.08\n")
    # The run's cap-twist policy, as the loop leaves it (a fresh residual one: no frames trained).
    from dextog_dist.loop.roles import PolicyLearnerRole

    PolicyLearnerRole(cfg, run / "policies").fit("cap_twist", {bottle.id: to_columns(rule)}, frames=0, round_=0)
    return run


def _finite_cells(table: dict):
    for row in table["rows"].values():
        for v in row.values():
            yield from (v.values() if "mean" not in v else [v])


def test_eval_produces_every_table_and_the_report_renders(tiny_run):
    from dextog_dist.evaluation import paper
    from dextog_dist.evaluation.report import write_report
    from dextog_dist.evaluation.tables import evaluate_run, read_tables

    rep = evaluate_run(tiny_run, _cfg(), progress=False)
    assert rep == read_tables(tiny_run) or json.loads(json.dumps(rep)) == read_tables(tiny_run)
    t = rep["tables"]
    assert set(t["task_agnostic"]["rows"]) == {"analytic", "GraspTTA-TOG", "UniDexGrasp-TOG", "DexDiffu"}
    assert set(paper.TASK_AGNOSTIC) <= set(t["task_agnostic"]["rows"])
    # Every paper row (and UniDexGrasp-TOG's, which the paper's Table II lacks), and the scripted
    # controller's beside each (the same grasps and starts).
    ours = set(paper.TASK_SUCCESS) | {"UniDexGrasp-TOG (seen)", "UniDexGrasp-TOG (unseen)"}
    assert set(t["task_success"]["rows"]) == ours | {f"{r}, scripted" for r in ours}
    assert set(t["ablation"]["rows"]) == set(paper.ABLATION)
    assert set(t["loop_effect"]["rows"]) == set(paper.LOOP_EFFECT) | {f"{r}, scripted on its own grasps"
                                                                      for r in paper.LOOP_EFFECT}
    assert rep["tasks"] == ["cap_twist"] and {o["split"] for o in rep["objects"]} == {"seen", "unseen"}
    for split in ("seen", "unseen"):
        for name in ("GraspTTA-TOG", "UniDexGrasp-TOG", "DexDiffu"):
            row = t["task_agnostic"]["rows"][name][split]
            assert row["q1"]["n"] == 3 * 2 and math.isfinite(row["q1"]["mean"]) and row["q1"]["sd"] is not None
            assert math.isfinite(row["pen_cm"]["mean"]) and row["pen_cm"]["mean"] >= 0
        for name in paper.ABLATION:
            assert 0 <= t["ablation"]["rows"][name][split]["eta_f"]["mean"] <= 1
    # The analytic row of the seen object is the dataset's 4 grasps; they are near-contact wraps.
    assert t["task_agnostic"]["rows"]["analytic"]["seen"]["q1"]["n"] == 4
    # The dataset row verifies the 3 task-oriented grasps (verify_max 2 of them) by the run's
    # policy and by the script; Table IV's policies (one per data) are tested on the one
    # held-out loop grasp (every other of the 3), the data's own grasps by the script.
    rows = t["task_success"]["rows"]
    assert rows["dataset (seen)"]["cap_twist"]["n"] == rows["dataset (seen), scripted"]["cap_twist"]["n"] == 2
    assert t["loop_effect"]["rows"]["raw"]["cap_twist"]["n"] == 1
    assert t["loop_effect"]["rows"]["raw, scripted on its own grasps"]["cap_twist"]["n"] == 2
    assert (tiny_run / "eval" / "policies" / "raw_cap_twist_bottle_000" / "policy.json").is_file()
    for name in t:
        for c in _finite_cells(t[name]):
            assert c["n"] == 0 or (math.isfinite(c["mean"]) and 0 <= c["mean"] <= max(1.0, c["mean"]))
    assert [r["round"] for r in rep["diversity"]["loop"]] == [0, 1]
    assert {(r["task"], r["split"]) for r in rep["language"]} == {("cap_twist", "seen"), ("cap_twist", "unseen")}
    assert rep["language"][0]["rule_pass_analytic"]["n"] == 4
    assert len(rep["sheet"]) == 2
    md = write_report(tiny_run, bench_dir=tiny_run / "no-bench").read_text()
    for heading in ("Table I", "Table II", "Table III", "Table IV", "Bootstrapping diversity", "Language", "Speed"):
        assert f"## {heading}" in md
    assert "| DexDiffu (paper) | 0.1067 | 0.410 | 0.0930 | 0.385 |" in md
    assert "| w. Emb_H + T (paper) |" in md and "cap_twist" in md
    for png in ("training.png", "success.png", "penetration.png", "grasps.png"):
        assert (tiny_run / "report" / png).stat().st_size > 1000
        assert f"![{png}]({png})" in md


def test_no_figure_reuses_the_starts_that_labelled_its_grasps(tiny_run, monkeypatch, tmp_path):
    """A run whose grasps succeed from their labelling starts only (a verifier that passes every
    grasp on seeds below verify.held_out_seed and fails it on any other): the benchmark must not
    report them as successes, in any row, by either controller."""
    import shutil

    import dextog_dist.stages as stages
    from dextog_dist.evaluation.tables import evaluate_run

    cfg = _cfg()
    calls = []

    def labelled_only(task, obj, cols, hand, ppo, policy=None, seeds=1, **kw):
        seeds = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
        calls.append(seeds)
        passes = all(s < cfg.verify.held_out_seed for s in seeds)
        return np.full(len(cols["trans"]), 1.0 if passes else 0.0, dtype=np.float32)

    monkeypatch.setattr(stages, "verify", labelled_only)
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run, ignore=shutil.ignore_patterns("eval", "report"))
    rep = evaluate_run(run, cfg, progress=False)
    assert calls and all(min(s) >= cfg.verify.held_out_seed for s in calls)
    for table in ("task_success", "loop_effect"):
        for name, row in rep["tables"][table]["rows"].items():
            for task, c in row.items():
                assert c["n"] == 0 or c["mean"] == 0.0, (table, name, task, c)
    assert rep["tables"]["task_success"]["rows"]["dataset (seen)"]["cap_twist"]["n"] == 2


def test_sampled_metrics_are_reproducible_per_seed(tiny_run):
    from dextog_dist.diffusion.train import load_checkpoint
    from dextog_dist.evaluation.tables import _Draws
    from dextog_dist.hand.model import HandModel
    from dextog_dist.language.encoder import TextEncoder
    from dextog_dist.objects.model import ObjectModel

    cfg = _cfg()
    hand = HandModel.from_config(cfg.hand)
    model, _ = load_checkpoint(tiny_run / "checkpoint", hand)
    enc = TextEncoder.from_config(cfg.text)
    obj = ObjectModel.generated("bottle", 0)
    a = _Draws(hand, cfg, enc)(model, "m", obj, "twist the cap", 5)
    b = _Draws(hand, cfg, enc)(model, "m", obj, "twist the cap", 5)
    c = _Draws(hand, cfg, enc)(model, "m", obj, "twist the cap", 6)
    for k in ("q1", "pen_cm", "pen_raw_cm"):
        assert torch.equal(getattr(a, k), getattr(b, k))
    assert not torch.equal(a.pose.trans, c.pose.trans)


def test_bad_run_folders_fail_clearly(tmp_path, tiny_run):
    from dextog_dist.cli import main
    from dextog_dist.evaluation.tables import EvalError, evaluate_run, read_tables

    with pytest.raises(EvalError, match="no dataset"):
        evaluate_run(tmp_path, _cfg())
    (tmp_path / "dataset").symlink_to(tiny_run / "dataset")
    with pytest.raises(EvalError, match="no DexDiffu checkpoint"):
        evaluate_run(tmp_path, _cfg())
    with pytest.raises(EvalError, match="dextog eval"):
        read_tables(tmp_path)
    assert main(["report", str(tmp_path)]) == 2
    from dextog_dist.config import ConfigError

    with pytest.raises(ConfigError, match="eval.n"):
        _cfg("eval.n=0")
