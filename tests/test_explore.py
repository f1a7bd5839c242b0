"""Exploration episodes: the demonstrator's path plus a bounded excursion of the wrist target."""

from __future__ import annotations

import numpy as np
import pytest

from teleop import demos
from teleop.action import Action
from teleop.demos.explore import EXPLORE, Explorer
from teleop.errors import InvalidName
from vtdata.collect.record import assign_modes


class _Still:
    """A demonstrator that holds still for ``steps`` steps, in one phase."""

    phase = "hold"

    def __init__(self, steps: int) -> None:
        self.left = steps

    def reset(self, frame) -> None:
        pass

    def act(self, frame) -> Action | None:
        self.left -= 1
        return Action.hold(0.3) if self.left >= 0 else None

    def close(self) -> None:
        pass


def test_the_excursion_has_the_set_spread_returns_to_the_path_and_keeps_the_demonstrators_commands():
    dt, std, tau = 1 / 30, 0.04, 0.6
    explorer = Explorer(_Still(6000), dt, seed=3, std=std, tau=tau)  # type: ignore[arg-type]
    explorer.reset(None)  # type: ignore[arg-type]
    target, path = np.zeros(3), []
    while (action := explorer.act(None)) is not None:  # type: ignore[arg-type]
        target = target + action.dpos
        path.append(target.copy())
        assert action.hand == 0.3 and np.allclose(action.dquat, [1, 0, 0, 0])
    path = np.array(path)  # (T, 3): the wrist target's offset from the still demonstrator's
    assert np.allclose(path[-1], explorer.offset)
    assert np.all(np.abs(path[300:].std(0) / std - 1) < 0.35)  # stationary spread per axis
    lag = round(tau / dt)  # correlation falls to about exp(-1) over tau: it comes back
    x = path[300:, 0]
    corr = np.corrcoef(x[:-lag], x[lag:])[0, 1]
    assert 0.15 < corr < 0.6, corr
    assert explorer.phase == "hold"


def test_explore_is_a_mode_of_every_task_and_others_are_named():
    for task in demos.DEMOS:
        assert isinstance(demos.load(task, EXPLORE, seed=1), Explorer)
    with pytest.raises(InvalidName, match="explore"):
        demos.load("push", "wobble")


def test_explore_episodes_are_taken_from_the_non_failures():
    modes = assign_modes(20, 0.25, ("hover", "topple"), seed=4, explore_rate=0.5)
    assert modes.count(EXPLORE) == 10 and modes.count("hover") + modes.count("topple") == 5
    assert assign_modes(20, 0.25, ("hover", "topple"), seed=4) == [
        "success" if m == EXPLORE else m for m in modes
    ]  # the failures sit where they would without exploration
