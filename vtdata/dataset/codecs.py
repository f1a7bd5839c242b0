"""Video codecs of the camera streams (importable without LeRobot)."""

from __future__ import annotations

from typing import Any

from vtdata.errors import VtdataError

VIDEO_CODECS = ("h264", "libsvtav1")


TACTILE_CRF = {"h264": 17, "libsvtav1": 20}  # finer than the scene's: a light touch is a faint, smooth imprint


def tactile_crf(codec: str) -> int:
    """CRF of the tactile streams for ``codec``. At h264's default 23, a 0.2-0.3 N push against the
    3.5 cm fruit (an imprint 11-15 levels deep, noise-free) was lost in 6 of 32 contact frames of one
    finger; at 17, 2 (the raw frames: 1), at 1.1 instead of 0.6 KB per 120x160 frame
    (``bench/tactile.py`` datasets; the scene keeps 23)."""
    return TACTILE_CRF[codec]


def video_encoder(codec: str, crf: int | None = None) -> Any:
    """LeRobot RGB encoder settings for ``codec``.

    ``h264`` (vtdata's default): x264 ``ultrafast`` at CRF 23 with LeRobot's GOP of 2. Measured on a
    push episode against ``veryfast``: 1.5x the bytes (3.5 vs 2.0 KB per scene frame, 0.4 vs 0.3 KB
    per tactile frame), higher PSNR (39.9 vs 37.9 dB scene, 40.7 vs 40.4 dB tactile), about half
    the encoding time. ``libsvtav1`` is LeRobot's default (smaller files, slower here).
    """
    from lerobot.configs.video import RGBEncoderConfig

    if codec not in VIDEO_CODECS:
        raise VtdataError(f"Unknown video codec {codec!r}. Available codecs: {', '.join(VIDEO_CODECS)}")
    if codec == "h264":
        return RGBEncoderConfig(vcodec="h264", crf=23 if crf is None else crf, preset="ultrafast")
    return RGBEncoderConfig(vcodec="libsvtav1", **({} if crf is None else {"crf": crf}))
