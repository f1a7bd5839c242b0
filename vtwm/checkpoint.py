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
        model = WorldModel(WMConfig(**ckpt["model_config"])).to(device)
        model.load_state_dict(ckpt["model"])
    except (TypeError, RuntimeError) as exc:
        raise InvalidWeights(
            f"{path} is not a valid world-model checkpoint: {str(exc).splitlines()[0][:300]}"
        ) from None
    return model.eval(), ckpt


CHECKPOINT_KEYS = ("model", "optimizer", "step", "model_config", "train_config", "encoder_identity")


def load_checkpoint(path: Path, device: str | torch.device = "cpu") -> dict:
    """The checkpoint dict in ``path``, loaded without unpickling anything but tensors and containers."""
    ckpt = load_weights(path, "world-model checkpoint", device)
    require_keys(ckpt, CHECKPOINT_KEYS, path, "world-model checkpoint")
    return ckpt
