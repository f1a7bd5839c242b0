"""Demonstrators by task name (a plain dict)."""

from __future__ import annotations

from teleop.demos.base import Demonstrator
from teleop.demos.explore import EXPLORE, Explorer
from teleop.demos.insert_lampshade import InsertLampshadeDemonstrator
from teleop.demos.insert_table_leg import InsertTableLegDemonstrator
from teleop.demos.pick_place_plate import PickPlacePlateDemonstrator
from teleop.demos.press_button import PressButtonDemonstrator
from teleop.demos.push import PushDemonstrator
from teleop.demos.rack_plate import RackPlateDemonstrator
from teleop.demos.scribble_marker import ScribbleMarkerDemonstrator
from teleop.demos.stack_cubes import StackCubesDemonstrator
from teleop.demos.wipe_cloth import WipeClothDemonstrator
from teleop.errors import InvalidName

DEMOS: dict[str, type[Demonstrator]] = {
    "push": PushDemonstrator,
    "press_button": PressButtonDemonstrator,
    "wipe_cloth": WipeClothDemonstrator,
    "stack_cubes": StackCubesDemonstrator,
    "pick_place_plate": PickPlacePlateDemonstrator,
    "insert_table_leg": InsertTableLegDemonstrator,
    "insert_lampshade": InsertLampshadeDemonstrator,
    "scribble_marker": ScribbleMarkerDemonstrator,
    "rack_plate": RackPlateDemonstrator,
}


def modes(task: str) -> tuple[str, ...]:
    """``success`` followed by the task demonstrator's failure modes."""
    if task not in DEMOS:
        raise InvalidName("demonstrator task", task, DEMOS)
    return DEMOS[task].modes()


def load(task: str, mode: str = "success", ctrl_dt: float = 1.0 / 30.0, seed: int = 0) -> Demonstrator | Explorer:
    """The task's demonstrator in ``mode`` (``success``, a failure mode, or ``explore``: the success
    demonstrator with the wrist wandering off its path and back, :class:`~teleop.demos.explore.Explorer`)."""
    if task not in DEMOS:
        raise InvalidName("demonstrator task", task, DEMOS)
    if mode == EXPLORE:
        return Explorer(DEMOS[task](mode="success", ctrl_dt=ctrl_dt, seed=seed), ctrl_dt, seed)
    if mode not in DEMOS[task].modes():
        raise InvalidName("demonstrator mode", mode, (*DEMOS[task].modes(), EXPLORE))
    return DEMOS[task](mode=mode, ctrl_dt=ctrl_dt, seed=seed)
