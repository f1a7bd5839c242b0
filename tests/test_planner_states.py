"""The states a latent-cost planner is fooled by (``train-encoder --planner-states``): CEM through the
scene encoder's own cost, in the true simulator, from recorded states towards the state ``ahead`` s
later; its lowest-cost candidates kept with their true positions."""

from __future__ import annotations

import numpy as np
import pytest

from teleop.env_config import EnvConfig
from vtdata.collect.record import RecordConfig, record
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError
from vtdata.learning.encoders import EncoderTrainConfig, recorded_points, train_encoders
from vtdata.learning.planner_states import planner_frames
from vtwm.cem import CEMConfig
from vtwm.encoders import ConvAEConfig, ConvAutoencoder

SMALL = EnvConfig(camera_height=48, camera_width=80)
CEM2 = CEMConfig(population=8, iterations=2, elites=3)  # small searches: the paper's are 36 x 10
CEM4 = CEMConfig(population=8, iterations=4, elites=3)


@pytest.fixture(scope="module")
def pushed(tmp_path_factory):
    out = tmp_path_factory.mktemp("planner_states") / "push"
    record(RecordConfig(task="push", episodes=2, out=out, max_seconds=2.0, failure_rate=0.0), SMALL, progress=False)
    return out


@pytest.fixture(scope="module")
def encoder():
    import torch

    torch.manual_seed(0)
    return ConvAutoencoder(ConvAEConfig(input_hw=(32, 48)), "scene").eval()


def test_planner_states_are_the_searchs_lowest_costs_with_their_distance_to_the_goal(pushed, encoder):
    ds = VtDataset(pushed)
    frames, points, costs, gaps = planner_frames(ds, encoder, keep=3, stride=20, ahead=0.5, config=CEM2, progress=False)
    episodes = [recorded_points(ds.episode(e, []).columns) for e in range(ds.total_episodes)]
    starts = [(e, t) for e, p in enumerate(episodes) for t in range(0, len(p) - 15, 20)]  # 0.5 s = 15 frames at 30 Hz
    assert frames.shape == (3 * len(starts), 48, 80, 3) and frames.dtype == np.uint8
    assert points.shape == (len(frames), 2, 3) and np.all(np.isfinite(points))  # the fruit, then the wrist
    # each start's states, ascending in latent cost, and each gap measured to the recorded state 0.5 s later
    assert np.all(np.diff(costs.reshape(len(starts), 3), axis=1) >= 0)
    goals = np.repeat(np.stack([episodes[e][t + 15] for e, t in starts]), 3, axis=0)  # (N, 2, 3)
    np.testing.assert_allclose(gaps, np.linalg.norm(points - goals, axis=-1).sum(1), atol=1e-6)  # recorded in float32
    assert np.median(gaps) > 0.005, "the plans end where the goal is: nothing to learn from"
    # seeded; the kept states are the lowest of everything evaluated: keeping more only adds after them
    more = planner_frames(ds, encoder, keep=5, stride=20, ahead=0.5, config=CEM2, progress=False)
    np.testing.assert_array_equal(
        more[0].reshape(len(starts), 5, 48, 80, 3)[:, :3], frames.reshape(len(starts), 3, 48, 80, 3)
    )
    assert np.all(more[2].reshape(len(starts), 5)[:, 3:] >= costs.reshape(len(starts), 3)[:, -1:])
    # a longer search finds a lower cost from the same first draws (CEM keeps the best it has seen)
    longer = planner_frames(ds, encoder, keep=1, stride=20, ahead=0.5, config=CEM4, progress=False)
    assert np.all(longer[2] <= costs.reshape(len(starts), 3)[:, 0] + 1e-6)
    assert np.any(longer[2] < costs.reshape(len(starts), 3)[:, 0])


