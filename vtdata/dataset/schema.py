"""Feature names, dtypes and shapes of vtdata's LeRobot datasets, and the one frame builder.

Everything a frame holds is written here once: the keys, the layout of ``observation.state`` and
``observation.tactile_force``, and the per-episode columns (``episode.seed``, ``episode.mode``,
``episode.success``: constant within an episode, stored on every frame so that LeRobot's own tools,
which copy frames but not extra episode-table columns, carry them through edits).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from teleop.action import ACTION_NAMES
from teleop.names import ARM_JOINTS, FINGERS, HAND_JOINTS, HAND_PREFIX
from vtdata.errors import SchemaMismatch

if TYPE_CHECKING:
    from teleop.env import Frame

FPS = 30
ROBOT_TYPE = "franka_panda_allegro_tactile"
SCENE_KEY = "observation.images.scene"
TACTILE_PREFIX = "observation.images.tactile_"
STATE_KEY = "observation.state"
FORCE_KEY = "observation.tactile_force"
ENV_KEY = "observation.environment_state"
ACTION_KEY = "action"
SUCCESS_KEY = "next.success"
PHASE_KEY = "phase"
EPISODE_SEED_KEY = "episode.seed"
EPISODE_MODE_KEY = "episode.mode"
EPISODE_SUCCESS_KEY = "episode.success"
EPISODE_KEYS = (EPISODE_SEED_KEY, EPISODE_MODE_KEY, EPISODE_SUCCESS_KEY)
FORCE_COMPONENTS = ("normal", "shear_x", "shear_y")
LEROBOT_DEFAULT_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")
ENV_FIELDS = ("x", "y", "z", "qw", "qx", "qy", "qz")  # one object's pose in observation.environment_state
STATE_JOINTS = (*ARM_JOINTS, *(j.removeprefix(HAND_PREFIX) for j in HAND_JOINTS))  # order in observation.state
_PREV = "_prev"


def tactile_key(finger: str, lag: int = 0) -> str:
    """The camera key of a finger's tactile image; ``lag`` j > 0: the j-th earlier sensor sample of the
    same frame's window (``vtdata convert --tactile-window``)."""
    return f"{TACTILE_PREFIX}{finger}" + (f"{_PREV}{lag}" if lag else "")


def parse_tactile_key(key: str) -> tuple[str, int] | None:
    """``(finger, lag)`` of a tactile camera key, or None for any other key."""
    if not key.startswith(TACTILE_PREFIX):
        return None
    name = key.removeprefix(TACTILE_PREFIX)
    finger, _, lag = name.partition(_PREV)
    return (finger, int(lag)) if lag.isdigit() else (name, 0)


def fingers_of(features: Mapping[str, object]) -> list[str]:
    """The tactile sensors of a feature spec, in feature order (the order of a latent cache's tactile
    tokens); earlier-sample windows (``_prevJ``) are not sensors of their own."""
    out = []
    for key in features:
        parsed = parse_tactile_key(key)
        if parsed is not None and parsed[1] == 0:
            out.append(parsed[0])
    return out


def object_names(env_names: Sequence[str]) -> list[str]:
    """Object names of ``observation.environment_state`` entry names (``obj.x`` ...), in order."""
    return list(dict.fromkeys(name.split(".")[0] for name in env_names))


def environment_names(objects: Sequence[str]) -> list[str]:
    """Entry names of ``observation.environment_state`` for ``objects``."""
    return [f"{obj}.{k}" for obj in objects for k in ENV_FIELDS]


def state_names() -> list[str]:
    """Names of the 31 entries of ``observation.state``."""
    return [
        "wrist.x",
        "wrist.y",
        "wrist.z",
        "wrist.qw",
        "wrist.qx",
        "wrist.qy",
        "wrist.qz",
        "hand.state",
        *STATE_JOINTS,
    ]


def force_names(fingers: Sequence[str] = FINGERS) -> list[str]:
    return [f"{finger}.{c}" for finger in fingers for c in FORCE_COMPONENTS]


def state_vector(
    wrist_pos: np.ndarray, wrist_quat: np.ndarray, hand_state: float, arm_q: np.ndarray, hand_q: np.ndarray
) -> np.ndarray:
    """``observation.state``: wrist position [m] (3), wrist quaternion wxyz (4), hand state 0..1 (1),
    arm joints [rad] (7), hand joints [rad] (16), as float32."""
    parts = [
        np.asarray(wrist_pos),
        np.asarray(wrist_quat),
        np.array([hand_state]),
        np.asarray(arm_q),
        np.asarray(hand_q),
    ]
    return np.concatenate(parts).astype(np.float32)


def frame_state(frame: Frame) -> np.ndarray:
    """:func:`state_vector` of a simulator frame."""
    return state_vector(frame.wrist_pos, frame.wrist_quat, frame.hand_state, frame.arm_q, frame.hand_q)


