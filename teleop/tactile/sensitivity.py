"""How light a touch the sensor shows: detection thresholds, imprint curves, invisible contacts.

An imprint is *visible* when at least ``min_pixels`` pixels differ from the no-contact image by more
than ``3 * noise_std`` in some colour channel; on the bench this is judged on the noise-free image
(the signal, not a draw of the noise). Over recorded data, where frames carry noise and video
compression, the margin is calibrated from the dataset itself, on frames whose finger reports no
force: the level that the ``min_pixels``-th largest difference of 99 % of those frames stays below.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from teleop.tactile.config import TactileConfig

MIN_PIXELS = 5  # "an imprint above 3 noise std over at least a few pixels"
SWEEP = tuple(float(f) for f in np.geomspace(0.002, 2.0, 31))  # [N]


def visible_pixels(image: np.ndarray, background: np.ndarray, margin: float) -> int:
    """Pixels whose largest channel difference from ``background`` exceeds ``margin`` [levels]."""
    diff = np.abs(image.astype(np.int16) - background.astype(np.int16)).max(axis=-1)
    return int((diff > margin).sum())


def detection_threshold(
    shape: str,
    finger: str = "index",
    config: TactileConfig | None = None,
    forces: Sequence[float] = SWEEP,
    min_pixels: int = MIN_PIXELS,
    x: float = 0.004,
) -> float | None:
    """The smallest force of ``forces`` [N] whose noise-free imprint is visible above ``3 * noise_std``
    of ``config`` (at pad position ``x`` [m]); None when none is."""
    from teleop.tactile.indenter import IndenterBench

    config = config if config is not None else TactileConfig()
    margin = 3.0 * config.noise_std
    bench = IndenterBench(shape, dataclasses.replace(config, noise_std=0.0), finger=finger)
    for force in sorted(forces):
        if visible_pixels(bench.press(force, x=x).image, bench.sensor.background, margin) >= min_pixels:
            return float(force)
    return None


def imprint_curve(
    shape: str, forces: Sequence[float], finger: str = "index", config: TactileConfig | None = None, x: float = 0.004
) -> list[dict[str, float]]:
    """Per force [N]: the visible area [px] (noise-free, ``3 * noise_std`` margin), the indented area
    [px] and the deepest indentation [m]."""
    from teleop.tactile.indenter import IndenterBench
    from teleop.tactile.moments import imprint_stats

    config = config if config is not None else TactileConfig()
    bench = IndenterBench(shape, dataclasses.replace(config, noise_std=0.0), finger=finger)
    out = []
    for force in forces:
        result = bench.press(force, x=x)
        stats = imprint_stats(result.indentation)
        visible = visible_pixels(result.image, bench.sensor.background, 3.0 * config.noise_std)
        out.append({"force": float(force), "visible_px": visible, "indented_px": stats.area, "depth_m": stats.depth})
    return out


@dataclasses.dataclass
class InvisibleContacts:
    """Contact frames of one dataset whose images show nothing.

    Attributes:
        contact_frames: Finger-frames whose reported normal force exceeds the force threshold.
        invisible: Of those, the ones with fewer than ``min_pixels`` pixels beyond the margin.
        margin: The dataset's no-contact difference margin [levels] (the largest over its episodes).
        by_finger: ``(contact_frames, invisible)`` per finger.
    """

    contact_frames: int
    invisible: int
    margin: float
    by_finger: dict[str, tuple[int, int]]

    @property
    def fraction(self) -> float:
        return self.invisible / self.contact_frames if self.contact_frames else float("nan")


def invisible_contacts(
    images: dict[str, np.ndarray],
    normal: dict[str, np.ndarray],
    backgrounds: dict[str, np.ndarray],
    force: float = 0.1,
    min_pixels: int = MIN_PIXELS,
    quantile: float = 0.99,
) -> InvisibleContacts:
    """Count contact frames (normal > ``force`` [N]) without a visible imprint.

    Args:
        images: Per finger, its frames ``uint8 (T, H, W, 3)``.
        normal: Per finger, the reported normal force per frame ``(T,)`` [N].
        backgrounds: Per finger, its no-contact image (the reference where a finger has fewer than
            10 frames without force).
    """
    # The reference: the finger's no-contact frames as the dataset holds them (their median), as a
    # real sensor is calibrated through its own pipeline; the codec's static error (chroma at the
    # image circle's rim) is then not taken for an imprint. The margin: the level below which the
    # min_pixels-th largest difference of `quantile` of those frames stays, so a frame without an
    # imprint passes as visible only 1 - quantile of the time.
    reference, kth = {}, []
    for finger, frames in images.items():
        idle = np.flatnonzero(normal[finger] <= 0.0)[:200]
        ref = np.median(frames[idle], axis=0) if idle.size >= 10 else backgrounds[finger]
        reference[finger] = np.rint(ref).astype(np.uint8)
        for t in idle:
            diff = np.abs(frames[t].astype(np.int16) - reference[finger].astype(np.int16)).max(axis=-1).ravel()
            kth.append(int(np.partition(diff, diff.size - min_pixels)[diff.size - min_pixels]))
    margin = float(np.quantile(kth, quantile)) if kth else 0.0
    by_finger = {}
    for finger, frames in images.items():
        touching = np.flatnonzero(normal[finger] > force)
        unseen = sum(visible_pixels(frames[t], reference[finger], margin) < min_pixels for t in touching)
        by_finger[finger] = (int(touching.size), int(unseen))
    return InvisibleContacts(
        sum(c for c, _ in by_finger.values()), sum(u for _, u in by_finger.values()), margin, by_finger
    )
