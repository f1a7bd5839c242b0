"""The latent cache of a dataset: its encoders run once over every frame (``vtdata encode``), and the
caches of one or more datasets loaded as world-model training data."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError
from vtdata.learning.encoders import PAIR_GAP, TACTILE_SPECS, VISION_SPECS, scene_encoder, tactile_encoder
from vtwm.data import LatentEpisodes
from vtwm.encoders.base import FrameEncoder

logger = logging.getLogger(__name__)

CURRENT = "current"  # file in the latents folder naming the cache train-wm uses


@dataclass
class EncodeConfig:
    """What ``vtdata encode`` does.

    Attributes:
        dataset: Dataset folder.
        vision: Scene encoder: ae (the dataset's trained autoencoder) or cosmos:FOLDER_OR_HUB_ID.
        tactile: Tactile encoder: ae or sparsh:FOLDER_OR_HUB_ID (frame pairs 5 frames apart, minus the sensor's background).
        tactile_frames: Also keep the recorded tactile images in the cache (train-wm --finetune-tactile needs them; ~230 kB per frame).
        batch: Frames encoded at once.
    """

    dataset: Path = Path("data/push")
    vision: str = "ae"
    tactile: str = "ae"
    tactile_frames: bool = False
    batch: int = 64

    def __post_init__(self) -> None:
        if self.vision != "ae" and not self.vision.startswith("cosmos:"):
            raise VtdataError(f"Unknown vision encoder {self.vision!r}. Valid: {VISION_SPECS}")
        if self.tactile != "ae" and not self.tactile.startswith("sparsh:"):
            raise VtdataError(f"Unknown tactile encoder {self.tactile!r}. Valid: {TACTILE_SPECS}")
        if self.batch < 1:
            raise VtdataError(f"batch must be >= 1, got {self.batch}")
        self.dataset = Path(self.dataset)


def _encode_frames(encoder: FrameEncoder, frames: np.ndarray, batch: int) -> np.ndarray:
    """``(N, S, D)`` tokens of ``frames`` (encoded ``batch`` at a time)."""
    x = torch.from_numpy(np.ascontiguousarray(frames))
    return torch.cat([encoder.encode(x[i : i + batch]).cpu() for i in range(0, len(x), batch)]).numpy()


def encode_dataset(config: EncodeConfig) -> Path:
    """Run the chosen encoders over every frame; write the latent cache (and mark it the dataset's
    current one); return its folder."""
    from vtwm.encoders.sparsh import frame_pairs
    from vtwm.latents import cache_key, write_cache

    ds = VtDataset(config.dataset)
    scene_enc = scene_encoder(ds, config.vision)
    fingers = ds.fingers
    tactile_enc = {f: tactile_encoder(ds, config.tactile, f) for f in fingers}
    identities = {"scene": scene_enc.identity, "tactile": tactile_enc[fingers[0]][0].identity}
    cameras = [schema.SCENE_KEY, *(schema.tactile_key(f) for f in fingers)]
    vis, tac, actions, raw = [], [], [], []
    with torch.no_grad():
        for e in tqdm(range(ds.total_episodes), desc="encode"):
            episode = ds.episode(e, cameras)
            vis.append(_encode_frames(scene_enc, episode.videos[schema.SCENE_KEY], config.batch))
            per_sensor = []
            for f in fingers:
                encoder, pairs = tactile_enc[f]
                frames = episode.videos[schema.tactile_key(f)]
                inputs = frame_pairs(frames, gap=PAIR_GAP) if pairs else frames
                per_sensor.append(_encode_frames(encoder, inputs, config.batch))
            tac.append(np.concatenate(per_sensor, axis=1))
            if config.tactile_frames:
                raw.append(np.stack([episode.videos[schema.tactile_key(f)] for f in fingers], axis=1))
            actions.append(np.stack(list(episode.columns[schema.ACTION_KEY])).astype(np.float32))
    key = cache_key(identities)
    meta = {
        "specs": {"vision": config.vision, "tactile": config.tactile},
        "pair_gap": PAIR_GAP if config.tactile != "ae" else 0,
    }
    folder = write_cache(ds.latents_dir / key, vis, tac, actions, identities, float(ds.fps), raw, meta)
    (ds.latents_dir / CURRENT).write_text(key + "\n")
    return folder


def find_cache(root: Path) -> Path:
    """The dataset's current latent cache (the last one ``vtdata encode`` wrote)."""
    ds = VtDataset(root)
    current = ds.latents_dir / CURRENT
    if not ds.encoder_path("scene").is_file() and not current.is_file():
        raise VtdataError(f"{root} has no trained encoders; run `vtdata train-encoder {root}` first")
    folder = ds.latents_dir / (current.read_text().strip() if current.is_file() else "")
    if not current.is_file() or not (folder / "cache.json").is_file():
        raise VtdataError(f"{root} has no latent cache; run `vtdata encode {root}` first")
    return folder


def cache_info(root: Path) -> dict[str, Any]:
    """The current cache's ``cache.json``: encoder ``identities``, ``specs`` (how to rebuild the
    encoders), ``fps``, ``pair_gap``."""
    path = find_cache(root) / "cache.json"
    try:
        return dict(json.loads(path.read_text()))
    except (OSError, json.JSONDecodeError) as exc:
        raise VtdataError(f"{path} is unreadable ({exc}); run `vtdata encode {root}` again") from None


def cache_specs(root: Path) -> dict[str, str]:
    """How the dataset's current latent cache was encoded: ``{"vision": ..., "tactile": ...}``."""
    return dict(cache_info(root)["specs"])


def load_caches(roots: list[Path], use_tactile: bool = True, tactile_frames: bool = False) -> LatentEpisodes:
    """The current latent caches of ``roots`` as one :class:`vtwm.data.LatentEpisodes` (a multi-task
    training set; ``sources`` index ``roots``)."""
    from vtwm.latents import load_cache
    from vtwm.model import ConfigError

    parts = [load_cache(find_cache(r), use_tactile=use_tactile, tactile_frames=tactile_frames) for r in roots]
    if len(parts) == 1:
        return parts[0]
    try:
        return LatentEpisodes.concat(parts)
    except ConfigError as exc:
        raise VtdataError(f"{', '.join(str(r) for r in roots)}: {exc}") from exc


@dataclass
class CacheView:
    """Per cache row (recorded frame, all episodes back to back), the ground truth an analysis needs.

    Attributes:
        env_state: ``observation.environment_state`` ``(N, 7 x objects)``.
        objects: Object names.
    """

    env_state: np.ndarray
    objects: list[str] = field(default_factory=list)


def cache_rows(root: Path) -> CacheView:
    """The recorded object poses per cache row, in the cache's (episode, frame) order."""
    ds = VtDataset(root)
    cols = ds.read_columns(["episode_index", "frame_index", schema.ENV_KEY])
    order = np.lexsort((np.asarray(cols["frame_index"]), np.asarray(cols["episode_index"])))
    env = np.stack(list(cols[schema.ENV_KEY])).astype(np.float64)[order] if len(order) else np.zeros((0, 0))
    return CacheView(env, ds.objects)
