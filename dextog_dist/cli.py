"""The ``dextog`` command. Subcommands grow with each capability; ``dextog hand ...`` first."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml


def _positive_int(text: str) -> int:
    """argparse type: a count (-n, --epochs, ...) must be a positive integer."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {v}")
    return v


def _parse_qpos(text: str, joint_names: tuple[str, ...]) -> dict[str, float]:
    """"FFJ2=0.8,THJ4=1" (named) or "0,0.1,..." (all joints in order) -> joint -> value."""
    text = text.strip()
    if not text:
        return {}
    if "=" in text:
        out = {}
        for item in text.split(","):
            name, _, value = item.partition("=")
            name = name.strip()
            if name not in joint_names:
                raise SystemExit(f"dextog: unknown joint {name!r}; joints: {', '.join(joint_names)}")
            out[name] = float(value)
        return out
    values = [float(v) for v in text.replace(",", " ").split()]
    if len(values) != len(joint_names):
        raise SystemExit(f"dextog: --qpos has {len(values)} values, the hand has {len(joint_names)} joints")
    return dict(zip(joint_names, values))


def _hand_show(args) -> int:
    import torch

    from dextog_dist.hand.model import HandModel
    from dextog_dist.hand.visual import render_png, scene_meshes, write_glb

    hand = HandModel.from_name(args.hand)
    pose = hand.named_pose(args.pose)
    q = pose.qpos.clone()
    for j, v in _parse_qpos(args.qpos or "", hand.joint_names).items():
        q[:, hand.joint_names.index(j)] = v
    clamped = torch.maximum(torch.minimum(q, hand.joint_upper), hand.joint_lower)
    if not torch.equal(clamped, q):
        print("dextog: some joint values were outside their limits and were clamped", file=sys.stderr)
    pose.qpos = clamped
    meshes = scene_meshes(hand, hand.link_poses(pose)[0])
    out = render_png(meshes, args.out, title=f"{hand.spec.name}: {args.pose}")
    print(f"wrote {out}")
    if args.glb:
        print(f"wrote {write_glb(meshes, args.glb)}")
    return 0


def _hand_info(args) -> int:
    from dextog_dist.hand.model import HandModel

    hand = HandModel.from_name(args.hand)
    print(f"hand        {hand.spec.name}")
    print(f"urdf        {hand.asset.urdf}")
    print(f"urdf (no visuals) {hand.asset.urdf_novisual}")
    print(f"root link   {hand.spec.root_link}")
    print(f"links       {len(hand.link_names)}; collision primitives {len(hand.primitives)}; "
          f"surface points {hand.surface_local.shape[0]}; contact candidates {hand.contact_local.shape[0]}")
    print(f"grasp joints ({hand.num_joints}):")
    for n, lo, hi in zip(hand.joint_names, hand.joint_lower.tolist(), hand.joint_upper.tolist()):
        print(f"  {n:12s} [{lo:+.3f}, {hi:+.3f}]")
    return 0


def _objects_build(args) -> int:
    from dextog_dist.objects.library import build_benchmark, benchmark_set

    entries = benchmark_set(tuple(args.families), args.per_family)
    out = build_benchmark(entries, with_sdf=not args.no_sdf)
    seen = sum(e.split == "seen" for e in entries)
    print(f"{len(entries)} objects ({seen} seen, {len(entries) - seen} unseen); listing: {out}")
    return 0


def _objects_show(args) -> int:
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.objects.visual import object_sheet

    obj = ObjectModel.generated(args.family, args.seed) if args.folder is None else ObjectModel.load(args.folder)
    print(f"wrote {object_sheet(obj, args.out)}")
    return 0


def _objects_import(args) -> int:
    import json

    from dextog_dist.objects.validate import generated_id, import_object

    dest = import_object(args.folder)
    obj_id = json.loads((dest / "parts.json").read_text())["id"]
    how = (f"known by its folder (its id {obj_id} is a generated object's)" if generated_id(obj_id)
           else f"use it by its id {obj_id}")
    print(f"imported into {dest}; {how}")
    return 0


def _objects_import_partnet(args) -> int:
    from dextog_dist.objects.partnet import VISUAL_GAP_TOLERANCE_M, import_partnet

    r = import_partnet(args.folder, args.family, size_mm=args.size_mm, joint=args.joint, labels=args.label,
                       out=args.out, collision=args.collision, mass_kg=args.mass_kg, object_id=args.id)
    print(f"imported {r.object_id} ({r.family}, joint {r.joint}, scale {r.scale:.4g} m per PartNet unit) into {r.folder}")
    print(f"collision pieces ({r.collision}): base {r.pieces['base']}, moving {r.pieces['moving']}; visual meshes: "
          f"{r.cleaned['duplicate_faces']} duplicate and {r.cleaned['internal_faces']} internal faces dropped, "
          f"{r.cleaned['flipped_faces']} turned outward")
    gap = (f"visual and collision surfaces agree within {1000 * VISUAL_GAP_TOLERANCE_M:g} mm" if r.visual_matches else
           f"the visual surface lies up to {r.visual_gap_mm['p95']:.3g} mm (95th percentile; max "
           f"{r.visual_gap_mm['max']:.3g} mm) from the collision surface")
    print(f"{gap}; clouds, SDF and penetration use the collision pieces")
    if r.replaced is not None:
        print(f"the id {r.object_id} named {r.replaced} before; it names the new folder now")
    print(f"use it by its id: --objects {r.object_id}, --object {r.object_id}, loop.objects: [{r.object_id}]")
    return 0


