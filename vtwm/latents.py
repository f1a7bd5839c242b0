"""The latent cache: encoders run once over a dataset; training memory-maps the result.

A cache is a folder (``<dataset>/latents/<key>/``) of ``.npy`` arrays at the recording rate, all
frames of all episodes back to back: ``vision (N, Sv, Dv)`` and ``tactile (N, St, Dt)`` float16,
``actions (N, action_dim)`` float32, ``episode_ends (E,)``, optionally ``tactile_frames (N, F, H, W, 3)``
uint8 (the recorded tactile images, for fine-tuning the tactile encoder), plus ``cache.json`` (encoder
identities and specs, fps, the tactile encoder's frame-pair gap). :func:`load_cache` cuts it into 6 Hz sequences, one per start phase, with the 30 Hz actions
in between grouped into chunks.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from vtwm.data import LatentEpisodes
from vtwm.errors import VtwmError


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
    tactile_frames: list[np.ndarray] | None = None,
    meta: dict | None = None,
) -> Path:
    """Write one cache from per-episode arrays; returns its folder (written to ``.tmp`` then renamed).

    Args:
        tactile_frames: Per episode ``(T, F, H, W, 3)`` uint8 recorded tactile images (optional).
        meta: More entries for ``cache.json`` (``specs``: how to rebuild the encoders; ``pair_gap``:
            frames between the two images the tactile encoder reads, 0 for single frames).
    """
    folder = Path(folder)
    tmp = folder.with_name(folder.name + ".tmp")
    tmp.mkdir(parents=True, exist_ok=True)
    ends = np.cumsum([len(v) for v in vision])
    np.save(tmp / "vision.npy", np.concatenate(vision).astype(np.float16))
    if tactile:
        np.save(tmp / "tactile.npy", np.concatenate(tactile).astype(np.float16))
    np.save(tmp / "actions.npy", np.concatenate(actions).astype(np.float32))
    np.save(tmp / "episode_ends.npy", ends)
    if tactile_frames:
        np.save(tmp / "tactile_frames.npy", np.concatenate(tactile_frames).astype(np.uint8))
    info = {"identities": identities, "fps": fps, "episodes": len(ends), **(meta or {})}
    (tmp / "cache.json").write_text(json.dumps(info, indent=2))
    if folder.exists():
        for f in folder.iterdir():
            f.unlink()
        folder.rmdir()
    tmp.rename(folder)
    return folder


def step_starts(start: int, end: int, stride: int) -> list[np.ndarray]:
    """The frames ``start .. end - 1`` of one episode cut into steps of ``stride`` frames: per start
    phase, the frames that begin a step with a full action chunk after them (phases of fewer than two
    steps are left out)."""
    starts = [np.arange(start + phase, end - stride + 1, stride) for phase in range(stride)]
    return [idx for idx in starts if len(idx) >= 2]


def load_cache(
    folder: Path, rate: float = 6.0, use_tactile: bool = True, tactile_frames: bool = False
) -> LatentEpisodes:
    """The cache as 6 Hz latent sequences: every ``fps / rate``-th frame, one sequence per start phase.

    The actions of a step are the ``fps / rate`` recorded actions from that frame to the next step's.
    With ``tactile_frames``, each step also carries its tactile images (as pairs with the frame
    ``pair_gap`` earlier when the tactile encoder reads pairs), for fine-tuning the encoder.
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
    frames = None
    if tactile_frames:
        if not use_tactile or not (folder / "tactile_frames.npy").is_file():
            raise VtwmError(
                f"the cache in {folder} holds no tactile frames to fine-tune on; run `vtdata encode DATASET --tactile-frames`"
            )
        frames = np.load(folder / "tactile_frames.npy", mmap_mode="r")
    gap = int(info.get("pair_gap", 0))
    out = LatentEpisodes([], [], [], identity=json.dumps(info["identities"], sort_keys=True))
    start = 0
    for episode, end in enumerate(ends):
        for idx in step_starts(start, int(end), stride):
            out.vision.append(np.asarray(vision[idx], dtype=np.float32))
            if tactile is not None:
                out.tactile.append(np.asarray(tactile[idx], dtype=np.float32))
            chunks = np.stack([actions[i : i + stride] for i in idx]).astype(np.float32)  # (T, A, action_dim)
            out.actions.append(chunks)
            out.groups.append(episode)
            out.frames.append(idx)
            if frames is not None:
                now = np.asarray(frames[idx])  # (T, F, H, W, 3)
                if gap:  # (T, F, 2, H, W, 3): the frame `gap` earlier (within the episode), then this one
                    now = np.stack([np.asarray(frames[np.maximum(idx - gap, start)]), now], axis=2)
                out.tactile_frames.append(now)
        start = int(end)
    return out
