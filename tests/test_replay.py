"""Replayable datasets: a recorded episode's stored (float32) actions, stepped from its seed, give the
recorded frames again, through contact, in SimEnv (``vtdata replay``) and in the Gymnasium env; a
re-recording with other camera settings has the same states; a changed action is caught."""

from __future__ import annotations

import shutil

import gymnasium
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import vtdata.envs  # noqa: F401  (registers vtdata/<Task>-v0)
from teleop.env_config import EnvConfig
from vtdata.cli import main
from vtdata.collect.record import RecordConfig, record
from vtdata.collect.replay import ReplayConfig, StoredActions, replay
from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError

SMALL = EnvConfig(camera_height=48, camera_width=80)


@pytest.fixture(scope="module")
def pushed(tmp_path_factory):
    """One push episode of 6 s: approach, contact (the tactile wrenches become non-zero), push."""
    out = tmp_path_factory.mktemp("replay") / "push"
    record(RecordConfig(task="push", episodes=1, out=out, max_seconds=6.0, failure_rate=0.0), SMALL, progress=False)
    return out


def columns(root):
    cols = VtDataset(root).episode(0, []).columns
    n = len(cols["frame_index"])
    return {k: np.stack(list(cols[k])).reshape(n, -1) for k in (schema.STATE_KEY, schema.ENV_KEY, schema.FORCE_KEY, schema.ACTION_KEY)}  # fmt: skip


def test_stored_actions_replay_the_episode_frame_for_frame_through_contact(pushed):
    recorded = columns(pushed)
    in_contact = np.abs(recorded[schema.FORCE_KEY]).max(axis=1) > 0.05
    assert in_contact.sum() > 20  # the replay is tested where contact makes small errors grow
    report = replay(ReplayConfig(dataset=pushed), progress=False)
    assert report.reproduced and report.frames == len(in_contact)
    assert max(report.max_error.values()) <= 1e-6


def test_the_gym_env_replays_the_recorded_episode_under_its_stored_actions(pushed):
    recorded = columns(pushed)
    (episode,) = VtDataset(pushed).episodes()
    env = gymnasium.make("vtdata/Push-v0", env_config=SMALL)
    obs, _ = env.reset(seed=episode.seed)
    for t, action in enumerate(recorded[schema.ACTION_KEY]):
        for key in (schema.STATE_KEY, schema.ENV_KEY, schema.FORCE_KEY):
            np.testing.assert_array_equal(obs[key], recorded[key][t].astype(np.float32), err_msg=f"{key} at frame {t}")
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    env.close()


def test_a_changed_action_is_caught_at_the_frame_it_changes(pushed, tmp_path, capsys):
    edited = tmp_path / "edited"
    shutil.copytree(pushed, edited)
    (path,) = (edited / "data").rglob("*.parquet")
    table = pq.read_table(path)
    actions = np.stack(table.column(schema.ACTION_KEY).to_pylist()).astype(np.float32)
    actions[90:, 0] += 2e-3  # 2 mm more per step along x from frame 90
    column = pa.array(list(actions), type=table.schema.field(schema.ACTION_KEY).type)
    pq.write_table(table.set_column(table.schema.get_field_index(schema.ACTION_KEY), schema.ACTION_KEY, column), path)
    report = replay(ReplayConfig(dataset=edited), progress=False)
    assert not report.reproduced and report.first_divergence == 91  # the frame observed after the changed action
    assert main(["replay", str(edited)]) == 1
    assert "DIFFERS from frame 91" in capsys.readouterr().out


def test_a_re_recording_with_another_camera_has_the_same_states(pushed, tmp_path, capsys):
    out = tmp_path / "big"
    assert main(["replay", str(pushed), "--out", str(out), "--camera-hw", "64", "112"]) == 0
    assert "reproduced" in capsys.readouterr().out
    ds = VtDataset(out)
    assert ds.features[schema.SCENE_KEY]["shape"][:2] == [64, 112]
    assert ds.env_config().camera_height == 64
    (original,), (again,) = VtDataset(pushed).episodes(), ds.episodes()
    assert (again.seed, again.mode, again.success) == (original.seed, original.mode, original.success)
    for key, values in columns(pushed).items():
        np.testing.assert_array_equal(columns(out)[key], values, err_msg=key)
    phases = [list(VtDataset(r).episode(0, []).columns[schema.PHASE_KEY]) for r in (pushed, out)]
    assert phases[1] == phases[0] and len(set(phases[0])) > 2  # the demonstrator's phases, frame for frame
    assert replay(ReplayConfig(dataset=out), progress=False).reproduced


def test_stored_actions_play_back_with_their_phases():
    actions = np.array([[0.001 * t, -0.002, 0.0, 1.0, 0.0, 0.0, 0.0, 0.5 * t] for t in range(3)], dtype=np.float32)
    source = StoredActions(actions, ["approach", "contact", "push"])
    source.reset(None)
    seen = []
    while (phase := source.phase) and (action := source.act(None)) is not None:
        seen.append((phase, action.to_array()))
    assert [p for p, _ in seen] == ["approach", "contact", "push"]
    np.testing.assert_array_equal(np.stack([a for _, a in seen]), actions)
    with pytest.raises(VtdataError, match="3 actions but 2 phases"):
        StoredActions(actions, ["a", "b"])


def test_bad_replays_are_named(pushed, tmp_path):
    with pytest.raises(VtdataError, match=r"has 1 episodes \(0..0\); no episode 3"):
        replay(ReplayConfig(dataset=pushed, episode=3), progress=False)
    with pytest.raises(VtdataError, match="give --out too"):
        ReplayConfig(dataset=pushed, camera_hw=(64, 96))
    with pytest.raises(VtdataError, match="height and a width"):
        ReplayConfig(dataset=pushed, out=tmp_path / "x", camera_hw=(64,))
    with pytest.raises(VtdataError, match="is the replayed dataset itself"):
        ReplayConfig(dataset=pushed, out=pushed)


def test_an_episode_replays_under_the_contact_settings_it_was_recorded_with(tmp_path, monkeypatch):
    """A rack_plate episode recorded under pyramidal cones (before the task's default became elliptic)
    replays exactly: the replay takes the cones from the recording, not from today's task."""
    from teleop.tasks.rack_plate import RackPlateConfig, RackPlateTask

    out = tmp_path / "rack"
    with monkeypatch.context() as patch:  # the task as it was before 2026-12-24
        patch.setattr(
            RackPlateTask, "default_config", classmethod(lambda cls: RackPlateConfig(friction_cone="pyramidal"))
        )
        record(
            RecordConfig(task="rack_plate", episodes=1, out=out, max_seconds=8.0, failure_rate=0.0),
            SMALL,
            progress=False,
        )
    assert VtDataset(out).recording.contact == {"friction_cone": "pyramidal", "impratio": 10.0}
    report = replay(ReplayConfig(dataset=out), progress=False)
    assert report.reproduced and max(report.max_error.values()) <= 1e-6
