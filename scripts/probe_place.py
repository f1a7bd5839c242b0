"""Where a pick-and-place demonstrator leaves the object, seed by seed, with its release settings overridden.

Runs a task's ``success``-mode demonstrator (no rendering) from each seed and prints, per seed, whether
the task succeeded, the held object's offset from the place target's centre at each phase boundary of
the place, and where it came to rest; the last line is the success count. ``--set NAME=VALUE`` overrides
a class attribute of the demonstrator (its release settings: ``release_shift``, ``release_clearance``,
``release_steps``, ``release_hold``; see :class:`teleop.demos.grasp.PickPlaceDemonstrator`)::

    python scripts/probe_place.py --task stack_cubes --seeds 10000 10 --set release_shift=0.0

The offset is of object 0 from object 1 (stack_cubes: the blue cube over the yellow one).
"""

from __future__ import annotations

import argparse
import ast
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from teleop import demos
from teleop.env import EnvConfig, SimEnv
from teleop.tasks.base import up_axis

PLACE_PHASES = ("align", "lower", "release", "retreat", "done")


def describe(state: np.ndarray) -> str:
    """Object 0's xy offset from object 1 [cm], its height [cm] and how upright it is (z of its up axis)."""
    off = 100 * (state[:2] - state[7:9])
    return f"({off[0]:+.1f}, {off[1]:+.1f}) cm, z {100 * state[2]:.1f} cm, up {up_axis(state[3:7])[2]:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="stack_cubes")
    parser.add_argument("--seeds", type=int, nargs=2, default=(10000, 10), metavar=("FIRST", "N"))
    parser.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE", help="Demonstrator attributes.")
    parser.add_argument("--seconds", type=float, default=40.0, help="Longest episode [s].")
    args = parser.parse_args()
    env = SimEnv(args.task, EnvConfig(render_camera=False, render_tactile=False))
    cls = type(demos.load(args.task, "success", env.config.ctrl_dt, seed=0))
    for item in args.set:
        name, _, value = item.partition("=")
        if not hasattr(cls, name):
            parser.error(f"{cls.__name__} has no attribute {name!r}")
        setattr(cls, name, ast.literal_eval(value))
    first, n = args.seeds
    successes = 0
    for seed in range(first, first + n):
        demo = demos.load(args.task, "success", env.config.ctrl_dt, seed=seed)
        frame = env.reset(seed)
        demo.reset(frame)
        marks, last = [], ""
        for _ in range(round(args.seconds / env.config.ctrl_dt)):
            if demo.phase != last and demo.phase in PLACE_PHASES:
                marks.append(f"{demo.phase}: {describe(frame.env_state)}")
            last = demo.phase
            action = demo.act(frame)
            if action is None:
                break
            frame = env.step(action)
        success = env.task.success(env.model, env.data)
        successes += success
        print(f"{seed} {'success' if success else 'FAIL'}  rest: {describe(frame.env_state)}")
        print("    " + " | ".join(marks))
    print(f"{args.task}: {successes}/{n} with {args.set or 'the defaults'}")


if __name__ == "__main__":
    main()
