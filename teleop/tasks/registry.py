"""The task registry: a plain dict from name to task class."""

from __future__ import annotations

from teleop.errors import InvalidName
from teleop.tasks.base import Task
from teleop.tasks.insert_lampshade import InsertLampshadeTask
from teleop.tasks.insert_table_leg import InsertTableLegTask
from teleop.tasks.pick_place_plate import PickPlacePlateTask
from teleop.tasks.press_button import PressButtonTask
from teleop.tasks.push import PushTask
from teleop.tasks.rack_plate import RackPlateTask
from teleop.tasks.scribble_marker import ScribbleMarkerTask
from teleop.tasks.stack_cubes import StackCubesTask
from teleop.tasks.wipe_cloth import WipeClothTask

TASKS: dict[str, type[Task]] = {
    PushTask.name: PushTask,
    PressButtonTask.name: PressButtonTask,
    WipeClothTask.name: WipeClothTask,
    StackCubesTask.name: StackCubesTask,
    PickPlacePlateTask.name: PickPlacePlateTask,
    InsertTableLegTask.name: InsertTableLegTask,
    InsertLampshadeTask.name: InsertLampshadeTask,
    ScribbleMarkerTask.name: ScribbleMarkerTask,
    RackPlateTask.name: RackPlateTask,
}


def names() -> list[str]:
    return sorted(TASKS)


def load(name: str) -> Task:
    """A new task instance with its default config; unknown names raise with the list of tasks."""
    if name not in TASKS:
        raise InvalidName("task", name, TASKS)
    return TASKS[name]()
