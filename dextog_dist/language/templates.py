"""Task descriptions from templates over (action, part, affordance) triplets.

``templates.yaml`` beside this file holds the templates and attributes, split into ``train``
(what DexDiffu sees) and ``heldout`` (new templates and new phrasings, never used in training,
for measuring generalisation to new wording). Task-agnostic descriptions drop the affordance.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

TEMPLATES_FILE = Path(__file__).with_name("templates.yaml")
TASK_AGNOSTIC = "lift_and_hold"
SPLITS = ("train", "heldout")


class TemplateError(ValueError):
    """The template file is malformed, or a task or split is unknown."""


@dataclass(frozen=True)
class Vocabulary:
    templates: dict[str, tuple[str, ...]]  # split -> templates with {action} {part} {affordance}
    agnostic_templates: dict[str, tuple[str, ...]]  # split -> templates with {action} {part}
    actions: dict[str, tuple[str, ...]]
    parts: dict[str, dict[str, tuple[str, ...]]]  # task -> split -> parts
    affordances: dict[str, dict[str, tuple[str, ...]]]

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(self.parts)


def _split(d, what: str) -> dict[str, tuple[str, ...]]:
    if not isinstance(d, dict) or set(d) != set(SPLITS):
        raise TemplateError(f"{what}: needs exactly the keys {SPLITS}")
    return {k: tuple(str(x) for x in d[k] or ()) for k in SPLITS}


@lru_cache(maxsize=4)
def load_vocabulary(path: Path = TEMPLATES_FILE) -> Vocabulary:
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as e:
        raise TemplateError(f"cannot read templates {path}: {e}") from e
    if doc.get("format") != "dextog-templates" or doc.get("version") != 1:
        raise TemplateError(f"{path}: expected format dextog-templates version 1")
    templates = _split(doc["templates"], "templates")
    agnostic = _split(doc["agnostic_templates"], "agnostic_templates")
    for split, ts in templates.items():
        for t in ts:
            if not all(s in t for s in ("{action}", "{part}", "{affordance}")):
                raise TemplateError(f"template {t!r} must use {{action}}, {{part}} and {{affordance}}")
    for split, ts in agnostic.items():
        for t in ts:
            if "{affordance}" in t or not all(s in t for s in ("{action}", "{part}")):
                raise TemplateError(f"task-agnostic template {t!r} must use {{action}} and {{part}} only")
    tasks = doc["tasks"]
    parts = {k: _split(v["parts"], f"tasks.{k}.parts") for k, v in tasks.items()}
    affs = {k: _split(v["affordances"], f"tasks.{k}.affordances") for k, v in tasks.items()}
    return Vocabulary(templates, agnostic, _split(doc["actions"], "actions"), parts, affs)


def descriptions(task: str, split: str = "train", vocab: Vocabulary | None = None) -> list[str]:
    """Every description of a task in a split (held-out: at least one held-out element each).

    Train descriptions combine only train templates and attributes. Held-out descriptions are the
    combinations that use at least one held-out template, action, part or affordance, so none of
    them can appear in training.
    """
    vocab = vocab or load_vocabulary()
    if task not in vocab.parts:
        raise TemplateError(f"unknown task {task!r}; tasks: {sorted(vocab.parts)}")
    if split not in SPLITS:
        raise TemplateError(f"unknown split {split!r}; splits: {SPLITS}")
    agnostic = task == TASK_AGNOSTIC or not any(vocab.affordances[task].values())
    pools = []
    for s in SPLITS:
        t = (vocab.agnostic_templates if agnostic else vocab.templates)[s]
        pools.append({"template": t, "action": vocab.actions[s], "part": vocab.parts[task][s],
                      "affordance": vocab.affordances[task][s] if not agnostic else ("",)})
    keys = ("template", "action", "part", "affordance")
    out = set()
    for choice in itertools.product(SPLITS, repeat=4):
        is_heldout = "heldout" in choice
        if (split == "heldout") != is_heldout:
            continue
        lists = [pools[SPLITS.index(c)][k] for c, k in zip(choice, keys)]
        if agnostic and choice[3] == "heldout":
            continue  # no affordance slot: the affordance's split is not a choice
        for tpl, action, part, aff in itertools.product(*lists):
            out.add(tpl.format(action=action, part=part, affordance=aff))
    return sorted(out)


def sample_descriptions(task: str, n: int, seed: int = 0, split: str = "train") -> list[str]:
    """n descriptions drawn uniformly (with replacement) from a task's split, seeded."""
    pool = descriptions(task, split)
    if not pool:
        raise TemplateError(f"task {task!r} has no {split} descriptions")
    idx = np.random.default_rng([seed, sum(map(ord, task)), SPLITS.index(split)]).integers(len(pool), size=n)
    return [pool[i] for i in idx]
