"""Contact-rich tasks: objects built into the scene, randomized resets and success predicates."""

from teleop.tasks.base import Task, TaskConfig
from teleop.tasks.registry import TASKS, load, names

__all__ = ["TASKS", "Task", "TaskConfig", "load", "names"]
