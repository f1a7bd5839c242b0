"""Loading pretrained TorchScript weights from a local folder or a Hugging Face hub id (offline first)."""

from __future__ import annotations

from pathlib import Path

import torch

from vtwm.errors import WeightsNotFound


def resolve(source: str | Path, files: tuple[str, ...], allow_download: bool = False) -> Path:
    """The folder holding ``files``: ``source`` itself if it is a folder, else a hub id looked up in the
    local Hugging Face cache (downloaded only with ``allow_download``)."""
    folder = Path(source)
    if folder.is_dir():
        missing = [f for f in files if not (folder / f).is_file()]
        if missing:
            raise WeightsNotFound(f"{folder} lacks {', '.join(missing)} (expected files: {', '.join(files)})")
        return folder
    try:
        from huggingface_hub import snapshot_download

        path = snapshot_download(str(source), allow_patterns=list(files), local_files_only=not allow_download)
    except Exception as exc:  # offline, unknown repo, no cache
        how = "" if allow_download else " (downloads are off: pass allow_download=True, or a local folder)"
        raise WeightsNotFound(f"No weights for {source!r}: not a local folder and not in the hub cache{how}") from exc
    return resolve(path, files)


def load_jit(folder: Path, name: str, device: str | torch.device = "cpu") -> torch.jit.ScriptModule:
    module = torch.jit.load(str(Path(folder) / name), map_location=device)
    return module.eval()
