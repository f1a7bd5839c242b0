"""One task of the simulator as a Gymnasium environment, observed and acted on in the dataset's own terms.

Observations are a ``Dict`` with the dataset's feature names and shapes (the scene and four tactile
images, ``observation.state``, ``observation.tactile_force``, ``observation.environment_state``); actions
are the dataset's 8-D ``action`` (wrist translation [m], wrist rotation as a quaternion wxyz, hand
closure 0..1). ``reset(seed=s)`` starts from exactly the state the recorder's episode of seed ``s``
starts from; an episode terminates when the task's predicate holds and is truncated at ``max_seconds``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from teleop.env import EnvConfig, Frame, SimEnv
from vtdata.dataset import schema

OBS_TYPES = ("dataset", "lerobot")
MAX_STEP_M = 0.05  # largest wrist translation per control step in the action space [m] (1.5 m/s at 30 Hz)


def env_id(task: str) -> str:
    """``vtdata/<Task>-v0`` of a task registry name (``press_button`` -> ``vtdata/PressButton-v0``)."""
    return "vtdata/" + "".join(part.capitalize() for part in task.split("_")) + "-v0"


class VtdataEnv(gymnasium.Env):
    """A task of :class:`teleop.env.SimEnv` behind Gymnasium's API, without changing it.

    Args:
        task: Task registry name.
        max_seconds: Episode length at which it is truncated [s] (the recorder's default).
        render_mode: ``rgb_array`` (the scene camera image) or None.
        env_config: Simulation settings (the recording's, for a policy trained on a dataset).
        obs_type: ``dataset`` (the dataset's feature names) or ``lerobot`` (LeRobot's env convention, which
            its ``preprocess_observation`` maps back to the dataset's names: ``pixels`` with ``scene`` and
            ``tactile_<finger>``, ``agent_pos``, ``environment_state``, and ``robot_state.tactile_force``
            for the ``lerobot_env_vtdata`` plugin's processor).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": schema.FPS}  # noqa: RUF012  (Gymnasium's own attribute)

    def __init__(
        self,
        task: str = "push",
        max_seconds: float = 12.0,
        render_mode: str | None = None,
        env_config: EnvConfig | None = None,
        obs_type: str = "dataset",
    ) -> None:
        if obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type must be one of {', '.join(OBS_TYPES)}, got {obs_type!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be rgb_array or None, got {render_mode!r}")
        if not max_seconds > 0:
            raise ValueError(f"max_seconds must be > 0, got {max_seconds}")
        self.render_mode = render_mode
        self.obs_type = obs_type
        self.sim = SimEnv(task, env_config or EnvConfig())
        self.task = task  # what LeRobot's evaluation asks a vector env for, to condition the policy on
        self.task_description = self.sim.task.instruction
        cfg = self.sim.config
        self.max_steps = round(max_seconds / cfg.ctrl_dt)
        image = (cfg.camera_height, cfg.camera_width, 3)
        touch = (cfg.tactile.height, cfg.tactile.width, 3)
        fingers = self.sim.fingers
        n_env = len(self.sim.task.environment_names())
        boxes: dict[str, spaces.Space] = {
            schema.SCENE_KEY: spaces.Box(0, 255, image, np.uint8),
            **{schema.tactile_key(f): spaces.Box(0, 255, touch, np.uint8) for f in fingers},
            schema.STATE_KEY: spaces.Box(-np.inf, np.inf, (len(schema.state_names()),), np.float32),
            schema.FORCE_KEY: spaces.Box(-np.inf, np.inf, (3 * len(fingers),), np.float32),
            schema.ENV_KEY: spaces.Box(-np.inf, np.inf, (n_env,), np.float32),
        }
        if obs_type == "dataset":
            self.observation_space = spaces.Dict(boxes)
        else:
            nested = self._lerobot(boxes)
            self.observation_space = spaces.Dict(
                {k: spaces.Dict(v) if isinstance(v, dict) else v for k, v in nested.items()}
            )
        low = np.array([-MAX_STEP_M] * 3 + [-1.0] * 4 + [0.0], np.float32)
        high = np.array([MAX_STEP_M] * 3 + [1.0] * 4 + [1.0], np.float32)
        self.action_space = spaces.Box(low, high, dtype=np.float32)
        self._low, self._high = low.astype(np.float64), high.astype(np.float64)
        self._frame: Frame | None = None
        self._steps = 0
        self._seed: int | None = None  # of the current episode, when reset() was given one
        self.episode_lengths: dict[int, int] = {}  # steps each seeded episode took to end (success or time limit)

    @staticmethod
    def _lerobot(values: dict[str, Any]) -> dict[str, Any]:
        """The dataset-named ``values`` (arrays or spaces) under LeRobot's env keys."""
        prefix = "observation.images."
        return {
            "pixels": {k.removeprefix(prefix): v for k, v in values.items() if k.startswith(prefix)},
            "agent_pos": values[schema.STATE_KEY],
            "environment_state": values[schema.ENV_KEY],
            "robot_state": {"tactile_force": values[schema.FORCE_KEY]},
        }

    def _observation(self, frame: Frame) -> dict:
        assert frame.scene is not None
        state = schema.frame_state(frame)
        values = {
            schema.SCENE_KEY: frame.scene,
            **{schema.tactile_key(f): frame.tactile[f] for f in self.sim.fingers},
            schema.STATE_KEY: np.asarray(state, np.float32),
            schema.FORCE_KEY: np.asarray(frame.tactile_force, np.float32),
            schema.ENV_KEY: np.asarray(frame.env_state, np.float32),
        }
        return values if self.obs_type == "dataset" else self._lerobot(values)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        self._seed = None if seed is None else int(seed)
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        self._frame = self.sim.reset(int(seed))
        self._steps = 0
        return self._observation(self._frame), {"is_success": bool(self._frame.success), "seed": int(seed)}

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        if self._frame is None:
            raise RuntimeError("call reset() before step()")
        act = np.clip(np.asarray(action, np.float64), self._low, self._high)
        if np.linalg.norm(act[3:7]) < 1e-6:  # no rotation asked for
            act[3:7] = (1.0, 0.0, 0.0, 0.0)
        self._frame = self.sim.step(act)
        self._steps += 1
        success = bool(self._frame.success)
        truncated = self._steps >= self.max_steps and not success
        if (success or truncated) and self._seed is not None:
            self.episode_lengths.setdefault(self._seed, self._steps)
        return self._observation(self._frame), float(success), success, truncated, {"is_success": success}

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array" or self._frame is None:
            return None
        return self._frame.scene

    def close(self) -> None:
        self.sim.close()