def _filter(args) -> int:
    from dextog_dist.config import load_config
    from dextog_dist.stages import filter_dataset

    from dextog_dist.dataset import check_output

    cfg = load_config(args.config, args.set)
    out = args.out or Path(f"{args.dataset}_{args.task}")
    check_output(out, args.dataset)
    rep = filter_dataset(args.dataset, args.task, out, cfg.rules, seed=cfg.seed, overwrite=args.overwrite)
    print(f"task {rep['task']}: {rep['passed']} of {rep['candidates']} task-agnostic grasps pass "
          f"({100 * rep['rate']:.3f} %)")
    print(f"{'object':22s} {'split':7s} {'candidates':>10s} {'passed':>7s} {'rate %':>8s}")
    for r in rep["objects"]:
        print(f"{r['object']:22s} {r['split']:7s} {r['candidates']:10d} {r['passed']:7d} {100 * r['rate']:8.3f}")
    print(f"wrote {out} (with filter_report.json)")
    return 0


def _object_from_arg(text: str):
    from dextog_dist.objects.library import resolve_object

    return resolve_object(text)


def _synthesize(args) -> int:
    from dextog_dist.config import load_config
    from dextog_dist.stages import synthesize_dataset
    from dextog_dist.hand.model import HandModel
    from dextog_dist.tasks import get_task

    cfg = load_config(args.config, args.set)
    hand = HandModel.from_config(cfg.hand)
    targets = [_object_from_arg(text) for text in args.objects]
    if args.task is not None:  # an object of another family has no part for the task's rule
        for text, obj in zip(args.objects, targets):
            if obj.family != get_task(args.task).family:
                raise ValueError(f"--task {args.task} is a task of {get_task(args.task).family} objects, "
                                 f"not of {text} ({obj.family})")
    r = synthesize_dataset(hand, targets, args.n, cfg, args.out, task=args.task, resume=args.resume,
                           overwrite=args.overwrite)
    rate = f" ({r['grasps'] / r['seconds']:.3f} per s of synthesis this run)" if r["seconds"] > 0 else ""
    print(f"{r['grasps']} grasps over {r['objects']} objects in {args.out}{rate}")
    return 0


def _train(args) -> int:
    from dextog_dist.config import load_config
    from dextog_dist.diffusion.data import load_training_set
    from dextog_dist.diffusion.train import build_model, init_model, train
    from dextog_dist.hand.model import HandModel
    from dextog_dist.language.encoder import TextEncoder
    from dextog_dist.tasks import get_task

    cfg = load_config(args.config, args.set)
    if args.init is not None and args.resume:
        raise ValueError("--init starts a new training run from a checkpoint's weights; --resume continues --out's: use one")
    for t in args.tasks or []:
        get_task(t)  # an unknown task fails here, before anything is loaded
    hand = HandModel.from_config(cfg.hand)
    enc = TextEncoder.from_config(cfg.text)
    d = cfg.diffusion
    data = load_training_set(args.datasets, hand, enc, d.object_points, d.object_clouds, tasks=args.tasks,
                             sources=args.sources, max_per_object=args.max_per_object, seed=cfg.seed)
    print(f"{len(data)} grasps, {len(data.object_ids)} objects, {len(data.texts)} distinct texts")
    if args.init is not None:
        model, d = init_model(args.init, hand, d, args.kind, cfg.text.encoder, enc.dim)
        print(f"fine-tuning {args.init} (its networks and pose space; this run's training settings)")
    else:
        model = build_model(args.kind, hand, d, enc.dim)
    r = train(model, data, d, args.out, kind=args.kind, text_encoder=cfg.text.encoder, resume=args.resume,
              seed=cfg.seed, epochs=args.epochs)
    if not r["new_steps"]:
        print(f"nothing to train: {args.out} has {r['steps']} steps over at least {args.epochs or d.epochs} epochs "
              "already; its checkpoint is unchanged")
        return 0
    print(f"trained {r['steps']} steps in {r['seconds']:.1f} s; final loss {r.get('loss', float('nan')):.4f}; "
          f"checkpoint {args.out}, log {args.out / 'train_log.csv'}")
    return 0


