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


def _info(root: Path) -> dict:
    info = Path(root) / "meta" / "info.json"
    if not info.is_file():
        raise VtdataError(f"{root} is not a LeRobot dataset (no meta/info.json)")
    return json.loads(info.read_text())


def _episodes(root: Path) -> int:
    return int(_info(root)["total_episodes"])


def _tactile_keys(videos: dict) -> list[str]:
    return [k for k in videos if k.startswith("observation.images.tactile_")]


def _fingers(root: Path) -> list[str]:
    """The dataset's tactile sensors, in feature order (the order of the cache's tactile tokens)."""
    return [k.removeprefix("observation.images.tactile_") for k in _tactile_keys(_info(root)["features"])]


def train_encoders(root: Path | list[Path], steps: int = 1500, every: int = 3, seed: int = 0) -> dict[str, list[Path]]:
    """Train a scene and a tactile autoencoder on every ``every``-th frame of the dataset(s).

    With several datasets (the tasks of one multi-task model), one pair is trained on the frames of
    all and saved into each dataset's ``encoders/``, so their latent caches share one identity.
    Returns each encoder's saved files.
    """
    import shutil

    from vtwm.encoders import ConvAEConfig, ConvAutoencoder, train_autoencoder

    roots = [Path(r) for r in (root if isinstance(root, list) else [root])]
    scene, tactile = [], []
    for r in roots:
        for e in tqdm(range(_episodes(r)), desc=f"read frames of {r.name}", leave=False):
            _, _, videos = load_episode(r, e)
            scene += videos[schema.SCENE_KEY][::every]
            for key in _tactile_keys(videos):
                tactile += videos[key][::every]
    paths: dict[str, list[Path]] = {}
    for name, frames, hw in (("scene", scene, (64, 96)), ("tactile", tactile, (48, 64))):
        ae = ConvAutoencoder(ConvAEConfig(input_hw=hw), name)
        history = train_autoencoder(ae, np.stack(frames), steps=steps, seed=seed)
        logger.info("%s autoencoder: loss %.4f -> %.4f on %d frames", name, history[0], history[-1], len(frames))
        paths[name] = [r / ENCODERS / f"{name}.pt" for r in roots]
        paths[name][0].parent.mkdir(exist_ok=True)
        ae.save(paths[name][0])
        for path in paths[name][1:]:
            path.parent.mkdir(exist_ok=True)
            shutil.copyfile(paths[name][0], path)
    return paths


def _encode_frames(encoder: object, frames: list[np.ndarray], batch: int) -> np.ndarray:
    """``(N, S, D)`` tokens of ``frames`` (encoded ``batch`` at a time)."""
    import torch

    x = torch.from_numpy(np.stack(frames))
    return torch.cat([encoder.encode(x[i : i + batch]).cpu() for i in range(0, len(x), batch)]).numpy()  # type: ignore[attr-defined]


def _scene_encoder(root: Path, spec: str) -> object:
    """``ae`` (the dataset's trained autoencoder) or ``cosmos:SOURCE`` (folder or hub id)."""
    from vtwm.encoders import ConvAutoencoder

    if spec == "ae":
        return ConvAutoencoder.load(Path(root) / ENCODERS / "scene.pt")
    if spec.startswith("cosmos:"):
        from vtwm.encoders.cosmos import CosmosTokenizer

        return CosmosTokenizer(spec.removeprefix("cosmos:"))
    raise VtdataError(f"Unknown vision encoder {spec!r}. Valid: ae, cosmos:FOLDER_OR_HUB_ID")


def _tactile_encoder(root: Path, spec: str, finger: str) -> tuple[object, bool]:
    """(encoder, takes frame pairs): ``ae`` or ``sparsh:SOURCE`` (with the sensor's recorded background)."""
    from vtwm.encoders import ConvAutoencoder

    if spec == "ae":
        return ConvAutoencoder.load(Path(root) / ENCODERS / "tactile.pt"), False
    if spec.startswith("sparsh:"):
        import cv2

        from vtwm.encoders.sparsh import SparshEncoder

        path = Path(root) / "meta" / "vtdata" / f"tactile_background_{finger}.png"
        if not path.is_file():
            raise VtdataError(f"{root} has no tactile background for {finger} ({path}); Sparsh needs it")
        return SparshEncoder(spec.removeprefix("sparsh:"), cv2.imread(str(path))[..., ::-1].copy()), True
    raise VtdataError(f"Unknown tactile encoder {spec!r}. Valid: ae, sparsh:FOLDER_OR_HUB_ID")


PAIR_GAP = 5  # frames between the two tactile images Sparsh reads (0.17 s at 30 Hz)


def tactile_encoders(root: Path, spec: str) -> tuple[list[object], bool]:
    """One tactile encoder per sensor (in the dataset's sensor order) sharing one module, and whether
    it reads frame pairs: what :class:`vtwm.encoders.finetune.TactileFinetuner` fine-tunes."""
    fingers = _fingers(root)
    encoders = [_tactile_encoder(root, spec, f) for f in fingers]
    if spec == "ae":
        return [encoders[0][0]] * len(fingers), False
    for enc, _ in encoders[1:]:
        enc.model = encoders[0][0].model  # type: ignore[attr-defined]  # one set of weights, own backgrounds
    return [e for e, _ in encoders], encoders[0][1]


