"""Synchronizing multi-rate streams by timestamp: the right sample per frame, gaps flagged, clocks checked."""

from __future__ import annotations

import numpy as np
import pytest

from vtdata.ingest.sync import Stream, SyncError, align, frame_clock, windows


def _reference(frame_times, stamps, tol):
    """Brute force: the latest stamp <= t within tol (arrival index), else -1."""
    out = []
    for t in frame_times:
        cands = [(s, i) for i, s in enumerate(stamps) if s <= t + 1e-9 and t - s <= tol]
        out.append(max(cands)[1] if cands else -1)
    return np.array(out)


def test_each_frame_takes_the_latest_sample_at_or_before_it():
    rng = np.random.default_rng(0)
    frames = frame_clock(0.0, 4.0, 30.0)
    assert len(frames) == 121 and frames[-1] == pytest.approx(4.0)
    # tactile at 60 Hz with jitter and a 1 % clock drift; 10 % dropped; some arrive out of order
    stamps = np.arange(0, 4.0, 1 / 60) * 1.01 + rng.normal(0, 0.002, 240)
    keep = rng.random(len(stamps)) > 0.1
    stamps = stamps[keep]
    arrival = np.arange(len(stamps)).astype(float) + rng.normal(0, 1.0, len(stamps))  # local shuffles
    stamps = stamps[np.argsort(arrival)]
    # proprioception at 500 Hz, camera at 30 Hz with a 0.2 s outage
    joints = np.arange(0, 4.0, 1 / 500)
    cam = np.arange(0, 4.0, 1 / 30) + 0.004
    cam = cam[(cam < 1.5) | (cam > 1.7)]
    streams = [Stream("tactile", stamps), Stream("joints", joints), Stream("scene", cam, tolerance=0.04)]
    result = align(frames, streams)
    for s in streams:
        np.testing.assert_array_equal(result.index[s.name], _reference(frames, s.times, result.tolerance[s.name]))
        chosen = result.index[s.name] >= 0
        assert np.all(s.times[result.index[s.name][chosen]] <= frames[chosen] + 1e-9)  # never from the future
        assert np.all(result.age[s.name][chosen] <= result.tolerance[s.name])
    gaps = result.gaps()["scene"]  # the outage is flagged, not filled with the last image
    assert gaps[0] == 0.0  # the first frame precedes the first image (stamped 4 ms)
    assert len(gaps) > 3 and all(1.5 < t < 1.8 for t in gaps[1:])
    assert "joints" not in result.gaps()
    assert not result.valid()[np.isin(frames, gaps)].any()


def test_a_clock_that_jumps_back_is_an_error_naming_stream_and_time():
    stamps = np.concatenate([np.arange(0, 1, 0.02), [0.3], np.arange(1, 2, 0.02)])
    with pytest.raises(SyncError, match=r"stream tactile_index: timestamp 0\.300000 s at message 50"):
        align(frame_clock(0, 2, 30), [Stream("tactile_index", stamps)])
    with pytest.raises(SyncError, match="non-finite timestamp at message 1"):
        Stream("joints", [0.0, np.nan])
    with pytest.raises(SyncError, match="too few"):
        align(frame_clock(0, 1, 30), [Stream("scene", [0.5])])


def test_tactile_windows_hold_the_last_k_samples_oldest_first():
    stamps = np.arange(0, 2, 1 / 60)
    stamps = np.delete(stamps, 40)  # one dropped
    frames = frame_clock(0.0, 1.0, 30.0)
    win = windows(Stream("t", stamps), frames, k=3, tolerance=1.5 / 60)
    assert win.shape == (31, 3)
    np.testing.assert_array_equal(win[0], [-1, -1, 0])  # not enough history yet
    np.testing.assert_array_equal(win[10], [18, 19, 20])  # t = 1/3 s: samples 18, 19, 20 (stamped 0.30..0.333)
    assert stamps[win[10, -1]] == pytest.approx(1 / 3)
    assert np.all(np.diff(stamps[win[15]]) > 0)
    with pytest.raises(SyncError, match=">= 1"):
        windows(Stream("t", stamps), frames, k=0, tolerance=0.1)