def _amplify(args) -> int:
    from dextog_dist.config import load_config
    from dextog_dist.loop.amplify import amplify

    cfg = load_config(args.config, args.set)
    log = amplify(args.dataset, args.task, args.out, cfg, iterations=args.iterations, samples=args.samples,
                  epochs=args.epochs, init=args.init, objects=args.objects, min_steps=args.min_steps,
                  min_q1=args.min_q1, overwrite=args.overwrite)
    for row in log:
        print(f"iteration {row['iteration']}: sampled {row['sampled']}, new valid {row['new_valid']}, "
              f"valid {row['valid']}, joint variance {row['mean_variance']:.2e}, mean range {row['mean_range']:.3f}, "
              f"mean Q1 of the new {row['q1_new']:.3f}")
    print(f"wrote {args.out / 'amplify_log.csv'} and {args.out / 'dataset'}")
    return 0


def _evaluate(args) -> int:
    import json

    from dextog_dist.config import load_config
    from dextog_dist.dataset import read_dataset
    from dextog_dist.evaluation.generator import evaluate_model
    from dextog_dist.diffusion.train import load_checkpoint
    from dextog_dist.hand.model import HandModel
    from dextog_dist.io import atomic_write_text
    from dextog_dist.objects.library import UNSEEN_SEEDS

    cfg = load_config(args.config, args.set)
    hand = HandModel.from_config(cfg.hand)
    model, _ = load_checkpoint(args.checkpoint, hand)
    objects = []
    for text in args.objects:
        obj = _object_from_arg(text)
        split = "unseen" if obj.seed_in(UNSEEN_SEEDS) else "seen"
        if args.split in (split, "all"):
            objects.append((obj, split))
    if not objects:
        raise ValueError(f"none of the objects is in the {args.split!r} split")
    analytic = [read_dataset(a) for a in args.analytic] if args.analytic else None
    rep = evaluate_model(model, objects, cfg, n=args.n, seed=cfg.seed, analytic=analytic, task_refine=args.task_refine,
                         partial=args.out)
    atomic_write_text(args.out, json.dumps(rep, indent=1) + "\n")
    for split, s in rep["summary"].items():
        print(f"{split}: {s['objects']} objects, {s['grasps']} grasps: Q1 {s['q1']:.4f}, penetration "
              f"{s['pen_cm_before']:.3f} -> {s['pen_cm']:.3f} cm, eta_f {s['eta_f_before']:.2f} -> {s['eta_f']:.2f}")
    for e in rep["language"]:
        ref = (f", analytic {e['rule_pass_analytic']:.3f} of {e['n_analytic']} ({e['analytic_ref']}; "
               f"x{e['ratio_train']:.1f})" if "rule_pass_analytic" in e else "")
        print(f"{e['object']} {e['task']}: rule pass train phrasing {e['rule_pass_train']:.3f}, held-out "
              f"{e['rule_pass_heldout']:.3f} (collision-free too: {e['rule_cf_pass_train']:.3f}, "
              f"{e['rule_cf_pass_heldout']:.3f}){ref}")
    print(f"wrote {args.out}")
    return 0


def _eval(args) -> int:
    from dextog_dist.config import load_config
    from dextog_dist.evaluation.report import fmt
    from dextog_dist.evaluation.tables import evaluate_run

    cfg = load_config(args.config, args.set)
    rep = evaluate_run(args.run_dir, cfg)
    for split in ("seen", "unseen"):
        for name, row in rep["tables"]["task_agnostic"]["rows"].items():
            if split in row:
                print(f"Table I {split:6s} {name:9s} Q1 {fmt(row[split]['q1'], 4)}  pen cm {fmt(row[split]['pen_cm'])}")
    for name, row in rep["tables"]["task_success"]["rows"].items():
        print(f"Table II {name:18s} " + "  ".join(f"{t} {fmt(c, percent=True)}" for t, c in row.items()))
    print(f"{rep['seconds']} s; wrote {args.run_dir / 'eval' / 'tables.json'} (render it: dextog report {args.run_dir})")
    return 0


def _report(args) -> int:
    from dextog_dist.evaluation.report import write_report

    path = write_report(args.run_dir, bench_dir=args.bench, pictures=not args.no_pictures)
    print(f"wrote {path}")
    return 0


def _task_grasps(ds, task_id: str, object_id: str | None):
    """(object entry, columns) of a dataset's grasps for a task's family (kind: the task's)."""
    import numpy as np

    from dextog_dist.tasks import get_task

    from dextog_dist.records import Columns as C

    task = get_task(task_id)
    out = []
    for o in ds.objects:
        if (task.family is not None and o["family"] != task.family) or (object_id and o["id"] != object_id):
            continue
        cols = ds.grasps(o["id"])
        if not cols:
            continue
        keep = cols[C.TASK] == task_id if task.task_oriented else np.ones(len(cols[C.TRANS]), bool)
        if keep.any():
            out.append((o, {k: v[keep] for k, v in cols.items()}))
    if not out:
        raise ValueError(f"{ds.root}: no grasps for task {task_id!r}" + (f" on {object_id}" if object_id else ""))
    return out


