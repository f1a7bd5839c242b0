"""LeRobot's running image statistics, computed faster with the same numbers.

LeRobot keeps per-channel statistics of a video stream's sampled frames in a
``RunningQuantileStats``: mean, std, min, max and quantiles read off a 5000-bin histogram per channel
whose range follows the data. Two of its steps cost most of an episode's write session here (about
0.37 s per camera for 100 frames whose range is settled, several times that while it still widens):
``np.histogram`` sorts each channel's pixels into 5000 bins, and every widening of the range re-bins
the old histogram in a Python loop over its 5000 bins.

:class:`ImageQuantileStats` gives the same statistics, bit for bit (``tests/test_image_stats.py``
compares every field against LeRobot's class): pixels are integers 0-255, so a frame's channel
histogram is the 256-value ``np.bincount`` with each value's count added to the bin that
``np.histogram`` would put it in (min and max are read off the same counts); and the re-binning is
one ``np.searchsorted`` and ``np.add.at`` over the occupied bins, in the loop's order. The mean is read
off the same counts, which is exact for frames of up to 65,793 pixels (a 192 x 320 camera frame has
61,440), and ``np.mean`` beyond. The mean of the squares is LeRobot's ``np.mean(values**2, axis=0)``
summed in its own order: over the rows of a C-ordered ``(N, C)`` array with ``C > 1``, NumPy's reduction
adds one row after another (its inner loop runs over the channels, so no pairwise summation), which a
running sum along each channel's contiguous row (``np.add.accumulate``) repeats, float32 rounding and
all, at a third of the time; other layouts take ``np.mean`` itself.
"""

from __future__ import annotations

import numpy as np
from lerobot.datasets.compute_stats import RunningQuantileStats

PIXEL_VALUES = np.arange(256, dtype=np.float32).astype(np.float64)  # what np.histogram compares with the edges
# Up to this many pixels per channel, every partial sum of their float32 values is an integer below 2**24,
# so float32 summation in any order is exact and the sum can be read off the value counts
EXACT_SUM_PIXELS = (2**24 - 1) // 255


def _exact_mean(counts: np.ndarray, n: int) -> np.ndarray:
    """``np.mean(values, axis=0)`` of ``n`` float32 pixel values per channel from their value counts
    ``(C, 256)``, bit for bit: the float32 sum is exact (``n <= EXACT_SUM_PIXELS``), and the division is
    the one ``np.mean`` does (a float32 array by an ``intp`` count, computed in float64, cast back)."""
    total = (counts.astype(np.int64) @ np.arange(256, dtype=np.int64)).astype(np.float32)  # (C,)
    return np.true_divide(total, np.intp(n), out=total, casting="unsafe")


def _sequential_mean_of_squares(planes: np.ndarray) -> np.ndarray:
    """``np.mean(values**2, axis=0)`` of the float32 values of a C-ordered ``(N, C)`` uint8 array with
    ``C > 1``, bit for bit, from its channel planes ``(C, N)``: that reduction adds the rows in order, and
    so does the running sum along each plane (the squares, at most 255**2, are exact in float32)."""
    squares = planes.astype(np.float32)  # (C, N)
    np.multiply(squares, squares, out=squares)
    np.add.accumulate(squares, axis=1, out=squares)
    total = squares[:, -1].copy()  # (C,)
    return np.true_divide(total, np.intp(planes.shape[1]), out=total, casting="unsafe")


class ImageQuantileStats(RunningQuantileStats):
    """``RunningQuantileStats`` for batches of 8-bit pixels, shaped ``(..., C)``.

    Batches of another dtype, or empty ones, go through LeRobot's own code, so the class is a
    drop-in for any input.
    """

    def update(self, batch: np.ndarray) -> None:
        """Add a batch of vectors (every dimension but the last is a batch dimension)."""
        if batch.dtype != np.uint8 or batch.size == 0:
            super().update(batch)
            return
        pixels = batch.reshape(-1, batch.shape[-1])  # (N, C)
        num_elements, vector_length = pixels.shape
        planes = np.ascontiguousarray(pixels.T)  # (C, N): each channel's pixels in one row
        counts = np.stack([np.bincount(plane, minlength=256) for plane in planes])  # (C, 256)
        occupied = counts > 0
        batch_min = np.array([np.flatnonzero(row)[0] for row in occupied], dtype=np.float32)  # = np.min(batch, 0)
        batch_max = np.array([np.flatnonzero(row)[-1] for row in occupied], dtype=np.float32)
        values = None if vector_length > 1 and pixels.flags.c_contiguous else pixels.astype(np.float32)
        if num_elements <= EXACT_SUM_PIXELS:
            batch_mean = _exact_mean(counts, num_elements)
        else:
            batch_mean = np.mean(pixels.astype(np.float32) if values is None else values, axis=0)
        batch_mean_of_squares = _sequential_mean_of_squares(planes) if values is None else np.mean(values**2, axis=0)
        if self._count == 0:
            self._mean = batch_mean.copy()
            self._mean_of_squares = batch_mean_of_squares.copy()
            self._min, self._max = batch_min, batch_max
            self._histograms = [np.zeros(self._num_quantile_bins) for _ in range(vector_length)]
            self._bin_edges = [
                np.linspace(self._min[i] - 1e-10, self._max[i] + 1e-10, self._num_quantile_bins + 1)
                for i in range(vector_length)
            ]
        else:
            if vector_length != self._mean.size:
                raise ValueError(
                    f"a batch of {vector_length} channels after batches of {self._mean.size}: "
                    "one ImageQuantileStats takes one stream"
                )
            widened = np.any(batch_max > self._max) or np.any(batch_min < self._min)
            self._max = np.maximum(self._max, batch_max)
            self._min = np.minimum(self._min, batch_min)
            if widened:
                self._adjust_histograms()
        self._count += num_elements
        self._mean += (batch_mean - self._mean) * (num_elements / self._count)
        self._mean_of_squares += (batch_mean_of_squares - self._mean_of_squares) * (num_elements / self._count)
        self._add_counts(counts)

    def _add_counts(self, counts: np.ndarray) -> None:
        """Add each channel's 256 value counts to the bins ``np.histogram`` puts those values in."""
        values = PIXEL_VALUES
        for hist, edges, row in zip(self._histograms, self._bin_edges, counts, strict=True):
            present = row > 0
            # np.histogram's bins: [edges[k], edges[k + 1]), the last one closed; values outside are dropped
            bins = np.searchsorted(edges, values[present], side="right") - 1
            bins[values[present] == edges[-1]] = len(hist) - 1
            inside = (bins >= 0) & (bins < len(hist))
            np.add.at(hist, bins[inside], row[present][inside].astype(hist.dtype))

    def _adjust_histograms(self) -> None:
        """Re-bin every channel's histogram onto the widened range, as LeRobot's loop does."""
        for i in range(len(self._histograms)):
            old_edges = self._bin_edges[i]
            old_hist = self._histograms[i]
            padding = (self._max[i] - self._min[i]) * 1e-10
            new_edges = np.linspace(self._min[i] - padding, self._max[i] + padding, self._num_quantile_bins + 1)
            old_centers = (old_edges[:-1] + old_edges[1:]) / 2
            occupied = old_hist > 0
            bins = np.clip(np.searchsorted(new_edges, old_centers[occupied]) - 1, 0, self._num_quantile_bins - 1)
            new_hist = np.zeros(self._num_quantile_bins)
            np.add.at(new_hist, bins, old_hist[occupied])
            self._histograms[i] = new_hist
            self._bin_edges[i] = new_edges
