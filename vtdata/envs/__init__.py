"""Gymnasium environments of every task, ``vtdata/<Task>-v0`` (``vtdata/Push-v0``, ``vtdata/PressButton-v0``,
...), registered when this package is imported (``import vtdata.envs``; or
``gymnasium.make("vtdata.envs:vtdata/Push-v0")``, which imports it)."""

from __future__ import annotations

import gymnasium

from teleop.tasks import names
from vtdata.envs.gym_env import VtdataEnv, env_id

for _task in names():
    if env_id(_task) not in gymnasium.registry:
        gymnasium.register(id=env_id(_task), entry_point="vtdata.envs.gym_env:VtdataEnv", kwargs={"task": _task})

__all__ = ["VtdataEnv", "env_id"]
