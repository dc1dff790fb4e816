"""``dextog report RUN_DIR``: the benchmark tables beside the paper's, plots, a picture sheet and
the speed table, as ``RUN_DIR/report/report.md`` with its PNGs.

Reads ``RUN_DIR/eval/tables.json`` (``dextog eval``), the loop's ``report.json`` and logs, the
training logs of the checkpoints, and the benchmark figures saved by ``bench/*.py`` under
``bench/results`` (each with the machine it was measured on).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from dextog_dist.evaluation import paper
from dextog_dist.evaluation.tables import read_tables
from dextog_dist.io import read_csv


def fmt(c: dict | None, digits: int = 3, percent: bool = False) -> str:
    """A cell as 'mean ± sd (n)'; '-' when nothing was measured."""
    if not c or c.get("n", 0) == 0 or c["mean"] is None or not math.isfinite(c["mean"]):
        return "-"
    k = 100 if percent else 1
    unit = "%" if percent else ""
    body = f"{k * c['mean']:.{0 if percent else digits}f}{unit}"
    if c.get("sd") is not None:
        body += f" ± {k * c['sd']:.{0 if percent else digits}f}{unit}"
    return f"{body} ({c['n']})"


def _paper(v, percent=False, digits=3) -> str:
    return f"{100 * v:.0f}%" if percent else f"{v:.{digits}f}"


def _table_agnostic(t: dict) -> list[str]:
    lines = ["| method | seen Q1 | seen pen (cm) | unseen Q1 | unseen pen (cm) |", "|---|---|---|---|---|"]
    for name, row in t["rows"].items():
        cells = [fmt(row.get(s, {}).get(k), 4 if k == "q1" else 3) for s in ("seen", "unseen") for k in ("q1", "pen_cm")]
        lines.append(f"| {name} (ours) | " + " | ".join(cells) + " |")
    for name, row in paper.TASK_AGNOSTIC.items():
        lines.append(f"| {name} (paper) | " + " | ".join(
            _paper(row[s][i], digits=4 if i == 0 else 3) for s in ("seen", "unseen") for i in (0, 1)) + " |")
    return lines


def _table_tasks(t: dict, tasks: list[str], ref: dict) -> list[str]:
    lines = ["| data / method | " + " | ".join(tasks) + " |", "|---|" + "---|" * len(tasks)]
    for name, row in t["rows"].items():
        lines.append(f"| {name} (ours) | " + " | ".join(fmt(row.get(task), percent=True) for task in tasks) + " |")
    for name, row in ref.items():
        lines.append(f"| {name} (paper) | " + " | ".join(_paper(row[task], True) if task in row else "-"
                                                       for task in tasks) + " |")
    return lines


def _table_ablation(t: dict) -> list[str]:
    head = "| method | " + " | ".join(f"{s} {k}" for s in ("seen", "unseen") for k in ("Q1", "pen (cm)", "eta_f")) + " |"
    lines = [head, "|---|" + "---|" * 6]
    for name, row in t["rows"].items():
        cells = []
        for s in ("seen", "unseen"):
            r = row.get(s, {})
            cells += [fmt(r.get("q1"), 4), fmt(r.get("pen_cm")), fmt(r.get("eta_f"), percent=True)]
        lines.append(f"| {name} (ours) | " + " | ".join(cells) + " |")
    for name, row in paper.ABLATION.items():
        cells = []
        for s in ("seen", "unseen"):
            q, p, e = row[s]
            cells += [f"{q:.4f}", f"{p:.3f}", f"{100 * e:.1f}%"]
        lines.append(f"| {name} (paper) | " + " | ".join(cells) + " |")
    return lines


def _language(rows: list[dict]) -> list[str]:
    lines = [("| task | split | rule pass, training phrasing | rule pass, held-out | analytic rule pass | ratio | "
             "success, training | success, held-out |"), "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        a, tr = r.get("rule_pass_analytic"), r.get("rule_pass_train")
        ratio = (f"{tr['mean'] / a['mean']:.1f}x" if a and tr and a["n"] and tr["n"] and a["mean"] > 0 else "-")
        lines.append(f"| {r['task']} | {r['split']} | {fmt(tr, percent=True)} | {fmt(r.get('rule_pass_heldout'), percent=True)} "
                     f"| {fmt(a, percent=True)} | {ratio} | {fmt(r.get('success_train'), percent=True)} | "
                     f"{fmt(r.get('success_heldout'), percent=True)} |")
    return lines


def _diversity(div: dict) -> list[str]:
    lines = []
    for source, rows in div.items():
        if not rows:
            continue
        keys = [k for k in ("round", "iteration", "valid", "mean_variance", "mean_range") if k in rows[0]]
        lines += [f"From `{source}`:", "", "| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
        lines += ["| " + " | ".join(str(r.get(k, "")) for k in keys) + " |" for r in rows]
        lines.append("")
    v0, v1 = paper.DIVERSITY["mean_variance"]
    r0, r1 = paper.DIVERSITY["mean_range"]
    n0, n1 = paper.DIVERSITY["valid"]
    lines.append(f"Paper (first -> last iteration): mean variance {v0:.1e} -> {v1:.1e}, mean range {r0} -> {r1}, "
                 f"valid grasps {n0} -> {n1}.")
    return lines


def _speed(bench_dir: Path) -> list[str]:
    files = sorted(bench_dir.glob("*.json")) if bench_dir.is_dir() else []
    if not files:
        return [f"No saved benchmark figures under `{bench_dir}` (run the scripts in `bench/`)."]
    lines = ["| benchmark | figure | value | target | machine | date |", "|---|---|---|---|---|---|"]
    for f in files:
        doc = json.loads(f.read_text())
        for r in doc["rows"]:
            # Rows kept from an earlier run of a benchmark carry their own date and machine.
            lines.append(f"| {doc['name']} | {r['figure']} | {r['value']:.4g} {r['unit']} | {r.get('target') or ''} | "
                         f"{r.get('machine', doc['machine'])} | {r.get('date', doc['date'])} |")
    return lines


# ------------------------------------------------------------------------------------ plots
def _plot_training(run_dir: Path, out: Path) -> Path | None:
    import matplotlib.pyplot as plt

    logs = [("DexDiffu (loop)", run_dir / "checkpoint" / "train_log.csv")]
    logs += [(p.parent.name, p) for p in sorted((run_dir / "eval" / "models").glob("*/train_log.csv"))]
    logs = [(n, p) for n, p in logs if p.is_file()]
    if not logs:
        return None
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for name, p in logs:
        rows = read_csv(p)
        ax.plot([float(r["step"]) for r in rows], [float(r["loss"]) for r in rows], label=name)
    ax.set_xlabel("step"), ax.set_ylabel("loss"), ax.set_yscale("log"), ax.legend(fontsize=7)
    ax.set_title("training loss")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _plot_success(tables: dict, tasks: list[str], out: Path) -> Path | None:
    import matplotlib.pyplot as plt
    import numpy as np

    rows = tables["task_success"]["rows"]
    if not tasks:
        return None
    fig, ax = plt.subplots(figsize=(7, 3.5))
    names = list(rows)
    w = 0.8 / (len(names) + 1)
    x = np.arange(len(tasks))
    for i, name in enumerate(names):
        vals = [rows[name].get(t, {}).get("mean", float("nan")) for t in tasks]
        ax.bar(x + i * w, [0 if not math.isfinite(v) else v for v in vals], w, label=name)
    ax.bar(x + len(names) * w, [paper.TASK_SUCCESS["DexDiffu (seen)"].get(t, 0) for t in tasks], w,
           label="paper: DexDiffu (seen)", color="none", edgecolor="k", hatch="//")
    ax.set_xticks(x + 0.4), ax.set_xticklabels(tasks, fontsize=7), ax.set_ylim(0, 1), ax.set_ylabel("success")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _plot_penetration(samples: dict, out: Path) -> Path | None:
    import matplotlib.pyplot as plt

    if not samples:
        return None
    fig, ax = plt.subplots(figsize=(6, 3.5))
    top = max((max(v) for v in samples.values() if v), default=1.0)
    bins = [i * max(top, 0.5) / 30 for i in range(31)]
    for name, vals in sorted(samples.items()):
        if vals:
            ax.hist(vals, bins=bins, histtype="step", label=name.removeprefix("pen_"), density=True)
    ax.axvline(0.5, color="k", ls=":", lw=1)
    ax.set_xlabel("penetration (cm)"), ax.set_ylabel("density"), ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _sheet(sheet: list[dict], hand_name: str, out: Path) -> Path | None:
    """Sample grasps per task, seen and unseen, drawn with their objects."""
    import torch

    from dextog_dist.pose import GraspPose
    from dextog_dist.hand.model import HandModel
    from dextog_dist.hand.visual import render_png, scene_meshes
    from dextog_dist.objects.library import resolve_object
    from dextog_dist.objects.visual import object_meshes

    if not sheet:
        return None
    hand = HandModel.from_name(hand_name)
    panels = []
    for e in sheet:
        obj = resolve_object(e["object"])
        pose = GraspPose(trans=torch.tensor(e["trans"]), rot6d=torch.tensor(e["rot6d"]), qpos=torch.tensor(e["qpos"]),
                         batch_size=[len(e["trans"])])
        lp = hand.link_poses(pose)
        for i in range(pose.batch_size[0]):
            panels.append((scene_meshes(hand, lp[i]) + object_meshes(obj, 0.0), [],
                           f"{e['task']} {e['split']} {obj.id} | Q1 {e['q1'][i]:.3f} pen {e['pen_cm'][i]:.2f}"))
    render_png([], out, panels=panels)
    return out


def write_report(run_dir: str | Path, bench_dir: str | Path = "bench/results", pictures: bool = True) -> Path:
    """Render the report of a run evaluated by ``dextog eval``; returns the Markdown path."""
    from dextog_dist.io import atomic_write_text

    run_dir = Path(run_dir)
    rep = read_tables(run_dir)
    out = run_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    tables, tasks = rep["tables"], rep["tasks"]
    E = rep["eval"]
    objs = rep["objects"]
    seen = [o["id"] for o in objs if o["split"] == "seen"]
    unseen = [o["id"] for o in objs if o["split"] == "unseen"]
    lines = ["# DexTOG benchmark report", "",
             (f"Run `{run_dir}`; seen objects {', '.join(seen) or '-'}; unseen {', '.join(unseen) or '-'}. "
             f"{E['n']} grasps per object and condition, seeds {E['seeds']} (cells: mean ± sd over seeds "
             f"(grasps or episodes)); sampler {rep['sampler']['sampler']} {rep['sampler']['steps']} steps, "
             f"refinement {rep['sampler']['refine_steps']} steps; {rep['counts']['sampled_grasps']} grasps sampled, "
             f"{rep['counts']['verified_episodes']} episodes verified, {rep['seconds']} s on {rep['machine']['processor']} "
             f"({rep['machine']['threads']} threads). Paper rows: AKB-48 objects in RFUniverse; ours: generated "
             "objects in ManiSkill/SAPIEN."), "",
             "Reproduce: `python -m dextog_dist.loop` then `dextog eval RUN_DIR` and `dextog report RUN_DIR`.", ""]
    lines += ["## Table I: task-agnostic grasps", "", tables["task_agnostic"]["title"] + ".", "",
              *_table_agnostic(tables["task_agnostic"]), ""]
    lines += ["## Table II: task-oriented success", "", *_table_tasks(tables["task_success"], tasks, paper.TASK_SUCCESS), ""]
    lines += ["## Table III: ablations", "", tables["ablation"]["title"] + ".", "", *_table_ablation(tables["ablation"]), ""]
    lines += ["## Table IV: the loop's effect", "", tables["loop_effect"]["title"] + ".", "",
              *_table_tasks(tables["loop_effect"], tasks, paper.LOOP_EFFECT), ""]
    lines += ["## Bootstrapping diversity", "", *_diversity(rep["diversity"]), ""]
    lines += ["## Language generalisation (DexDiffu)", "", *_language(rep["language"]), ""]
    loop = run_dir / "report.json"
    if loop.is_file():
        lr = json.loads(loop.read_text())
        lines += ["## The loop run", "", f"{lr['seconds']} s; verified grasps per hour per core "
                  f"{lr.get('verified_per_hour_per_core', '-')}; records by source: "
                  + ", ".join(f"{s} {sum(v.values())}" for s, v in sorted(lr["store"]["by_source"].items())) + ".", ""]
    lines += ["## Speed (bench/)", "", *_speed(Path(bench_dir)), ""]
    figures = [("training.png", _plot_training(run_dir, out / "training.png")),
               ("success.png", _plot_success(tables, tasks, out / "success.png")),
               ("penetration.png", _plot_penetration(rep["samples"], out / "penetration.png"))]
    if pictures:
        hand_name = json.loads((run_dir / "dataset" / "manifest.json").read_text())["hand"]["name"]
        figures.append(("grasps.png", _sheet(rep["sheet"], hand_name, out / "grasps.png")))
    lines += ["## Figures", ""] + [f"![{n}]({n})" for n, p in figures if p is not None]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path
