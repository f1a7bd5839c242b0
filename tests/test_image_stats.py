"""ImageQuantileStats gives LeRobot's RunningQuantileStats' numbers exactly, for any sequence of frames."""

import numpy as np
import pytest
from lerobot.datasets.compute_stats import RunningQuantileStats

from vtdata.dataset.image_stats import ImageQuantileStats


def _frames(kind: str, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    if kind == "widening":  # the range grows with most frames: every update re-bins
        return [(rng.integers(0, 256, (24, 40, 3)) * (0.2 + 0.8 * i / n)).astype(np.uint8) for i in range(n)]
    if kind == "contact":  # a flat tactile image, then an imprint appears and deepens
        frames = []
        for i in range(n):
            frame = np.full((30, 40, 3), 128, np.uint8) + rng.integers(0, 3, (30, 40, 3)).astype(np.uint8)
            frame[10:20, 12:28] = np.clip(128 + 12 * max(0, i - n // 3), 0, 255)
            frames.append(frame)
        return frames
    if kind == "constant":  # one value per channel: the histogram's range is a point
        return [np.full((8, 8, 3), (0, 17, 255), np.uint8) for _ in range(n)]
    return [rng.integers(0, 256, (32, 48, 3), dtype=np.uint8) for _ in range(n)]


@pytest.mark.parametrize("kind", ["widening", "contact", "constant", "settled"])
def test_image_stats_equal_lerobots_bit_for_bit(kind: str) -> None:
    rng = np.random.default_rng(3)
    ours, theirs = ImageQuantileStats(), RunningQuantileStats()
    for frame in _frames(kind, 40, rng):
        ours.update(frame.reshape(-1, 3))
        theirs.update(frame.reshape(-1, 3))
    a, b = ours.get_statistics(), theirs.get_statistics()
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    for h_ours, h_theirs in zip(ours._histograms, theirs._histograms, strict=True):
        np.testing.assert_array_equal(h_ours, h_theirs)


def test_image_stats_of_float_batches_take_lerobots_path() -> None:
    rng = np.random.default_rng(4)
    ours, theirs = ImageQuantileStats(), RunningQuantileStats()
    for _ in range(5):
        batch = rng.normal(size=(50, 2)).astype(np.float32)
        ours.update(batch)
        theirs.update(batch)
    for key, value in theirs.get_statistics().items():
        np.testing.assert_array_equal(ours.get_statistics()[key], value, err_msg=key)


@pytest.mark.parametrize("shape", [(192, 320), (256, 257), (257, 257)])  # a camera frame; the last exact; past it
def test_image_stats_of_full_frames_equal_lerobots_bit_for_bit(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(5)
    ours, theirs = ImageQuantileStats(), RunningQuantileStats()
    for value in (255, 254, None, None):  # the largest sums first: where a float32 sum could round
        frame = (
            rng.integers(0, 256, (*shape, 3), dtype=np.uint8)
            if value is None
            else np.full((*shape, 3), value, np.uint8)
        )
        frame[0, 0] = (0, 128, 255)
        ours.update(frame.reshape(-1, 3))
        theirs.update(frame.reshape(-1, 3))
        for key, expected in theirs.get_statistics().items():
            np.testing.assert_array_equal(ours.get_statistics()[key], expected, err_msg=key)


def _layout(kind: str, rng: np.random.Generator) -> np.ndarray:
    """A batch of pixels (N, C) in one memory layout: the mean of squares' two paths and their boundary."""
    n = int(rng.integers(40_000, 70_000))  # float32 sums of squares that round
    if kind == "gray":  # one channel: NumPy's mean sums pairwise
        return rng.integers(0, 256, (n, 1), dtype=np.uint8)
    if kind == "fortran":  # channels contiguous: pairwise again
        return np.asfortranarray(rng.integers(0, 256, (n, 3), dtype=np.uint8))
    if kind == "strided":  # every other channel of a wider array: a view, not C-contiguous
        return rng.integers(0, 256, (n, 6), dtype=np.uint8)[:, ::2]
    channels = {"rgb": 3, "two": 2, "rgba": 4}[kind]
    return np.clip(rng.normal(200, 60, (n, channels)), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("kind", ["rgb", "two", "rgba", "gray", "fortran", "strided"])
def test_image_stats_of_every_layout_equal_lerobots_bit_for_bit(kind: str) -> None:
    rng = np.random.default_rng(6)
    ours, theirs = ImageQuantileStats(), RunningQuantileStats()
    for _ in range(3):
        batch = _layout(kind, rng)
        ours.update(batch)
        theirs.update(batch)
        for key, expected in theirs.get_statistics().items():
            np.testing.assert_array_equal(ours.get_statistics()[key], expected, err_msg=key)