def build_features(
    camera_shape: tuple[int, int],
    tactile_shape: tuple[int, int],
    env_names: Sequence[str],
    fingers: Sequence[str] = FINGERS,
    use_video: bool = True,
) -> dict[str, dict]:
    """LeRobot feature spec of a vtdata dataset (the per-episode columns included).

    Args:
        camera_shape: Scene camera (height, width) [px].
        tactile_shape: Tactile image (height, width) [px].
        env_names: Names of the ``observation.environment_state`` entries (task-specific).
        fingers: The tactile sensors recorded.
        use_video: Store images as video (``True``) or as PNG images in parquet.
    """
    kind = "video" if use_video else "image"
    image_names = ["height", "width", "channels"]
    features: dict[str, dict] = {
        SCENE_KEY: {"dtype": kind, "shape": (*camera_shape, 3), "names": image_names},
    }
    for finger in fingers:
        features[tactile_key(finger)] = {"dtype": kind, "shape": (*tactile_shape, 3), "names": image_names}
    features.update(
        {
            STATE_KEY: {"dtype": "float32", "shape": (len(state_names()),), "names": state_names()},
            FORCE_KEY: {"dtype": "float32", "shape": (3 * len(FINGERS),), "names": force_names()},
            ENV_KEY: {"dtype": "float32", "shape": (len(env_names),), "names": list(env_names)},
            ACTION_KEY: {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": list(ACTION_NAMES)},
            SUCCESS_KEY: {"dtype": "bool", "shape": (1,), "names": None},
            PHASE_KEY: phase_feature(),
        }
    )
    features.update(episode_features())
    return features


def phase_feature() -> dict:
    """The per-frame phase: the part of the task under way (a demonstrator's phase, ``teleop``, ``rig``)."""
    return {"dtype": "string", "shape": (1,), "names": None}


def episode_features() -> dict[str, dict]:
    """The per-episode columns: simulation seed, demonstrator mode, the episode's outcome."""
    return {
        EPISODE_SEED_KEY: {"dtype": "int64", "shape": (1,), "names": None},
        EPISODE_MODE_KEY: {"dtype": "string", "shape": (1,), "names": None},
        EPISODE_SUCCESS_KEY: {"dtype": "bool", "shape": (1,), "names": None},
    }


def build_frame(
    *,
    scene: np.ndarray,
    tactile: Mapping[str, np.ndarray],
    state: np.ndarray,
    tactile_force: np.ndarray,
    env_state: np.ndarray,
    action: np.ndarray,
    success: bool,
    instruction: str,
    phase: str,
) -> dict:
    """One LeRobot frame (without the per-episode columns, which the recorder adds when the episode is
    saved). ``state`` comes from :func:`state_vector`; ``tactile`` maps a finger, or a
    :func:`tactile_key`, to its image; ``phase`` names the part of the task under way (a
    demonstrator's phase, ``teleop``, ``rig``)."""
    frame = {
        PHASE_KEY: str(phase),
        SCENE_KEY: scene,
        STATE_KEY: np.asarray(state, dtype=np.float32),
        FORCE_KEY: np.asarray(tactile_force, dtype=np.float32),
        ENV_KEY: np.asarray(env_state, dtype=np.float32),
        ACTION_KEY: np.asarray(action, dtype=np.float32),
        SUCCESS_KEY: np.array([bool(success)]),
        "task": instruction,
    }
    for name, image in tactile.items():
        frame[name if name.startswith(TACTILE_PREFIX) else tactile_key(name)] = image
    return frame


def episode_columns(seed: int, mode: str, success: bool) -> dict:
    """The per-episode columns of every frame of one episode."""
    return {EPISODE_SEED_KEY: np.array([int(seed)], np.int64), EPISODE_MODE_KEY: str(mode), EPISODE_SUCCESS_KEY: np.array([bool(success)])}  # fmt: skip


def validate_frame(frame: Mapping[str, object], features: Mapping[str, dict]) -> None:
    """Check a whole frame against the features (the per-episode columns aside) and report every
    mismatch at once."""
    expected = {k: v for k, v in features.items() if k not in EPISODE_KEYS}
    problems = []
    missing = sorted(set(expected) - set(frame))
    extra = sorted(set(frame) - set(expected) - {"task"})
    if missing:
        problems.append(f"missing features {missing}")
    if extra:
        problems.append(f"unexpected features {extra}")
    if "task" not in frame:
        problems.append("missing 'task' (the natural-language instruction)")
    for key, ft in expected.items():
        if key not in frame:
            continue
        if ft["dtype"] == "string":
            if not isinstance(frame[key], str):
                problems.append(f"{key}: {type(frame[key]).__name__}, expected a string")
            continue
        value = np.asarray(frame[key])
        shape = tuple(ft["shape"])
        if value.shape != shape:
            problems.append(f"{key}: shape {value.shape}, expected {shape}")
        if ft["dtype"] in ("video", "image") and value.dtype != np.uint8:
            problems.append(f"{key}: dtype {value.dtype}, expected uint8")
        if ft["dtype"] == "float32" and not np.all(np.isfinite(value)):
            problems.append(f"{key}: holds non-finite values")
    if problems:
        raise SchemaMismatch("Invalid frame: " + "; ".join(problems))


def signature(features: Mapping[str, dict]) -> dict[str, tuple]:
    """``key -> (dtype, shape, names)`` of the user features (LeRobot's own columns left out)."""
    return {
        k: (v["dtype"], tuple(v["shape"]), tuple(v["names"]) if isinstance(v.get("names"), list | tuple) else None)
        for k, v in features.items()
        if k not in LEROBOT_DEFAULT_FEATURES
    }
