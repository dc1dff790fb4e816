"""Task descriptions: counts the paper names, held-out wording, seeded sampling."""

from __future__ import annotations

import re

import pytest

from dextog_dist.language.templates import TemplateError, descriptions, load_vocabulary, sample_descriptions
from dextog_dist.tasks import TASKS


def test_counts_meet_the_papers_scheme():
    v = load_vocabulary()
    assert len(v.templates["train"]) >= 22
    assert len(v.actions["train"]) >= 5
    assert sum(len(p["train"]) for p in v.parts.values()) >= 16
    assert sum(len(a["train"]) for a in v.affordances.values()) >= 18
    assert set(v.tasks) == set(TASKS)


@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_task_has_train_and_heldout_descriptions_that_never_overlap(task):
    train, held = descriptions(task, "train"), descriptions(task, "heldout")
    assert len(train) > 50 and len(held) > 20
    assert not set(train) & set(held)
    v = load_vocabulary()
    words = v.actions["heldout"] + v.parts[task]["heldout"] + v.affordances[task]["heldout"]
    templates = v.templates["heldout"] + v.agnostic_templates["heldout"]

    def uses_template(text, tpl):  # every literal fragment of the template appears, in order
        pos = 0
        for frag in re.split(r"\{\w+\}", tpl):
            frag = frag.strip()
            if frag:
                pos = text.find(frag, pos)
                if pos < 0:
                    return False
        return True

    for text in held:  # each held-out description carries at least one held-out element
        assert any(w in text for w in words) or any(uses_template(text, t) for t in templates), text


def test_task_agnostic_descriptions_drop_the_affordance():
    v = load_vocabulary()
    affs = {a for t in v.affordances.values() for a in t["train"]}
    for text in descriptions("lift_and_hold"):
        assert not any(a in text for a in affs)


def test_sampler_is_seeded():
    assert sample_descriptions("pen_press", 8, seed=1) == sample_descriptions("pen_press", 8, seed=1)
    assert sample_descriptions("pen_press", 8, seed=1) != sample_descriptions("pen_press", 8, seed=2)
    assert set(sample_descriptions("pen_press", 50, seed=3)) <= set(descriptions("pen_press"))


def test_unknown_task_and_split():
    with pytest.raises(TemplateError, match="unknown task"):
        descriptions("juggle")
    with pytest.raises(TemplateError, match="unknown split"):
        descriptions("pen_press", "test")
