"""Tasks as data: the paper's constants and consistency with the object library."""

from __future__ import annotations

import pytest

from dextog_dist.objects.families import FAMILIES
from dextog_dist.tasks import FAMILY_TASK, TASKS, Task, UnknownTaskError, get_task, hand_clears_table


def test_six_tasks_with_the_papers_constants():
    assert set(TASKS) == {"stapler_click", "spray_press", "spray_trigger", "cap_twist", "pen_press", "lift_and_hold"}
    for t in TASKS.values():
        r = t.reward
        assert (r.alpha_task, r.alpha_lift, r.alpha_complete, r.alpha_drop, r.h_max) == (80, 10, 50, 10, 0.15)
    assert get_task("stapler_click").success_height == 0.10 and get_task("stapler_click").success_theta == 0.6
    cap = get_task("cap_twist")
    assert cap.fixed_base and cap.success_height is None and cap.placement == "upright"
    assert get_task("pen_press").placement == "random_on_ground"
    assert get_task("spray_trigger").placement == "upright"
    assert not get_task("lift_and_hold").task_oriented and get_task("lift_and_hold").success_theta is None


def test_every_family_has_one_task_whose_parts_it_labels(objects):
    assert set(FAMILY_TASK) == set(FAMILIES)
    for family, task_id in FAMILY_TASK.items():
        obj = objects(family, 0)
        for part in get_task(task_id).affordance_parts:
            assert part in obj.labels or part in obj.label_positions, (family, part)


def test_unknown_task_is_named():
    with pytest.raises(UnknownTaskError, match="juggle"):
        get_task("juggle")


def test_the_pen_starts_held_and_every_other_object_on_a_table():
    """Only the pen's task starts held (its support leaves the hand alone); grasps of every other
    family, and task-agnostic ones of an unnamed family, keep the hand above the table."""
    assert {t.id for t in TASKS.values() if t.support == "held"} == {"pen_press"}
    assert not hand_clears_table("pen")
    assert all(hand_clears_table(f) for f in FAMILIES if f != "pen")
    assert hand_clears_table(None) and hand_clears_table("external")
    with pytest.raises(ValueError, match="support must be one of"):
        Task("x", None, "x", (), (), 0.1, None, "upright", support="shelf")
