"""Loading weight files safely: tensors and plain containers only, never arbitrary pickled objects.

Checkpoints (``RUN/ckpt.pt``) and encoder weights (``DATASET/encoders/*.pt``) travel between machines and
through the Hugging Face Hub, so a file must never be able to run code when it is opened.
``torch.load(weights_only=True)`` unpickles tensors, dicts, lists, tuples, strings and numbers only; a
file holding anything else (a crafted ``__reduce__``, a class instance) is refused before any of it
executes.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import torch

from vtwm.errors import InvalidWeights


def load_weights(path: Path, what: str, device: str | torch.device = "cpu") -> dict[str, Any]:
    """The dict saved in ``path`` by ``torch.save``, loaded with ``weights_only=True``.

    Args:
        path: The file.
        what: What the file should be (``"world-model checkpoint"``, ``"autoencoder weights"``), for errors.
        device: Where tensors are mapped.

    Raises:
        InvalidWeights: The file is not a torch save of tensors and plain containers (damaged,
            truncated, another format, or holding objects that would run code when unpickled).
    """
    path = Path(path)
    try:
        obj = torch.load(path, map_location=device, weights_only=True)
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        raise InvalidWeights(
            f"{path} is not a valid {what}: it holds objects other than tensors and plain containers, "
            f"which are refused so that opening it cannot run code ({first[:200]})"
        ) from None
    except Exception as exc:
        raise InvalidWeights(
            f"{path} is not a valid {what} ({type(exc).__name__}: {str(exc)[:200]}); it may be damaged or truncated"
        ) from None
    if not isinstance(obj, dict):
        raise InvalidWeights(f"{path} is not a valid {what}: it holds a {type(obj).__name__}, not a dict")
    return obj


def require_keys(obj: dict[str, Any], keys: tuple[str, ...], path: Path, what: str) -> None:
    """Raise :class:`InvalidWeights` naming every key of ``keys`` that ``obj`` lacks."""
    missing = [k for k in keys if k not in obj]
    if missing:
        raise InvalidWeights(f"{path} is not a valid {what}: it lacks {', '.join(missing)}")
