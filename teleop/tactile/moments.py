"""Shape statistics of an indentation map: area, depth, centroid and second moments."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ImprintStats:
    """Attributes:
    area: Pixels indented more than the threshold.
    depth: Deepest indentation [m].
    volume: Sum of indentation over pixels [m px].
    centroid: Indentation-weighted (row, col) [px]; NaN without imprint.
    elongation: Ratio of the major to the minor standard deviation (1 = round).
    orientation: Angle of the major axis from the row axis [rad], in [0, pi).
    """

    area: int
    depth: float
    volume: float
    centroid: tuple[float, float]
    elongation: float
    orientation: float


def imprint_stats(indentation: np.ndarray, threshold: float = 1e-5) -> ImprintStats:
    """Statistics of an indentation map [m] (pixels below ``threshold`` [m] count as untouched)."""
    ind = np.where(indentation > threshold, indentation, 0.0).astype(np.float64)
    total = float(ind.sum())
    if total <= 0:
        nan = float("nan")
        return ImprintStats(0, 0.0, 0.0, (nan, nan), nan, nan)
    rows, cols = np.indices(ind.shape)
    w = ind / total
    r0, c0 = float((w * rows).sum()), float((w * cols).sum())
    dr, dc = rows - r0, cols - c0
    cov = np.array([[(w * dr * dr).sum(), (w * dr * dc).sum()], [(w * dr * dc).sum(), (w * dc * dc).sum()]])
    evals, evecs = np.linalg.eigh(cov)
    major = evecs[:, 1]
    elongation = float(np.sqrt(max(evals[1], 1e-12) / max(evals[0], 1e-12)))
    orientation = float(np.arctan2(major[1], major[0]) % np.pi)
    return ImprintStats(int((ind > 0).sum()), float(ind.max()), total, (r0, c0), elongation, orientation)
