"""``--env.type=vtdata`` for LeRobot: vtdata's tasks as a LeRobot ``EnvConfig``.

``lerobot-eval --env.type=vtdata --env.task=push --policy.path=.../pretrained_model`` (and ``lerobot-train ...
--env.type=vtdata`` for evaluation during training) run a policy trained on a vtdata dataset in vtdata's
simulator. LeRobot's ``preprocess_observation`` knows ``pixels``, ``agent_pos``, ``environment_state`` and
``robot_state``: the env (``obs_type="lerobot"``) gives the cameras under ``pixels`` (``scene``,
``tactile_<finger>``), the state as ``agent_pos``, the objects as ``environment_state`` and the tactile
force under ``robot_state``, and this plugin's env processor moves that to ``observation.tactile_force``;
so every feature a policy was trained on reaches it under the dataset's own name.

LeRobot's ACT and Diffusion policies read ``observation.state``, ``observation.environment_state`` and the
cameras only: another state feature such as ``observation.tactile_force`` reaches them and is ignored. For
them, a dataset can carry the tactile force inside ``observation.state`` (``vtdata.dataset.edit.touch_in_state``),
and ``--env.touch_in_state=true`` appends it there at evaluation the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.processor import ObservationProcessorStep, PolicyProcessorPipeline, ProcessorStepRegistry

FORCE_KEY = "observation.tactile_force"
STATE_KEY = "observation.state"


@ProcessorStepRegistry.register(name="vtdata_tactile_force")
@dataclass
class TactileForceStep(ObservationProcessorStep):
    """``observation.robot_state["tactile_force"]`` -> ``observation.tactile_force`` (float32); with
    ``in_state``, also appended to ``observation.state`` (as ``touch_in_state`` datasets store it)."""

    in_state: bool = False

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        import torch

        out = dict(observation)
        robot_state = out.pop("observation.robot_state", None)
        if robot_state is not None and "tactile_force" in robot_state:
            out[FORCE_KEY] = robot_state["tactile_force"].float()
            if self.in_state and STATE_KEY in out:
                out[STATE_KEY] = torch.cat([out[STATE_KEY].float(), out[FORCE_KEY]], dim=-1)
        return out

    def transform_features(self, features: Any) -> Any:
        return features


@EnvConfig.register_subclass("vtdata")
@dataclass
class VtdataEnvConfig(EnvConfig):
    """A vtdata task (``--env.task``: a task registry name, see ``vtdata tasks``) at the recording's 30 Hz.

    Attributes:
        episode_length: Steps before an episode is truncated (360 = the recorder's 12 s).
        touch_in_state: Append ``observation.tactile_force`` to ``observation.state``, for a policy trained
            on a ``touch_in_state`` dataset (ACT and Diffusion read no other state feature).
    """

    task: str | None = "push"
    fps: int = 30
    episode_length: int = 360
    render_mode: str = "rgb_array"
    touch_in_state: bool = False

    def __post_init__(self) -> None:
        from vtdata.envs import VtdataEnv  # noqa: F401  (registers the gym ids)

        if not self.features:
            self.features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(8,))}
        if not self.features_map:
            self.features_map = {"action": "action", "agent_pos": "observation.state"}

    @property
    def package_name(self) -> str:
        return "vtdata.envs"

    @property
    def gym_id(self) -> str:
        from vtdata.envs import env_id

        return env_id(str(self.task))

    @property
    def gym_kwargs(self) -> dict:
        return {
            "obs_type": "lerobot",
            "render_mode": self.render_mode,
            "max_seconds": self.episode_length / self.fps,
            "max_episode_steps": self.episode_length,
        }

    def get_env_processors(self) -> tuple[PolicyProcessorPipeline, PolicyProcessorPipeline]:
        return PolicyProcessorPipeline(steps=[TactileForceStep(self.touch_in_state)]), PolicyProcessorPipeline(steps=[])