def encode_dataset(
    root: Path, vision: str = "ae", tactile: str = "ae", batch: int = 64, keep_tactile_frames: bool = False
) -> Path:
    """Run the chosen encoders over every frame; write the latent cache (and mark it the dataset's
    current one); return its folder.

    Args:
        vision: ``ae`` or ``cosmos:SOURCE``.
        tactile: ``ae`` or ``sparsh:SOURCE`` (pairs of frames 5 apart, 0.17 s at 30 Hz).
        keep_tactile_frames: Also store the recorded tactile images in the cache, so training can
            fine-tune the tactile encoder (``train-wm --finetune-tactile``); about 230 kB per frame.
    """
    import torch

    from vtwm.encoders.sparsh import frame_pairs
    from vtwm.latents import cache_key, write_cache

    scene_enc = _scene_encoder(root, vision)
    fingers = _fingers(root)
    tactile_enc = {f: _tactile_encoder(root, tactile, f) for f in fingers}
    identities = {"scene": scene_enc.identity, "tactile": next(iter(tactile_enc.values()))[0].identity}  # type: ignore[attr-defined]
    vis, tac, actions, raw = [], [], [], []
    fps = 30.0
    with torch.no_grad():
        for e in tqdm(range(_episodes(root)), desc="encode"):
            meta, table, videos = load_episode(root, e)
            fps = float(meta.fps)
            n = len(table["frame_index"])
            vis.append(_encode_frames(scene_enc, videos[schema.SCENE_KEY][:n], batch))
            per_sensor = []
            for f in fingers:
                encoder, pairs = tactile_enc[f]
                frames = videos[schema.tactile_key(f)][:n]
                inputs = list(frame_pairs(np.stack(frames), gap=PAIR_GAP)) if pairs else frames
                per_sensor.append(_encode_frames(encoder, inputs, batch))
            tac.append(np.concatenate(per_sensor, axis=1))
            if keep_tactile_frames:
                raw.append(np.stack([np.stack(videos[schema.tactile_key(f)][:n]) for f in fingers], axis=1))
            actions.append(np.asarray(table[schema.ACTION_KEY], dtype=np.float32))
    key = cache_key(identities)
    meta = {"specs": {"vision": vision, "tactile": tactile}, "pair_gap": PAIR_GAP if tactile != "ae" else 0}
    folder = write_cache(Path(root) / "latents" / key, vis, tac, actions, identities, fps, raw, meta)
    (Path(root) / "latents" / "current").write_text(key + "\n")
    return folder


def cache_specs(root: Path) -> dict[str, str]:
    """How the dataset's current latent cache was encoded: ``{"vision": ..., "tactile": ...}`` specs
    (``ae`` for caches written before specs were recorded)."""
    info = json.loads((find_cache(root) / "cache.json").read_text())
    return {"vision": "ae", "tactile": "ae", **info.get("specs", {})}


def scene_decoder(root: Path, purpose: str) -> object:
    """The current cache's vision encoder, which must have a decoder (for ``purpose``)."""
    spec = cache_specs(root)["vision"]
    decoder = _scene_encoder(root, spec)
    if not hasattr(decoder, "decode"):
        raise VtdataError(f"the vision encoder {spec} has no decoder; {purpose} needs decoded frames")
    return decoder


def load_caches(roots: list[Path], **options: bool) -> object:
    """The current latent caches of ``roots`` as one :class:`vtwm.data.LatentEpisodes` (a multi-task
    training set; ``sources`` index ``roots``). ``options`` go to :func:`vtwm.latents.load_cache`."""
    from vtwm.data import LatentEpisodes
    from vtwm.latents import load_cache
    from vtwm.model import ConfigError

    parts = [load_cache(find_cache(r), **options) for r in roots]
    if len(parts) == 1:
        return parts[0]
    try:
        return LatentEpisodes.concat(parts)
    except ConfigError as exc:
        raise VtdataError(f"{', '.join(str(r) for r in roots)}: {exc}") from exc


def dataset_task(root: Path) -> str | None:
    """The task a dataset was recorded for (None when it has no recording description)."""
    from vtdata.recorder import RECORDING_FILE

    path = Path(root) / RECORDING_FILE
    return json.loads(path.read_text()).get("task") if path.is_file() else None


def dataset_for_task(roots: list[Path], task: str) -> Path | None:
    """The first of ``roots`` recorded for ``task`` (None when none was)."""
    return next((r for r in roots if dataset_task(r) == task), None)


def find_cache(root: Path) -> Path:
    """The dataset's current latent cache (the last one ``vtdata encode`` wrote)."""
    current = Path(root) / "latents" / "current"
    if not (Path(root) / ENCODERS / "scene.pt").is_file() and not current.is_file():
        raise VtdataError(f"{root} has no trained encoders; run `vtdata train-encoder {root}` first")
    folder = Path(root) / "latents" / (current.read_text().strip() if current.is_file() else "")
    if not current.is_file() or not (folder / "cache.json").is_file():
        raise VtdataError(f"{root} has no latent cache; run `vtdata encode {root}` first")
    return folder
