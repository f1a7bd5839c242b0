"""Datasets of earlier vtdata releases (layout 1): their metadata in a ``meta/vtdata/`` sidecar.

Layout 1 kept per-episode records in ``meta/vtdata/episodes.jsonl``, the recording description in
``meta/vtdata/recording.json`` and each sensor's no-contact image in
``meta/vtdata/tactile_background_<finger>.png``. LeRobot's editing tools drop that folder. These
datasets still read everywhere; :func:`upgrade` rewrites one into the current layout (the metadata
inside the features, the per-episode records as columns), after which LeRobot's tools carry it.
"""

from __future__ import annotations

import json
import logging
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from teleop.config import from_dict
from teleop.env_config import EnvConfig
from teleop.errors import InvalidConfig
from vtdata.dataset import schema
from vtdata.dataset.spec import RecordingInfo, RecordingSpec, decode_png, recorded_env
from vtdata.errors import SchemaMismatch, VtdataError

logger = logging.getLogger(__name__)

SIDECAR = Path("meta") / "vtdata"
EPISODES_FILE = SIDECAR / "episodes.jsonl"
RECORDING_FILE = SIDECAR / "recording.json"
CODECS = {"h264": "h264", "av1": "libsvtav1", "libsvtav1": "libsvtav1"}  # info.json's video.codec -> vtdata's


def has_sidecar(root: Path) -> bool:
    return (Path(root) / RECORDING_FILE).is_file() or (Path(root) / EPISODES_FILE).is_file()


def background_name(finger: str) -> str:
    return f"tactile_background_{finger}.png"


def legacy_recording(
    info: Mapping[str, Any], sidecar: Mapping[str, bytes], features: Mapping[str, dict]
) -> tuple[RecordingInfo, dict[str, np.ndarray]]:
    """A layout-1 recording description (and its sidecar files by name) as typed info + backgrounds."""
    fingers = tuple(info.get("fingers") or schema.fingers_of(features))
    env = None
    if info.get("source", "sim") == "sim":
        try:
            env = from_dict(EnvConfig, recorded_env(info.get("env_config", {})))
        except (InvalidConfig, TypeError) as exc:
            raise SchemaMismatch(f"the recording's simulation settings are not understood: {exc}") from None
    codec = "h264"
    for key in (schema.SCENE_KEY, *(schema.tactile_key(f) for f in fingers)):
        video = features.get(key, {}).get("info") or {}
        if "video.codec" in video:
            codec = CODECS.get(str(video["video.codec"]), str(video["video.codec"]))
            break
    recording = RecordingInfo(
        task=str(info.get("task", "")),
        instruction=str(info.get("instruction", "")),
        objects=tuple(info.get("objects", schema.object_names(features.get(schema.ENV_KEY, {}).get("names") or []))),
        fingers=fingers,
        source=str(info.get("source", "sim")),
        env=env,
        codec=codec,
        tactile_window=1
        + max((lag for k in features if (p := schema.parse_tactile_key(k)) for lag in [p[1]]), default=0),
        rig=info.get("mapping"),
    )
    backgrounds = {f: decode_png(sidecar[background_name(f)]) for f in fingers if background_name(f) in sidecar}
    return recording, backgrounds


def read_spec(root: Path, features: Mapping[str, dict], fps: int, robot_type: str | None) -> RecordingSpec:
    """The recording spec of a layout-1 dataset, from its sidecar."""
    root = Path(root)
    path = root / RECORDING_FILE
    try:
        info = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise VtdataError(f"{path} is unreadable ({exc}); restore it from a copy of the dataset") from None
    sidecar = {p.name: p.read_bytes() for p in (root / SIDECAR).glob("tactile_background_*.png")}
    recording, backgrounds = legacy_recording(info, sidecar, features)
    plain = {
        k: {kk: vv for kk, vv in v.items() if kk != "info"}
        for k, v in features.items()
        if k not in schema.LEROBOT_DEFAULT_FEATURES
    }
    features = {**plain, **schema.episode_features()}
    return RecordingSpec(recording, features, backgrounds, int(fps), robot_type or schema.ROBOT_TYPE)


def read_episode_rows(root: Path) -> list[dict[str, Any]]:
    """The layout-1 per-episode records (episode_index, seed, task, mode, success, length)."""
    path = Path(root) / EPISODES_FILE
    if not path.is_file():
        return []
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            raise VtdataError(f"{path}, line {n}: not JSON; restore the file from a copy of the dataset") from None
    return rows


def upgrade(root: Path, progress: bool = True) -> Path:
    """Rewrite a layout-1 dataset in place into the current layout; returns the folder of the
    original, kept beside it as ``<name>.layout1`` until the new one is complete.

    Uses LeRobot's own ``add_features`` (a new dataset with the per-episode columns) and writes the
    recording spec into its features.
    """
    from lerobot.datasets.dataset_tools import add_features
    from lerobot.datasets.io_utils import write_info
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from vtdata.dataset.reader import VtDataset

    root = Path(root).resolve()
    old = VtDataset(root)
    if not old.legacy:
        raise VtdataError(f"{root} is already in the current layout; nothing to upgrade")
    spec = old.spec
    records = {r.index: r for r in old.episodes()}
    if len(records) != old.total_episodes:
        raise VtdataError(
            f"{root}: meta/vtdata/episodes.jsonl lists {len(records)} episodes, LeRobot {old.total_episodes}; "
            "run `vtdata record --resume` from the release that wrote it (it repairs this) or restore a copy"
        )
    table = old.read_columns(["episode_index"])
    episode = np.asarray(table["episode_index"])
    columns = {
        schema.PHASE_KEY: np.array(["unknown"] * len(episode), dtype=object),  # earlier releases kept none
        schema.EPISODE_SEED_KEY: np.array([[records[e].seed] for e in episode], np.int64),
        schema.EPISODE_MODE_KEY: np.array([records[e].mode for e in episode], dtype=object),
        schema.EPISODE_SUCCESS_KEY: np.array([[records[e].success] for e in episode], bool),
    }
    staging = root.with_name(root.name + ".upgrading")
    keep = root.with_name(root.name + ".layout1")
    for path in (staging, keep):
        if path.exists():
            raise VtdataError(f"{path} exists (an earlier upgrade stopped); remove it and run again")
    dataset = LeRobotDataset(old.repo_id, root=root, video_backend="pyav")
    new_features = {**schema.episode_features(), schema.PHASE_KEY: schema.phase_feature()}
    added = add_features(
        dataset,
        {k: (v.reshape(len(episode), -1) if v.dtype != object else v, new_features[k]) for k, v in columns.items()},
        output_dir=staging,
        repo_id=old.repo_id,
    )
    info = added.meta.info
    embedded = spec.lerobot_features()
    for key, ft in info.features.items():
        if key in embedded and "vtdata" in embedded[key]:
            ft["vtdata"] = embedded[key]["vtdata"]
    write_info(info, staging)
    for extra in ("encoders", "latents", "raw"):
        if (root / extra).exists():
            shutil.copytree(root / extra, staging / extra)
    root.rename(keep)
    staging.rename(root)
    logger.info("upgraded %s; the original is kept in %s", root, keep)
    return keep
