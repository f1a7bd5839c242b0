"""From a recorded dataset to world-model inputs: train the offline encoders, encode the latent cache,
train the world model on it (the bodies of ``vtdata train-encoder``, ``encode`` and ``train-wm``)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vtdata import schema
from vtdata.errors import VtdataError
from vtdata.view import load_episode

logger = logging.getLogger(__name__)

ENCODERS = "encoders"  # folder in the dataset holding the trained offline encoders


def _episodes(root: Path) -> int:
    info = Path(root) / "meta" / "info.json"
    if not info.is_file():
        raise VtdataError(f"{root} is not a LeRobot dataset (no meta/info.json)")
    return int(json.loads(info.read_text())["total_episodes"])


def _tactile_keys(videos: dict) -> list[str]:
    return [k for k in videos if k.startswith("observation.images.tactile_")]


def train_encoders(root: Path, steps: int = 1500, every: int = 3, seed: int = 0) -> dict[str, Path]:
    """Train a scene and a tactile autoencoder on every ``every``-th frame of the dataset."""
    from vtwm.encoders import ConvAEConfig, ConvAutoencoder, train_autoencoder

    scene, tactile = [], []
    for e in tqdm(range(_episodes(root)), desc="read frames", leave=False):
        _, _, videos = load_episode(root, e)
        scene += videos[schema.SCENE_KEY][::every]
        for key in _tactile_keys(videos):
            tactile += videos[key][::every]
    out = Path(root) / ENCODERS
    out.mkdir(exist_ok=True)
    paths = {}
    for name, frames, hw in (("scene", scene, (64, 96)), ("tactile", tactile, (48, 64))):
        ae = ConvAutoencoder(ConvAEConfig(input_hw=hw), name)
        history = train_autoencoder(ae, np.stack(frames), steps=steps, seed=seed)
        logger.info("%s autoencoder: loss %.4f -> %.4f on %d frames", name, history[0], history[-1], len(frames))
        paths[name] = out / f"{name}.pt"
        ae.save(paths[name])
    return paths


def _encode_frames(encoder: object, frames: list[np.ndarray], batch: int) -> np.ndarray:
    """``(N, S, D)`` tokens of ``frames`` (encoded ``batch`` at a time)."""
    import torch

    x = torch.from_numpy(np.stack(frames))
    return torch.cat([encoder.encode(x[i : i + batch]) for i in range(0, len(x), batch)]).numpy()  # type: ignore[attr-defined]


def encode_dataset(root: Path, batch: int = 64) -> Path:
    """Run the dataset's encoders over every frame; write the latent cache; return its folder."""
    import torch

    from vtwm.encoders import ConvAutoencoder
    from vtwm.latents import cache_key, write_cache

    enc = Path(root) / ENCODERS
    scene_ae = ConvAutoencoder.load(enc / "scene.pt")
    tactile_ae = ConvAutoencoder.load(enc / "tactile.pt")
    identities = {"scene": scene_ae.identity, "tactile": tactile_ae.identity}
    vision, tactile, actions = [], [], []
    fps = 30.0
    with torch.no_grad():
        for e in tqdm(range(_episodes(root)), desc="encode"):
            meta, table, videos = load_episode(root, e)
            fps = float(meta.fps)
            n = len(table["frame_index"])
            vision.append(_encode_frames(scene_ae, videos[schema.SCENE_KEY][:n], batch))
            tactile.append(
                np.concatenate([_encode_frames(tactile_ae, videos[k][:n], batch) for k in _tactile_keys(videos)], 1)
            )
            actions.append(np.asarray(table[schema.ACTION_KEY], dtype=np.float32))
    folder = Path(root) / "latents" / cache_key(identities)
    return write_cache(folder, vision, tactile, actions, identities, fps)


def find_cache(root: Path) -> Path:
    """The latent cache of the dataset's current encoders."""
    from vtwm.encoders import ConvAutoencoder
    from vtwm.latents import cache_key

    enc = Path(root) / ENCODERS
    if not (enc / "scene.pt").is_file():
        raise VtdataError(f"{root} has no trained encoders; run `vtdata train-encoder {root}` first")
    identities = {k: ConvAutoencoder.load(enc / f"{k}.pt").identity for k in ("scene", "tactile")}

    folder = Path(root) / "latents" / cache_key(identities)
    if not (folder / "cache.json").is_file():
        raise VtdataError(f"{root} has no latent cache for its encoders; run `vtdata encode {root}` first")
    return folder