def _rl_train(args) -> int:
    import functools

    from dextog_dist.config import load_config
    from dextog_dist.dataset import read_dataset
    from dextog_dist.rl.env import ppo_env
    from dextog_dist.rl.ppo import train_ppo

    cfg = load_config(args.config, args.set)
    ds = read_dataset(args.dataset)
    # One env per object with grasps for the task (multi-object PPO: one policy for the task).
    groups = _task_grasps(ds, args.task, args.object)
    makers = [functools.partial(ppo_env, args.task, ds.object_folder(e["id"]), cols, ds.hand["name"], cfg.ppo)
              for e, cols in groups]
    print(f"PPO on {args.task} from {sum(len(c['trans']) for _, c in groups)} grasps of "
          f"{', '.join(e['id'] for e, _ in groups)} ({cfg.ppo.workers} env process(es))")
    log = train_ppo(makers, cfg.ppo, args.out, seed=cfg.seed, task=args.task, hand=ds.hand["name"],
                    objects=[e["id"] for e, _ in groups])
    last = log[-1]
    print(f"{last['frames']} frames in {last['seconds']:.0f} s; last batch: mean reward {last['mean_reward']:.3f}, "
          f"success {last['success_rate']:.2f}; wrote {args.out}")
    return 0


def _verify(args) -> int:
    import numpy as np

    from dextog_dist.config import load_config
    from dextog_dist.dataset import read_dataset, write_dataset
    from dextog_dist.hand.model import HandModel
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.records import Columns, Provenance, relabel
    from dextog_dist.stages import verdicts, verify

    from dextog_dist.dataset import check_output

    from dextog_dist.rl.ppo import policy_meta

    cfg = load_config(args.config, args.set)
    check_output(args.out, args.dataset)
    ds = read_dataset(args.dataset)
    hand = HandModel.from_name(ds.hand["name"])
    if args.policy is not None:
        policy_meta(args.policy)  # a folder that is no policy fails here, before any episode
    # Labelling starts by default; --held-out: starts no label uses (to judge labelled grasps).
    seeds = cfg.verify.held_out_seeds() if args.held_out else cfg.verify.label_seeds(cfg.seed * cfg.verify.starts)
    objects, grasps, total, passed = [], {}, 0, 0
    for entry, cols in _task_grasps(ds, args.task, None):
        obj = ObjectModel.load(ds.object_folder(entry["id"]))
        share = verify(args.task, obj, cols, hand.spec.name, cfg.ppo, policy=args.policy, seeds=seeds,
                       jitter=cfg.verify.jitter, progress=args.policy is None)
        ok = verdicts(share, cfg.verify.threshold)
        version = Columns.SCRIPTED if args.policy is None else int(policy_meta(args.policy).get("frames", 0))
        cols = relabel(cols, success=ok, share=share, start_seed=seeds[0], policy=version)
        cols[Columns.SOURCE] = np.where(ok == 1, Provenance.VERIFIED, cols[Columns.SOURCE])
        objects.append((obj, entry["split"]))
        grasps[entry["id"]] = cols
        total, passed = total + len(ok), passed + int(ok.sum())
        print(f"{entry['id']}: {int(ok.sum())} of {len(ok)} grasps complete {args.task}")
    tasks = sorted({str(t) for c in grasps.values() for t in c[Columns.TASK]})
    write_dataset(args.out, hand, objects, grasps, tasks, overwrite=args.overwrite)
    print(f"{passed} of {total} verified ({'PPO policy' if args.policy else 'scripted'}, share >= "
          f"{cfg.verify.threshold} over start seeds {seeds[0]}..{seeds[-1]}); wrote {args.out}")
    return 0


