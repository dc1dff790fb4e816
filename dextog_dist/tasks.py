"""The tasks, as data: DexTOG's five task-oriented tasks and the task-agnostic lift-and-hold.

Figures from the paper: success is object height over 10 cm and normalised joint over 0.6;
reward alpha = (80, 10, 50, 10) for (task, lift, completion, drop penalty), h_max = 15 cm.
Cap twisting holds the bottle fixed, so its height terms do not apply (success = theta only).
"""

from __future__ import annotations

from dataclasses import dataclass

from dextog_dist.language.templates import TASK_AGNOSTIC

SUPPORTS = ("table", "held")


@dataclass(frozen=True)
class Reward:
    alpha_task: float = 80.0  # r_t = alpha1 (theta - theta0)
    alpha_lift: float = 10.0  # r_l = alpha2 min(h - h0, h_max)
    alpha_complete: float = 50.0  # r_c = alpha3 [h > h_hat and theta > theta_hat]
    alpha_drop: float = 10.0  # p_d = -alpha4 dist(palm, object)
    h_max: float = 0.15  # m


@dataclass(frozen=True)
class Task:
    id: str
    family: str | None  # object family; None: any object (task-agnostic)
    title: str
    affordance_parts: tuple[str, ...]  # labelled parts the rule looks at
    rule_fingers: tuple[str, ...]  # finger roles the rule uses
    success_height: float | None  # m above the start; None: height not required
    success_theta: float | None  # normalised joint; None: joint not required
    placement: str  # "upright" | "random_on_ground"
    fixed_base: bool = False  # the object's base is held fixed (cap twisting)
    # What the object rests on where the task starts. "table": a table the hand must stay above
    # (synthesis keeps every hand primitive over z = 0; the hand collides with it in simulation).
    # "held": the task starts with the object in the hand, the paper's pen ("a ballpoint pen is
    # held, and one of the fingers is ready to press the button"): it rests at the same pose on a
    # support that only the object touches, which stands in for the hand's hold until the grip
    # closes (the hand lifts it off, so success still asks the 10 cm rise), and synthesis floats
    # the object as the paper's synthesis does. Why the pen: lying on a table its button is so
    # low that no Shadow-hand pose has a pad on it and the thumb on the barrel without distal
    # links under the table top (docs/experiments/code-rules-tasks.md#e-pen-held).
    support: str = "table"
    reward: Reward = Reward()

    def __post_init__(self):
        if self.support not in SUPPORTS:
            raise ValueError(f"task {self.id!r}: support must be one of {SUPPORTS}, got {self.support!r}")

    @property
    def task_oriented(self) -> bool:
        return self.id != TASK_AGNOSTIC


TASKS: dict[str, Task] = {t.id: t for t in (
    Task("stapler_click", "stapler", "stapler clicking", ("top_surface", "bottom_surface"),
         ("thumb", "index", "middle"), 0.10, 0.6, "random_on_ground"),
    Task("spray_press", "spray_press", "spray bottle pressing", ("button_top_surface",),
         ("thumb", "index"), 0.10, 0.6, "upright"),
    Task("spray_trigger", "spray_trigger", "spray bottle triggering", ("trigger_outer_surface",),
         ("index",), 0.10, 0.6, "upright"),
    Task("cap_twist", "bottle", "bottle cap twisting", ("cap_centre",),
         ("thumb", "index", "middle", "ring", "little"), None, 0.6, "upright", fixed_base=True),
    Task("pen_press", "pen", "ballpoint pen pressing", ("button_top_surface",),
         ("thumb", "index"), 0.10, 0.6, "random_on_ground", support="held"),
    Task(TASK_AGNOSTIC, None, "lift and hold", (), (), 0.10, None, "upright"),
)}

FAMILY_TASK = {t.family: t.id for t in TASKS.values() if t.family is not None}


class UnknownTaskError(KeyError):
    def __str__(self) -> str:
        return str(self.args[0])


def hand_clears_table(family: str | None) -> bool:
    """Whether grasps of ``family``'s objects keep the hand above the table they rest on (False
    for a family whose task starts held, ``Task.support``; True for the task-agnostic None)."""
    return TASKS[FAMILY_TASK.get(family, TASK_AGNOSTIC)].support == "table"


def get_task(task_id: str) -> Task:
    if task_id not in TASKS:
        raise UnknownTaskError(f"unknown task {task_id!r}; tasks: {sorted(TASKS)}")
    return TASKS[task_id]
