"""Candidate-state frames for the scene encoder (``train-encoder --candidates``): the end states of
CEM-drawn plans run in the simulator from recorded states, off the demonstrated path, rendered with
their object and wrist positions."""

from __future__ import annotations

import numpy as np
import pytest

from teleop.env_config import EnvConfig
from vtdata.collect.record import RecordConfig, record
from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError
from vtdata.learning.candidates import action_chunks, candidate_frames
from vtdata.learning.encoders import EncoderTrainConfig, recorded_points, train_encoders

SMALL = EnvConfig(camera_height=48, camera_width=80)


@pytest.fixture(scope="module")
def pushed(tmp_path_factory):
    out = tmp_path_factory.mktemp("candidates") / "push"
    record(RecordConfig(task="push", episodes=2, out=out, max_seconds=2.0, failure_rate=0.0), SMALL, progress=False)
    return out


def test_candidates_leave_the_demonstrated_path_and_carry_their_positions(pushed):
    ds = VtDataset(pushed)
    frames, points = candidate_frames(ds, per=4, stride=20, progress=False)
    lengths = [len(ds.episode(e, []).columns["frame_index"]) for e in range(ds.total_episodes)]
    starts = [t for n in lengths for t in range(0, n, 20)]
    assert frames.shape == (4 * len(starts), 48, 80, 3) and frames.dtype == np.uint8
    assert points.shape == (len(frames), 2, 3) and np.all(np.isfinite(points))  # the fruit, then the wrist
    recorded = np.concatenate([recorded_points(ds.episode(e, []).columns)[::20] for e in range(ds.total_episodes)])
    start_wrist = np.repeat(recorded[:, -1], 4, axis=0)
    moved = np.linalg.norm(points[:, -1] - start_wrist, axis=1)  # 2 s of a CEM-drawn plan from each start
    assert np.median(moved) > 0.03, "candidates end where they started"
    spread = points[:4, -1].std(0).max()  # the 4 plans from one state end apart
    assert spread > 0.01
    assert len({f.tobytes() for f in frames[:4]}) == 4  # and look different
    np.testing.assert_array_equal(candidate_frames(ds, per=4, stride=20, progress=False)[0], frames)  # seeded
    with pytest.raises(VtdataError, match="must be >= 1"):
        candidate_frames(ds, per=0, stride=20)


def test_narrower_spreads_end_nearer_one_another(pushed):
    ds = VtDataset(pushed)
    _, points = candidate_frames(ds, per=4, stride=40, spreads=(1.0, 0.2), progress=False)
    wrists = points[:, -1].reshape(-1, 2, 4, 3)  # (start states, spread, plan, xyz)
    spread = wrists.std(axis=2).max(axis=-1)  # (start states, spread) [m]
    assert np.all(spread[:, 1] < spread[:, 0]), spread
    with pytest.raises(VtdataError, match="spreads must be > 0"):
        candidate_frames(ds, per=2, stride=40, spreads=(0.0,))


def test_action_chunks_cut_every_start_phase_into_6_hz_steps():
    episode = np.arange(12 * 8, dtype=np.float32).reshape(12, 8)
    chunks = action_chunks([episode], fps=30.0)  # 5 frames per step; starts 0, 5 | 1, 6 | 2, 7 (3, 4: one step)
    assert chunks.shape == (6, 5, 8)
    np.testing.assert_array_equal(chunks[1], episode[5:10])
    np.testing.assert_array_equal(chunks[2], episode[1:6])
    with pytest.raises(VtdataError, match="long enough for two"):
        action_chunks([episode[:3]], fps=30.0)


def test_train_encoder_adds_the_candidate_frames(pushed, monkeypatch):
    import vtwm.encoders

    seen = {}
    real = vtwm.encoders.train_autoencoder

    def spy(ae, frames, steps, **kwargs):
        seen[ae.name] = (len(frames), None if kwargs.get("states") is None else kwargs["states"].shape)
        assert frames.shape[1:3] == ae.config.input_hw  # kept at the model's input size, not the camera's
        return real(ae, frames, steps, **kwargs)

    monkeypatch.setattr(vtwm.encoders, "train_autoencoder", spy)
    ds = VtDataset(pushed)
    n = sum(len(ds.episode(e, []).columns["frame_index"][::3]) for e in range(ds.total_episodes))
    starts = sum(len(range(0, len(ds.episode(e, []).columns["frame_index"]), 30)) for e in range(ds.total_episodes))
    train_encoders(EncoderTrainConfig([pushed], steps=2, objective="metric", candidates=3))
    assert seen["scene"] == (n + 3 * starts, (n + 3 * starts, 6))  # recorded + candidate frames, with positions
    assert seen["tactile"][0] == 4 * n  # the tactile encoder trains on recorded frames only
    with pytest.raises(VtdataError, match="--candidates must be >= 0"):
        EncoderTrainConfig([pushed], candidates=-1)
    with pytest.raises(VtdataError, match="--candidate-spreads must be numbers > 0"):
        EncoderTrainConfig([pushed], candidates=2, candidate_spreads=(1.0, -0.5))
    assert schema.SCENE_KEY in ds.features


def test_tasks_with_different_objects_train_one_metric_encoder(pushed, tmp_path, monkeypatch):
    """The study's case: push (a fruit) and stack_cubes (two cubes) in one metric encoder; each
    task's states compared within the task only (zero-padded to one width)."""
    import vtwm.encoders

    stacked = tmp_path / "stack_cubes"
    record(RecordConfig(task="stack_cubes", episodes=1, out=stacked, max_seconds=2.0, failure_rate=0.0), SMALL, progress=False)  # fmt: skip
    seen = {}
    real = vtwm.encoders.train_autoencoder

    def spy(ae, frames, steps, **kwargs):
        seen[ae.name] = kwargs
        return real(ae, frames, steps, **kwargs)

    monkeypatch.setattr(vtwm.encoders, "train_autoencoder", spy)
    train_encoders(EncoderTrainConfig([pushed, stacked], steps=2, objective="metric", candidates=2))
    states, groups = seen["scene"]["states"], seen["scene"]["groups"]
    assert states.shape[1] == 9 and len(groups) == len(states)  # two cubes and the wrist: the widest
    assert set(groups) == {0, 1} and np.all(states[groups == 0, 6:] == 0)  # push's padded
    assert np.any(states[groups == 1, 6:] != 0)
    assert seen["tactile"]["groups"] is None and seen["tactile"]["states"] is None