def _generate(args) -> int:
    from dextog_dist.config import load_config
    from dextog_dist.dataset import write_dataset
    from dextog_dist.diffusion.train import load_checkpoint
    from dextog_dist.grasp.metrics import collision_free_rate
    from dextog_dist.hand.model import HandModel
    from dextog_dist.language.encoder import TextEncoder
    from dextog_dist.objects.library import UNSEEN_SEEDS
    from dextog_dist.records import Provenance, to_columns
    from dextog_dist.stages import generate
    from dextog_dist.tasks import get_task

    cfg = load_config(args.config, args.set)
    if args.text and not args.text.strip():
        raise ValueError("--text is blank; give a task description, or leave --text out for task-agnostic grasps")
    hand = HandModel.from_config(cfg.hand)
    model, meta = load_checkpoint(args.checkpoint, hand)
    obj = _object_from_arg(args.object)
    task, why = (get_task(args.task).id, "--task") if args.task else infer_task(args.text, obj.family)
    enc = TextEncoder(meta["text_encoder"], use_cache=cfg.text.cache)
    out = generate(model, hand, obj, cfg, args.n, args.text, enc, task=task, seed=cfg.seed,
                   refine_steps=0 if args.no_refine else None, measure_q1="all")
    print(f"{args.n} grasps; penetration {float(out.pen_raw_cm.mean()):.3f} -> {float(out.pen_cm.mean()):.3f} cm, "
          f"eta_f {collision_free_rate(out.pen_raw_cm):.2f} -> {collision_free_rate(out.pen_cm):.2f}; "
          f"mean Q1 {float(out.q1.mean()):.4f}"
          + ("" if out.table_raw_cm is None else f"; under the table {float(out.table_raw_cm.mean()):.3f}"
             f" -> {float(out.table_cm.mean()):.3f} cm")
          + ("" if out.rule_ok is None else f"; {task}'s rule passed by {float(out.rule_ok.float().mean()):.2f}"))
    split = "unseen" if obj.seed_in(UNSEEN_SEEDS) else "seen"
    folder = write_dataset(args.out, hand, [(obj, split)], {obj.id: to_columns(out.records(hand, obj, Provenance.AMPLIFIED))},
                           [task], overwrite=args.overwrite)
    _grasp_sheet(hand, obj, out.pose[: min(4, args.n)], out.q1, folder / "grasps.png", args.text or "task-agnostic")
    print(f"wrote {folder} and {folder / 'grasps.png'} (grasps stored under task {task}: {why})")
    return 0


def infer_task(text: str, family: str) -> tuple[str, str]:
    """The task a description asks of an object of ``family`` -> (task id, why), for ``dextog
    generate`` without --task. A text with a word of the family's task affordances (the
    templates' "twist the cap off", "click the pen", held-out phrasings too) names that task;
    one without any is a plain grasp (lift_and_hold); one that reads as another family's task
    only is refused, since its grasps would be stored under a task the object cannot do."""
    import re

    from dextog_dist.language.templates import TASK_AGNOSTIC, load_vocabulary
    from dextog_dist.tasks import FAMILY_TASK

    if not text:
        return TASK_AGNOSTIC, "no --text: task-agnostic"
    vocab = load_vocabulary()
    words = set(re.findall(r"[a-z]+", text.lower()))

    def keywords(task: str) -> set[str]:
        # Affordance words that are not part names or actions ("cap" also names the part a
        # task-agnostic "grasp the cap" holds).
        aff = {w for s in vocab.affordances[task].values() for a in s for w in re.findall(r"[a-z]+", a)}
        other = {w for s in (*vocab.parts[task].values(), *vocab.actions.values()) for p in s
                 for w in re.findall(r"[a-z]+", p)}
        return {w for w in aff - other if len(w) > 3}

    def hits(task: str) -> set[str]:
        return {k for k in keywords(task) for w in words if w == k or (len(k) > 4 and w.startswith(k))}

    own = FAMILY_TASK.get(family)
    if own is not None and hits(own):
        return own, f"inferred from --text ({', '.join(sorted(hits(own)))}) and the object's family {family}"
    others = [t for t in vocab.tasks if t != own and t in FAMILY_TASK.values() and hits(t)]
    if others:
        raise ValueError(f"--text {text!r} reads as {', '.join(others)}, not a task of a {family}; give --task "
                         f"({own or TASK_AGNOSTIC} or {TASK_AGNOSTIC})")
    return TASK_AGNOSTIC, (f"--text names no action of {own}; give --task {own} to store them under it"
                           if own else "no --task")


def _grasp_sheet(hand, obj, pose, q1, path, title):
    from dextog_dist.hand.visual import render_png, scene_meshes
    from dextog_dist.objects.visual import object_meshes

    lp = hand.link_poses(pose)
    panels = [(scene_meshes(hand, lp[i]) + object_meshes(obj, 0.0), [], f"{title} | Q1 {float(q1[i]):.3f}")
              for i in range(pose.batch_size[0])]
    render_png([], path, panels=panels)