@pytest.mark.slow
def test_an_interrupted_search_resumes_from_the_start_states_it_finished(pushed, encoder, tmp_path, monkeypatch):
    import vtwm.cem as module

    ds = VtDataset(pushed)
    whole = planner_frames(ds, encoder, keep=2, stride=20, ahead=0.5, config=CEM2, progress=False)
    real, calls, died = module.cem, [], []

    def dies_on_the_third(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3 and not died:
            died.append(1)
            raise RuntimeError("killed")  # the session's end, mid-search
        return real(*args, **kwargs)

    monkeypatch.setattr(module, "cem", dies_on_the_third)
    with pytest.raises(RuntimeError, match="killed"):
        planner_frames(ds, encoder, keep=2, stride=20, ahead=0.5, config=CEM2, progress=False, cache=tmp_path)
    (folder,) = tmp_path.iterdir()  # keyed by the encoder and the settings
    assert len(list(folder.glob("*.npz"))) == 2 and not list(folder.glob("*.part.npz"))
    calls.clear()
    again = planner_frames(ds, encoder, keep=2, stride=20, ahead=0.5, config=CEM2, progress=False, cache=tmp_path)
    assert len(calls) == len(whole[0]) // 2 - 2  # only the starts not finished before
    for a, b in zip(whole, again, strict=True):
        np.testing.assert_array_equal(a, b)  # the same as one uninterrupted search
    planner_frames(ds, encoder, keep=1, stride=20, ahead=0.5, config=CEM2, progress=False, cache=tmp_path)
    assert len(list(tmp_path.iterdir())) == 2  # other settings: another folder, nothing taken from the first


def test_planner_state_arguments_are_checked(pushed, encoder):
    ds = VtDataset(pushed)
    with pytest.raises(VtdataError, match="must be >= 1"):
        planner_frames(ds, encoder, keep=0, stride=20)
    with pytest.raises(VtdataError, match="cannot keep 80 of 16"):
        planner_frames(ds, encoder, keep=80, stride=20, config=CEM2)
    with pytest.raises(VtdataError, match="no episode is longer than 5 s"):
        planner_frames(ds, encoder, keep=1, stride=20, ahead=5.0)
    with pytest.raises(VtdataError, match="only with --objective metric"):
        EncoderTrainConfig([pushed], planner_states=4, objective="objects")
    with pytest.raises(VtdataError, match="--planner-stride, --planner-steps"):
        EncoderTrainConfig([pushed], planner_states=4, objective="metric", planner_ahead=0.0)
    with pytest.raises(VtdataError, match="give --planner-states"):
        EncoderTrainConfig([pushed], refine=True)


def test_train_encoder_refines_the_scene_encoder_on_its_planner_states(pushed, tmp_path, monkeypatch):
    import shutil

    import vtdata.learning.planner_states as module
    import vtwm.encoders

    data = tmp_path / "push"
    shutil.copytree(pushed, data)
    calls: list[tuple[str, int, float, tuple | None]] = []
    real_train, real_mine = vtwm.encoders.train_autoencoder, module.planner_frames

    def spy(ae, frames, steps, **kwargs):
        states = kwargs.get("states")
        calls.append((ae.name, len(frames), kwargs["lr"], None if states is None else states.shape))
        return real_train(ae, frames, steps, **kwargs)

    def mine(ds, encoder, keep, stride, ahead, seed=0, progress=True, config=None, cache=None):
        assert cache == ds.encoder_path("scene").parent / "planner_states"
        return real_mine(ds, encoder, keep, stride, ahead, seed=seed, progress=False, config=CEM2, cache=cache)

    monkeypatch.setattr(vtwm.encoders, "train_autoencoder", spy)
    monkeypatch.setattr(module, "planner_frames", mine)
    ds = VtDataset(data)
    n = sum(len(ds.episode(e, []).columns["frame_index"][::3]) for e in range(ds.total_episodes))
    lengths = [len(ds.episode(e, []).columns["frame_index"]) for e in range(ds.total_episodes)]
    starts = sum(len(range(0, t - 30, 25)) for t in lengths)
    cfg = dict(steps=2, objective="metric", scene_hw=(32, 48), planner_states=2, planner_stride=25, planner_steps=3)
    train_encoders(EncoderTrainConfig([data], **cfg))
    assert [c[0] for c in calls] == ["scene", "tactile", "scene"]
    assert calls[0][1] == n and calls[2][1] == n + 2 * starts  # recorded frames, then the planner's states added
    assert calls[2][3] == (n + 2 * starts, 6) and calls[2][2] < calls[0][2]  # with their positions, a lower rate
    assert not (ds.encoder_path("scene").parent / "planner_states").exists()  # the searches' results, once saved
    first = ConvAutoencoder.load(ds.encoder_path("scene")).state_dict()
    tactile = ds.encoder_path("tactile").read_bytes()
    calls.clear()
    train_encoders(EncoderTrainConfig([data], refine=True, planner_rounds=2, **cfg))  # from the saved encoders
    assert [c[0] for c in calls] == ["scene", "scene"] and calls[1][1] == n + 4 * starts  # two rounds, no tactile
    assert ds.encoder_path("tactile").read_bytes() == tactile
    refined = ConvAutoencoder.load(ds.encoder_path("scene")).state_dict()
    assert any(not np.array_equal(first[k].numpy(), refined[k].numpy()) for k in first)
    with pytest.raises(VtdataError, match="sees"):
        train_encoders(EncoderTrainConfig([data], refine=True, **{**cfg, "scene_hw": (64, 96)}))
