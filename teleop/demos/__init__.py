"""Scripted demonstrators: one per task, each with named failure modes."""

from teleop.demos.base import ActionSource, Demonstrator
from teleop.demos.registry import DEMOS, load, modes

__all__ = ["DEMOS", "ActionSource", "Demonstrator", "load", "modes"]