def _config_show(args) -> int:
    from dextog_dist.config import load_config, to_dict

    cfg = load_config(args.config, args.set)
    print(yaml.safe_dump(to_dict(cfg), sort_keys=False), end="")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dextog", description=__doc__)
    p.add_argument("--debug", action="store_true", help="show the traceback of an error (also DEXTOG_DEBUG=1)")
    sub = p.add_subparsers(dest="command", required=True)

    hand = sub.add_parser("hand", help="the hand model: info, pictures")
    hsub = hand.add_subparsers(dest="hand_command", required=True)
    info = hsub.add_parser("info", help="print the hand's assets, links and joint limits")
    info.add_argument("--hand", default="shadow", help="shipped hand name or a HandSpec YAML path")
    info.set_defaults(func=_hand_info)
    show = hsub.add_parser("show", help="render a hand pose to PNG (headless) and optionally GLB")
    show.add_argument("--hand", default="shadow")
    show.add_argument("--pose", default="open", help="a named pose of the spec (open, fist)")
    show.add_argument("--qpos", default="", help='joint values: "FFJ2=0.8,THJ4=1" or all J values in order')
    show.add_argument("--out", type=Path, default=Path("hand.png"))
    show.add_argument("--glb", type=Path, default=None, help="also write a glTF binary scene")
    show.set_defaults(func=_hand_show)

    objects = sub.add_parser("objects", help="the articulated object library")
    osub = objects.add_subparsers(dest="objects_command", required=True)
    from dextog_dist.objects.library import FAMILY_ORDER, SEEDS_PER_FAMILY

    ob = osub.add_parser("build", help="generate the benchmark set (and SDF grids) into the cache")
    ob.add_argument("--families", nargs="+", default=list(FAMILY_ORDER), choices=FAMILY_ORDER)
    ob.add_argument("--per-family", type=_positive_int, default=SEEDS_PER_FAMILY)
    ob.add_argument("--no-sdf", action="store_true", help="skip building the signed-distance grids")
    ob.set_defaults(func=_objects_build)
    osh = osub.add_parser("show", help="draw an object at rest and at its joint limit with its labels")
    osh.add_argument("family", nargs="?", choices=FAMILY_ORDER)
    osh.add_argument("seed", nargs="?", type=int, default=0)
    osh.add_argument("--folder", type=Path, default=None, help="an object folder instead of family/seed")
    osh.add_argument("--out", type=Path, default=Path("object.png"))
    osh.set_defaults(func=_objects_show)
    oi = osub.add_parser("import", help="validate an external object folder and add it to the cache")
    oi.add_argument("folder", type=Path)
    oi.set_defaults(func=_objects_import)
    from dextog_dist.objects.partnet import COLLISIONS, FAMILY_IMPORT

    op = osub.add_parser("import-partnet", help="convert a PartNet-Mobility folder (mobility.urdf) into an object")
    op.add_argument("folder", type=Path, help="the folder with mobility.urdf, semantics.txt, textured_objs/")
    op.add_argument("--family", required=True, choices=sorted(FAMILY_IMPORT), help="whose task the object serves")
    op.add_argument("--size-mm", type=float, default=None, help="largest extent at rest (default: the family's)")
    op.add_argument("--joint", default=None, help="the URDF joint the task moves (default: from the part names)")
    op.add_argument("--label", action="append", default=[], metavar="PART=LABEL",
                    help="label a part (semantics.txt name or link), e.g. lid=cap_surface")
    op.add_argument("--collision", default="coacd", choices=COLLISIONS,
                    help="coacd: decompose (cached by mesh hash); vhacd: the folder's *_vhacd.obj hulls (fast)")
    op.add_argument("--mass-kg", type=float, default=None, help="total mass (default: the family's)")
    op.add_argument("--id", default=None, help="the object's id (default: pm_FAMILY_FOLDERNAME)")
    op.add_argument("--out", type=Path, default=None, help="a new folder to write (default: the asset cache)")
    op.set_defaults(func=_objects_import_partnet)

    from dextog_dist.tasks import TASKS

    syn = sub.add_parser("synthesize", help="analytic task-agnostic grasps for objects -> a dataset")
    syn.add_argument("--objects", nargs="+", required=True, help="ids (bottle_003) or object folders")
    syn.add_argument("-n", type=_positive_int, default=128, help="grasps attempted per object")
    syn.add_argument("--out", type=Path, required=True)
    syn.add_argument("--overwrite", action="store_true")
    syn.add_argument("--resume", action="store_true",
                     help="continue a cut-off run: objects already in --out are kept, the rest synthesised")
    syn.add_argument("--task", default=None, choices=[t for t in TASKS if TASKS[t].task_oriented],
                     help="task-guided synthesis: hands start at the task's part, its soft rule joins the "
                          "energy, and only rule-passing grasps are kept (source rule)")
    syn.add_argument("--config", type=Path, default=None)
    syn.add_argument("--set", action="append", default=[], metavar="A.B=VALUE", help="e.g. synthesis.steps=500")
    syn.set_defaults(func=_synthesize)

    flt = sub.add_parser("filter", help="rule-filter a dataset's task-agnostic grasps for a task")
    flt.add_argument("dataset", type=Path)
    flt.add_argument("--task", required=True, choices=[t for t in TASKS if TASKS[t].task_oriented])
    flt.add_argument("--out", type=Path, default=None, help="output dataset (default: DATASET_TASK)")
    flt.add_argument("--overwrite", action="store_true")
    flt.add_argument("--config", type=Path, default=None)
    flt.add_argument("--set", action="append", default=[], metavar="A.B=VALUE", help="e.g. rules.pen_mm=3")
    flt.set_defaults(func=_filter)

    tr = sub.add_parser("train", help="train DexDiffu on datasets -> a checkpoint folder")
    tr.add_argument("datasets", nargs="+", type=Path)
    tr.add_argument("--out", type=Path, required=True, help="checkpoint folder")
    tr.add_argument("--kind", default="dexdiffu", choices=["dexdiffu", "cvae", "grasptta", "unidexgrasp"],
                    help="cvae: a text-conditioned CVAE; grasptta / unidexgrasp: the paper's GraspTTA-TOG and "
                         "UniDexGrasp-TOG baselines")
    tr.add_argument("--tasks", nargs="+", default=None, help="only grasps of these tasks")
    tr.add_argument("--sources", nargs="+", default=None, help="only grasps of these sources (analytic, rule, ...)")
    tr.add_argument("--epochs", type=_positive_int, default=None, help="default: diffusion.epochs")
    tr.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    tr.add_argument("--config", type=Path, default=None)
    tr.add_argument("--max-per-object", type=_positive_int, default=None,
                    help="at most N grasps of each object from each dataset (a seeded random subset)")
    tr.add_argument("--init", type=Path, default=None, help="fine-tune from this checkpoint's (EMA) weights")
    tr.add_argument("--set", action="append", default=[], metavar="A.B=VALUE", help="e.g. diffusion.batch=128")
    tr.set_defaults(func=_train)
    am = sub.add_parser("amplify", help="bootstrapped amplification of a task's rule-filtered grasps")
    am.add_argument("dataset", type=Path, help="a rule-filtered dataset (dextog filter)")
    am.add_argument("--task", required=True, choices=[t for t in TASKS if TASKS[t].task_oriented])
    am.add_argument("--out", type=Path, required=True)
    am.add_argument("--iterations", type=_positive_int, default=3)
    am.add_argument("--samples", type=_positive_int, default=10240, help="poses sampled per iteration (all objects)")
    am.add_argument("--epochs", type=_positive_int, default=50, help="training epochs per iteration")
    am.add_argument("--min-steps", type=int, default=0,
                    help="at least this many optimiser steps per iteration (a few grasps make one-step epochs)")
    am.add_argument("--init", type=Path, default=None, help="start from this DexDiffu checkpoint instead of scratch")
    am.add_argument("--min-q1", type=float, default=0.0,
                    help="keep only grasps with at least this Q1 as well (0: rule and penetration only, as the paper)")
    am.add_argument("--objects", nargs="+", default=[],
                    help="more seen objects of the task's family to sample on, besides the dataset's")
    am.add_argument("--overwrite", action="store_true", help="replace an earlier run in --out")
    am.add_argument("--config", type=Path, default=None)
    am.add_argument("--set", action="append", default=[], metavar="A.B=VALUE")
    am.set_defaults(func=_amplify)
    ev = sub.add_parser("eval-model", aliases=["evaluate"],
                        help="a trained generator's quality and language figures -> JSON (old name: evaluate)")
    ev.add_argument("--checkpoint", type=Path, required=True)
    ev.add_argument("--objects", nargs="+", required=True, help="object ids (bottle_008) or folders")
    ev.add_argument("--split", default="all", choices=["seen", "unseen", "all"])
    ev.add_argument("-n", type=_positive_int, default=64, help="samples per object and condition")
    ev.add_argument("--analytic", type=Path, nargs="+", default=None,
                    help="analytic datasets: the rule-pass reference (per object, else pooled over the family)")
    ev.add_argument("--out", type=Path, required=True, help="report JSON")
    ev.add_argument("--task-refine", action="store_true",
                    help="refine text-conditioned samples with their task's soft rule too (as amplify and the loop do)")
    ev.add_argument("--config", type=Path, default=None)
    ev.add_argument("--set", action="append", default=[], metavar="A.B=VALUE")
    ev.set_defaults(func=_evaluate)
    bm = sub.add_parser("eval", help="the benchmark: the paper's tables measured on a loop run -> RUN_DIR/eval")
    bm.add_argument("run_dir", type=Path, help="a run folder of python -m dextog_dist.loop (dataset + checkpoint)")
    bm.add_argument("--config", type=Path, default=None)
    bm.add_argument("--set", action="append", default=[], metavar="A.B=VALUE", help="e.g. eval.n=16 eval.seeds=[0]")
    bm.set_defaults(func=_eval)
    rp = sub.add_parser("report", help="Markdown report of an evaluated run (tables beside the paper's, plots)")
    rp.add_argument("run_dir", type=Path)
    rp.add_argument("--bench", type=Path, default=Path("bench/results"), help="saved bench/ figures")
    rp.add_argument("--no-pictures", action="store_true", help="skip the grasp picture sheet (slow to draw)")
    rp.set_defaults(func=_report)
    rl = sub.add_parser("rl", help="PPO policies for the tasks")
    rsub = rl.add_subparsers(dest="rl_command", required=True)
    rt = rsub.add_parser("train", help="train a goal-conditioned PPO policy on a task's grasps")
    rt.add_argument("--task", required=True, choices=sorted(TASKS))
    rt.add_argument("--dataset", type=Path, required=True, help="grasps to start episodes from")
    rt.add_argument("--object", default=None, help="one object id of the dataset (default: every object with grasps for the task, one env each)")
    rt.add_argument("--out", type=Path, required=True)
    rt.add_argument("--config", type=Path, default=None)
    rt.add_argument("--set", action="append", default=[], metavar="A.B=VALUE", help="e.g. ppo.total_frames=50000")
    rt.set_defaults(func=_rl_train)
    ve = sub.add_parser("verify", help="verify a dataset's grasps for a task in simulation -> a dataset")
    ve.add_argument("dataset", type=Path)
    ve.add_argument("--task", required=True, choices=sorted(TASKS))
    ve.add_argument("--policy", type=Path, default=None, help="a PPO policy folder (default: the scripted verifier)")
    ve.add_argument("--held-out", action="store_true",
                    help="verify on held-out starts (verify.held_out_seed on) instead of the labelling ones")
    ve.add_argument("--out", type=Path, required=True)
    ve.add_argument("--overwrite", action="store_true")
    ve.add_argument("--config", type=Path, default=None)
    ve.add_argument("--set", action="append", default=[], metavar="A.B=VALUE")
    ve.set_defaults(func=_verify)
    ge = sub.add_parser("generate", help="sample and refine grasps for an object -> a dataset + picture")
    ge.add_argument("--checkpoint", type=Path, required=True)
    ge.add_argument("--object", required=True, help="an object id (bottle_003) or folder")
    ge.add_argument("--text", default="", help="the task description; empty: task-agnostic")
    ge.add_argument("--task", default=None,
                    help="task id recorded with the grasps (default: inferred from --text and the object's family)")
    ge.add_argument("-n", type=_positive_int, default=64)
    ge.add_argument("--out", type=Path, required=True)
    ge.add_argument("--overwrite", action="store_true")
    ge.add_argument("--no-refine", action="store_true", help="skip the test-time penetration descent")
    ge.add_argument("--config", type=Path, default=None)
    ge.add_argument("--set", action="append", default=[], metavar="A.B=VALUE", help="e.g. diffusion.sample_steps=20")
    ge.set_defaults(func=_generate)

    config = sub.add_parser("config", help="the resolved configuration")
    csub = config.add_subparsers(dest="config_command", required=True)
    cshow = csub.add_parser("show", help="print defaults + YAML file + overrides, as YAML")
    cshow.add_argument("--config", type=Path, default=None, help="a YAML file of overrides (configs/*.yaml)")
    cshow.add_argument("--set", action="append", default=[], metavar="A.B=VALUE", help="override one field")
    cshow.set_defaults(func=_config_show)
    return p


