"""The task interface: what every task adds to the scene and how it is judged."""

from __future__ import annotations

import abc
import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.config import require
from teleop.robot import HAND_PREFIX

FRICTION_CONES: dict[str, mujoco.mjtCone] = {
    "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
    "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC,
}


@dataclass
class TaskConfig:
    """Settings common to every task (subclasses add their own fields, and may change these defaults).

    Attributes:
        friction_cone: MuJoCo's friction cone (``option.cone``): ``pyramidal`` (MuJoCo's default, and
            what the Menagerie Panda the robot is built on keeps) or ``elliptic``.
        impratio: Ratio of the frictional to the normal constraints' impedance (``option.impratio``); 10,
            as the Menagerie Panda sets it (MuJoCo's own default is 1). With elliptic cones it keeps a held
            object from creeping in a fingertip grip, as MuJoCo's documentation advises for grasping.
    """

    friction_cone: str = "pyramidal"
    impratio: float = 10.0

    def __post_init__(self) -> None:
        require(
            self.friction_cone in FRICTION_CONES,
            f"friction_cone must be one of {', '.join(FRICTION_CONES)}, not {self.friction_cone!r}",
        )
        require(self.impratio >= 1.0, f"impratio must be >= 1, not {self.impratio}")


@dataclass(frozen=True)
class PlanningEpisode:
    """How planning is evaluated on a task, as VT-WM does: where a trial starts, and the subgoals it plans
    through, both named by the phases of the task's scripted demonstrator run from the trial's seed.

    Attributes:
        start: The phase at whose first frame a trial starts (the demonstrator's state there: above the
            button, object in grasp); None starts from the reset.
        subgoals: Phases at whose end a subgoal is taken (the demonstrator's frame as the next phase
            begins), in order; ``done`` is the demonstrator's last frame.
    """

    start: str | None = None
    subgoals: tuple[str, ...] = ("done",)


