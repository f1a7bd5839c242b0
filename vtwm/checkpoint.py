"""World-model checkpoints on disk: loaded as tensors and plain containers only (see :mod:`vtwm.weights`)."""

from __future__ import annotations

from pathlib import Path

import torch

from vtwm.errors import InvalidWeights
from vtwm.model import ConfigError, WMConfig, WorldModel
from vtwm.weights import load_weights, require_keys


def load_model(path: Path, device: str = "cpu") -> tuple[WorldModel, dict]:
    """A trained world model (eval mode) and its checkpoint (configs, encoder identity, tuned tactile
    encoder state under ``tactile_encoder``, or None)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(
            f"No checkpoint at {path}; train one with `vtdata train-wm --out RUN` (it writes RUN/ckpt.pt)"
        )
    ckpt = load_checkpoint(path, device)
    try:
        model = WorldModel(WMConfig(**model_config(ckpt))).to(device)
        missing, unexpected = model.load_state_dict(ckpt["model"], strict=False)
        released = {f"{n}_{k}" for n in ("action", "vision", "tactile") for k in ("shift", "scale")}
        if unexpected or set(missing) - released:  # (checkpoints of the first release had no input statistics)
            raise RuntimeError(f"missing keys {sorted(set(missing) - released)}, unexpected keys {sorted(unexpected)}")
    except (TypeError, RuntimeError) as exc:
        raise InvalidWeights(
            f"{path} is not a valid world-model checkpoint: {str(exc).splitlines()[0][:300]}"
        ) from None
    return model.eval(), ckpt


def model_config(ckpt: dict) -> dict:
    """The checkpoint's predictor settings; those of the first release predicted latents directly."""
    return {"predict_delta": False, **ckpt["model_config"]}


CHECKPOINT_KEYS = ("model", "optimizer", "step", "model_config", "train_config", "encoder_identity")


def load_checkpoint(path: Path, device: str | torch.device = "cpu") -> dict:
    """The checkpoint dict in ``path``, loaded without unpickling anything but tensors and containers."""
    ckpt = load_weights(path, "world-model checkpoint", device)
    require_keys(ckpt, CHECKPOINT_KEYS, path, "world-model checkpoint")
    return ckpt