def _command(args) -> str:
    """The subcommand as typed: "rl train", "objects import", "filter", ..."""
    sub = [getattr(args, k) for k in ("hand_command", "objects_command", "rl_command", "config_command")
           if getattr(args, k, None)]
    return " ".join([args.command, *sub])


def error_line(command: str, e: BaseException) -> str:
    """One line for a failure: the command, then what was wrong (a bare KeyError's key alone
    says nothing, so it is named as a missing field)."""
    if isinstance(e, KeyError):
        what = f"missing field {e.args[0]!r}" if e.args else "missing field"
    else:
        what = str(e.args[0]) if e.args and isinstance(e.args[0], str) else str(e)
    return f"dextog {command}: {' '.join(what.split())}"


def main(argv: list[str] | None = None) -> int:
    import os

    args = build_parser().parse_args(argv)
    from dextog_dist.config import ConfigError
    from dextog_dist.errors import AssetError
    from dextog_dist.hand.spec import HandSpecError

    debug = args.debug or bool(os.environ.get("DEXTOG_DEBUG"))
    try:
        return args.func(args)
    except (ConfigError, HandSpecError, AssetError, KeyError, ValueError, OSError) as e:
        # Bad input (or a file that cannot be read or written) gets one clear line; --debug
        # shows the traceback, to tell a bug from bad input.
        if debug:
            raise
        print(error_line(_command(args), e), file=sys.stderr)
        return 2
    except Exception as e:  # a bug: still one line, and how to see more
        if debug:
            raise
        print(error_line(_command(args), e) + f" (internal error {type(e).__name__}; rerun with --debug)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
