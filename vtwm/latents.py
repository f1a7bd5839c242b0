"""The latent cache: encoders run once over a dataset; training memory-maps the result.

A cache is a folder (``<dataset>/latents/<key>/``) of ``.npy`` arrays at the recording rate, all
frames of all episodes back to back: ``vision (N, Sv, Dv)`` and ``tactile (N, St, Dt)`` float16,
``actions (N, action_dim)`` float32, ``episode_ends (E,)``, plus ``cache.json`` (encoder identities,
fps). :func:`load_cache` cuts it into 6 Hz sequences, one per start phase, with the 30 Hz actions
in between grouped into chunks.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from vtwm.errors import VtwmError
from vtwm.train import LatentEpisodes


def cache_key(identities: dict[str, str]) -> str:
    """Folder name of a cache, from the encoders' identities (so another encoder gets another cache)."""
    return hashlib.sha256(json.dumps(identities, sort_keys=True).encode()).hexdigest()[:16]


def write_cache(
    folder: Path,
    vision: list[np.ndarray],
    tactile: list[np.ndarray],
    actions: list[np.ndarray],
    identities: dict[str, str],
    fps: float,
) -> Path:
    """Write one cache from per-episode arrays; returns its folder (written to ``.tmp`` then renamed)."""
    folder = Path(folder)
    tmp = folder.with_name(folder.name + ".tmp")
    tmp.mkdir(parents=True, exist_ok=True)
    ends = np.cumsum([len(v) for v in vision])
    np.save(tmp / "vision.npy", np.concatenate(vision).astype(np.float16))
    if tactile:
        np.save(tmp / "tactile.npy", np.concatenate(tactile).astype(np.float16))
    np.save(tmp / "actions.npy", np.concatenate(actions).astype(np.float32))
    np.save(tmp / "episode_ends.npy", ends)
    (tmp / "cache.json").write_text(json.dumps({"identities": identities, "fps": fps, "episodes": len(ends)}, indent=2))
    if folder.exists():
        for f in folder.iterdir():
            f.unlink()
        folder.rmdir()
    tmp.rename(folder)
    return folder


def load_cache(folder: Path, rate: float = 6.0, use_tactile: bool = True) -> LatentEpisodes:
    """The cache as 6 Hz latent sequences: every ``fps / rate``-th frame, one sequence per start phase.

    The actions of a step are the ``fps / rate`` recorded actions from that frame to the next step's.
    """
    folder = Path(folder)
    if not (folder / "cache.json").is_file():
        raise VtwmError(f"No latent cache in {folder}; run `vtdata encode DATASET` first")
    info = json.loads((folder / "cache.json").read_text())
    stride = info["fps"] / rate
    if abs(stride - round(stride)) > 1e-6 or round(stride) < 1:
        raise VtwmError(f"the recording rate {info['fps']} Hz is not a multiple of {rate} Hz")
    stride = round(stride)
    vision = np.load(folder / "vision.npy", mmap_mode="r")
    has_tactile = (folder / "tactile.npy").is_file()
    if use_tactile and not has_tactile:
        raise VtwmError(f"the cache in {folder} has no tactile latents; train with --no-tactile")
    tactile = np.load(folder / "tactile.npy", mmap_mode="r") if use_tactile else None
    actions = np.load(folder / "actions.npy", mmap_mode="r")
    ends = np.load(folder / "episode_ends.npy")
    out = LatentEpisodes([], [], [], identity=json.dumps(info["identities"], sort_keys=True))
    start = 0
    for episode, end in enumerate(ends):
        for phase in range(stride):
            idx = np.arange(start + phase, end - stride + 1, stride)  # steps with a full action chunk after them
            if len(idx) < 2:
                continue
            out.vision.append(np.asarray(vision[idx], dtype=np.float32))
            if tactile is not None:
                out.tactile.append(np.asarray(tactile[idx], dtype=np.float32))
            chunks = np.stack([actions[i : i + stride] for i in idx]).astype(np.float32)  # (T, A, action_dim)
            out.actions.append(chunks)
            out.groups.append(episode)
        start = int(end)
    return out