class Task(abc.ABC):
    """A task builds its objects into the spec, randomizes them on reset and judges success.

    Subclasses set ``name``, ``description``, ``instruction`` and ``object_names`` (bodies with a
    free joint whose poses form ``observation.environment_state``), and resolve ids in :meth:`bind`.
    """

    name: str = ""
    description: str = ""
    instruction: str = ""
    object_names: tuple[str, ...] = ()
    hand_preset: str = "power"  # what the 0..1 hand command interpolates: "power" or "pinch"
    planning: PlanningEpisode = PlanningEpisode()  # the final frame from reset, unless a task says otherwise

    def __init__(self, config: TaskConfig | None = None) -> None:
        self.config = config if config is not None else self.default_config()
        self._qpos_adr: list[int] = []
        self._body_ids: list[int] = []
        self._hand_bodies: frozenset[int] = frozenset()

    @classmethod
    @abc.abstractmethod
    def default_config(cls) -> TaskConfig:
        """The task's default settings."""

    @abc.abstractmethod
    def build(self, spec: mujoco.MjSpec) -> None:
        """Add the task's objects to the scene spec."""

    def contact_settings(self) -> dict[str, str | float]:
        """The config's ``friction_cone`` and ``impratio`` (what a recording or trial log keeps of them)."""
        return {"friction_cone": self.config.friction_cone, "impratio": self.config.impratio}

    def set_contact_options(self, spec: mujoco.MjSpec) -> None:
        """Set the whole model's friction cone and impratio from the task's config (after :meth:`build`)."""
        spec.option.cone = FRICTION_CONES[self.config.friction_cone]
        spec.option.impratio = self.config.impratio

    def bind(self, model: mujoco.MjModel) -> None:
        """Resolve names to ids once, after compilation (free-joint objects get a qpos address)."""
        self._body_ids = [model.body(n).id for n in self.object_names]
        self._qpos_adr = [
            int(model.jnt_qposadr[model.body(n).jntadr[0]])
            if model.body(n).jntnum[0] > 0 and model.jnt_type[model.body(n).jntadr[0]] == mujoco.mjtJoint.mjJNT_FREE
            else -1
            for n in self.object_names
        ]
        self._hand_bodies = frozenset(b for b in range(model.nbody) if model.body(b).name.startswith(HAND_PREFIX))

    def touching(self, model: mujoco.MjModel, data: mujoco.MjData, body: int) -> set[int]:
        """Ids of the bodies in contact with ``body`` now."""
        n = data.ncon
        b1 = model.geom_bodyid[data.contact.geom1[:n]]
        b2 = model.geom_bodyid[data.contact.geom2[:n]]
        return {int(o) for o in np.concatenate([b2[b1 == body], b1[b2 == body]])}

    def hand_touches(self, model: mujoco.MjModel, data: mujoco.MjData, body: int) -> bool:
        """Whether any link of the hand touches ``body`` (a released object is not touched)."""
        return bool(self.touching(model, data, body) & self._hand_bodies)

    @abc.abstractmethod
    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        """Randomize the task's initial state in ``data`` (before ``mj_forward``)."""

    @abc.abstractmethod
    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        """Whether the task is achieved in the current state."""

    def snapshot(self) -> dict:
        """The task's own state beyond the bodies (latches, start poses, ink), for :meth:`restore`."""
        return copy.deepcopy({k: v for k, v in vars(self).items() if k != "config"})

    def restore(self, state: dict) -> None:
        """Return to a :meth:`snapshot`."""
        vars(self).update(copy.deepcopy(state))

    def after_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Called after every control step's physics (tasks with state beyond the bodies update it here)."""
        return None

    def decorate_scene(self, scene: mujoco.MjvScene, data: mujoco.MjData) -> None:
        """Add visual-only geoms to a rendered scene (marks a task leaves, like ink); none by default."""
        return None

    def environment_state(self, data: mujoco.MjData) -> np.ndarray:
        """World position (3) and wxyz quaternion (4) of every object body, concatenated."""
        if not self._body_ids:
            return np.zeros(0, dtype=np.float32)
        parts = []
        for body, adr in zip(self._body_ids, self._qpos_adr, strict=True):
            # free bodies: their joint state (exact after reset); others: the body's frame
            parts.append(data.qpos[adr : adr + 7] if adr >= 0 else np.concatenate([data.xpos[body], data.xquat[body]]))
        return np.concatenate(parts).astype(np.float32)

    def environment_names(self) -> list[str]:
        """Names of the entries of :meth:`environment_state`."""
        return [f"{obj}.{k}" for obj in self.object_names for k in ("x", "y", "z", "qw", "qx", "qy", "qz")]

    def set_object_pose(self, data: mujoco.MjData, index: int, pos: np.ndarray, quat: np.ndarray) -> None:
        adr = self._qpos_adr[index]
        data.qpos[adr : adr + 3] = pos
        data.qpos[adr + 3 : adr + 7] = quat


def require_placement(x_range: tuple[float, float], y_range: tuple[float, float], min_separation: float) -> None:
    """Check a task's placement settings: (low, high) ranges and a separation they can satisfy [m]."""
    require(x_range[0] <= x_range[1] and y_range[0] <= y_range[1], "ranges must be (low, high)")
    span = np.hypot(x_range[1] - x_range[0], y_range[1] - y_range[0])
    require(0 < min_separation < span, f"min_separation must be in (0, {span:.3f}) for these ranges [m]")


def sample_apart(
    rng: np.random.Generator, x_range: tuple[float, float], y_range: tuple[float, float], min_separation: float
) -> np.ndarray:
    """Two table positions ``(2, 2)`` drawn uniformly from the ranges, at least ``min_separation`` apart [m]."""
    while True:
        xy = rng.uniform([x_range[0], y_range[0]], [x_range[1], y_range[1]], size=(2, 2))
        if np.linalg.norm(xy[0] - xy[1]) >= min_separation:
            return xy


def yaw_quat(yaw: float) -> np.ndarray:
    """wxyz quaternion of a rotation by ``yaw`` [rad] about world z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def body_axis(quat: np.ndarray, k: int) -> np.ndarray:
    """The body's axis ``k`` (0 x, 1 y, 2 z) in the world frame, from its wxyz quaternion."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=np.float64))
    return mat.reshape(3, 3)[:, k]


def up_axis(quat: np.ndarray) -> np.ndarray:
    """The body's z axis in the world frame, from its wxyz quaternion."""
    return body_axis(quat, 2)
