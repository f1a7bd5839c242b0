"""Recording into LeRobot v3: reload, windows, metadata, bad input, crash safety."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from teleop.errors import InvalidName
from teleop.tasks import TASKS
from vtdata.cli import main as cli_main
from vtdata.collect.record import RecordConfig, record
from vtdata.dataset import VtDataset, schema
from vtdata.dataset.recorder import repair
from vtdata.errors import DatasetExists, SchemaMismatch, VtdataError
from vtdata.errors import VtdataError as _Unreadable


def saved_now(root: Path) -> int:
    """Episodes in ``root/meta/info.json`` (0 while there is none): a poll cheap enough not to miss the
    moment to interrupt (opening the dataset takes seconds on a loaded machine)."""
    try:
        return int(json.loads((root / "meta" / "info.json").read_text())["total_episodes"])
    except (OSError, ValueError, KeyError):
        return 0


def saved(root: Path) -> int:
    """Episodes saved in ``root`` so far (0 while it is not a dataset or is being rewritten)."""
    try:
        return VtDataset(root).total_episodes
    except _Unreadable:
        return 0


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ds") / "push2"
    record(RecordConfig(task="push", episodes=2, out=out, seed=3, failure_rate=0.5, max_seconds=1.0), progress=False)
    return out


def _load(root: Path, **kwargs) -> LeRobotDataset:
    return LeRobotDataset(f"vtdata/{root.name}", root=root, video_backend="pyav", **kwargs)


def test_two_episode_dataset_reloads_with_all_features(dataset):
    ds = _load(dataset)
    assert ds.num_episodes == 2
    assert ds.num_frames == 60
    assert ds.fps == 30
    item = ds[45]
    assert item["observation.images.scene"].shape == (3, 192, 320)
    for finger in ("thumb", "index", "middle", "ring"):
        assert item[schema.tactile_key(finger)].shape == (3, 120, 160)
    assert item[schema.STATE_KEY].shape == (31,)
    assert item[schema.FORCE_KEY].shape == (12,)
    assert item[schema.ENV_KEY].shape == (7,)
    assert item[schema.ACTION_KEY].shape == (8,)
    assert item["task"] == "Push the pear toward the robot."
    names = ds.meta.features[schema.STATE_KEY]["names"]
    assert names[:8] == ["wrist.x", "wrist.y", "wrist.z", "wrist.qw", "wrist.qx", "wrist.qy", "wrist.qz", "hand.state"]


def test_delta_timestamp_windows(dataset):
    deltas = {
        "observation.images.scene": [-0.1, 0.0],
        schema.tactile_key("index"): [-1 / 30, 0.0],
        schema.ACTION_KEY: [0.0, 1 / 30, 2 / 30, 3 / 30, 4 / 30],
        schema.STATE_KEY: [-2 / 30, -1 / 30, 0.0],
    }
    ds = _load(dataset, delta_timestamps=deltas)
    item = ds[35]
    assert item["observation.images.scene"].shape == (2, 3, 192, 320)
    assert item[schema.tactile_key("index")].shape == (2, 3, 120, 160)
    assert item[schema.ACTION_KEY].shape == (5, 8)
    assert item[schema.STATE_KEY].shape == (3, 31)
    plain = _load(dataset)
    np.testing.assert_allclose(item[schema.STATE_KEY][-1].numpy(), plain[35][schema.STATE_KEY].numpy())
    np.testing.assert_allclose(item[schema.STATE_KEY][0].numpy(), plain[33][schema.STATE_KEY].numpy())


def test_state_matches_recorded_actions_and_timestamps(dataset):
    ds = _load(dataset)
    frames = [ds[i] for i in range(30)]
    ts = np.array([float(f["timestamp"]) for f in frames])
    np.testing.assert_allclose(ts, np.arange(30) / 30, atol=1e-6)
    quat = np.stack([f[schema.STATE_KEY][3:7].numpy() for f in frames])
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-5)
    act = np.stack([f[schema.ACTION_KEY].numpy() for f in frames])
    np.testing.assert_allclose(np.linalg.norm(act[:, 3:7], axis=1), 1.0, atol=1e-5)


def test_episode_outcomes_modes_and_backgrounds_are_stored(dataset, capsys):
    ds = VtDataset(dataset)
    infos = ds.episodes()
    assert [i.index for i in infos] == [0, 1]
    assert sorted(i.mode for i in infos) == ["hover", "success"]
    assert [i.length for i in infos] == [30, 30] and {i.task for i in infos} == {"push"}
    for finger in ("thumb", "index", "middle", "ring"):
        background = ds.background(finger)
        assert background.shape == (120, 160, 3) and background.dtype == np.uint8 and background.std() > 5
    assert ds.recording.env is not None and ds.recording.env.tactile.height == 120
    assert ds.recording.objects == ("fruit",) and ds.instruction == "Push the pear toward the robot."
    assert cli_main(["info", str(dataset), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == 2 and summary["frames"] == 60 and summary["fps"] == 30
    assert summary["modes"] == {"success": 1, "hover": 1} or summary["modes"] == {"hover": 1, "success": 1}
    assert summary["features"][schema.SCENE_KEY]["shape"] == [192, 320, 3]


def test_existing_folder_is_refused_without_resume_or_overwrite(dataset, capsys):
    with pytest.raises(DatasetExists, match="--resume"):
        record(RecordConfig(out=dataset), progress=False)
    assert cli_main(["record", "--out", str(dataset)]) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["record", "--task", "fly"], "Available tasks: " + ", ".join(sorted(TASKS))),
        (["record", "--episodes", "0"], "--episodes must be >= 1"),
        (["record", "--failure-rate", "1.5"], "--failure-rate must be in [0, 1]"),
        (["record", "--codec", "divx"], "Available codecs"),
        (["info", "/nonexistent/dataset"], "not a LeRobot dataset"),
    ],
)
def test_bad_values_give_one_clear_error(argv, fragment, capsys):
    assert cli_main(argv) == 2
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err


def test_unknown_task_error_type():
    with pytest.raises(InvalidName):
        RecordConfig(task="fly")


def test_resume_refuses_a_different_schema(dataset, tmp_path):
    import dataclasses

    from vtdata.dataset.recorder import Recorder

    spec = VtDataset(dataset).spec
    features = schema.build_features((96, 160), (120, 160), ["fruit.x"])
    other = dataclasses.replace(spec, features=features)
    with pytest.raises(SchemaMismatch) as info:
        Recorder(dataset, other, exist="resume")
    message = str(info.value)
    assert "observation.images.scene" in message and "observation.environment_state" in message
    with pytest.raises(VtdataError, match="holds no dataset"):
        Recorder(tmp_path / "empty", other, exist="resume")


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "vtdata", *args]


def test_kill_mid_recording_keeps_finished_episodes_and_resume_continues(tmp_path):
    out = tmp_path / "killed"
    env = dict(os.environ)
    proc = subprocess.Popen(
        _cli("record", "--episodes", "30", "--out", str(out), "--max-seconds", "1.0", "--failure-rate", "0"),
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 240
    try:
        while time.time() < deadline and saved_now(out) < 2:
            time.sleep(0.2)
            assert proc.poll() is None, "recording ended before it could be killed"
        time.sleep(0.5)  # now well inside a later episode
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    # the kill may land inside a save: the guarantee is every finished episode loadable as it is or after
    # `vtdata repair` (which settles that save; tests/test_faults.py kills at every step of one)
    repair(out)
    n = saved(out)
    assert 2 <= n < 30
    ds = _load(out)
    assert ds.num_episodes == n
    _ = ds[ds.num_frames - 1]  # last frame of the last finished episode decodes
    result = subprocess.run(
        _cli("record", "--episodes", "1", "--out", str(out), "--max-seconds", "1.0", "--resume"),
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert "libx264" not in result.stderr and "kb/s" not in result.stderr, result.stderr[-2000:]  # no codec stats
    ds = _load(out)
    assert ds.num_episodes == n + 1
    assert [i.index for i in VtDataset(out).episodes()] == list(range(n + 1))
    _ = ds[ds.num_frames - 1]


def test_ctrl_c_keeps_finished_episodes(tmp_path):
    out = tmp_path / "interrupted"
    proc = subprocess.Popen(
        _cli("record", "--episodes", "30", "--out", str(out), "--max-seconds", "1.0"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 240
    while time.time() < deadline and saved_now(out) < 1:
        time.sleep(0.2)
    assert proc.poll() is None, "recording ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr[-2000:]
    assert "finished episode(s) are saved" in stdout
    n = saved(out)
    assert 1 <= n < 30
    assert _load(out).num_episodes == n


def test_a_ctrl_c_the_interpreter_drops_still_stops_the_recording(tmp_path):
    """A KeyboardInterrupt raised inside a __del__ is printed and dropped by Python; the recording loop
    still stops at its next frame, keeping the finished episodes."""
    from vtdata.collect import stop

    class ClosesOnCollection:  # as LeRobot's writers do
        def __del__(self):
            signal.raise_signal(signal.SIGINT)

    with stop.catching():
        ClosesOnCollection()  # destroyed at once: the KeyboardInterrupt lands in __del__ and is dropped
        with pytest.raises(KeyboardInterrupt):
            stop.check()
    stop.check()  # outside catching(): nothing pending

    out = tmp_path / "stopped"
    calls = {"n": 0}
    original = stop.check

    def lose_one_on_the_40th_frame():  # the 2nd episode's 10th frame: a Ctrl-C lost there
        calls["n"] += 1
        if calls["n"] == 40:
            ClosesOnCollection()
        original()

    stop.check = lose_one_on_the_40th_frame
    try:
        with stop.catching(), pytest.raises(KeyboardInterrupt):
            record(RecordConfig(task="push", episodes=4, out=out, max_seconds=1.0), progress=False)
    finally:
        stop.check = original
    assert saved(out) == 1 and _load(out).num_episodes == 1


def test_recorded_imprint_strength_follows_the_recorded_normal_force(tmp_path):
    """Decoded tactile video, background-subtracted, rises and falls with observation.tactile_force
    (strength: the pixels that differ from the background by more than the noise and the codec do)."""
    out = tmp_path / "full"
    record(RecordConfig(task="push", episodes=1, out=out, seed=0, failure_rate=0.0), progress=False)
    ds = _load(out)
    k = 2  # middle finger
    background = VtDataset(out).background("middle").astype(float)
    strength, normal = [], []
    for i in range(ds.num_frames):
        item = ds[i]
        image = item[schema.tactile_key("middle")].numpy().transpose(1, 2, 0) * 255.0
        strength.append(float((np.abs(image - background).max(axis=-1) > 12).sum()))
        normal.append(float(item[schema.FORCE_KEY][3 * k]))
    strength, normal = np.array(strength), np.array(normal)
    touching = normal > 0.3
    assert touching.sum() > 10 and (~touching).sum() > 10
    assert np.corrcoef(normal, strength)[0, 1] > 0.5
    assert strength[touching].mean() > 20 and strength[touching].mean() > 5 * strength[~touching].mean()


def test_tactile_size_and_rate_options(tmp_path, capsys):
    out = tmp_path / "small"
    argv = ["record", "--out", str(out), "--episodes", "1", "--max-seconds", "0.3", "--tactile-size", "60x80"]
    assert cli_main([*argv, "--tactile-rate", "60"]) == 0
    assert _load(out)[0][schema.tactile_key("ring")].shape == (3, 60, 80)
    assert cli_main(["record", "--out", str(tmp_path / "x"), "--tactile-size", "big"]) == 2
    assert "HEIGHTxWIDTH" in capsys.readouterr().err
    assert cli_main(["record", "--out", str(tmp_path / "y"), "--tactile-rate", "200"]) == 2
    assert "tactile_rate must be in [30, 60] Hz" in capsys.readouterr().err


def test_videos_use_the_requested_codec(dataset, tmp_path):
    info = json.loads((dataset / "meta/info.json").read_text())
    for key in (schema.SCENE_KEY, schema.tactile_key("index")):
        assert info["features"][key]["info"]["video.codec"] == "h264"
    out = tmp_path / "av1"
    record(RecordConfig(episodes=1, out=out, max_seconds=0.2, codec="libsvtav1"), progress=False)
    info = json.loads((out / "meta/info.json").read_text())
    assert info["features"][schema.SCENE_KEY]["info"]["video.codec"] == "av1"


def test_tactile_streams_are_encoded_finer_than_the_scene(dataset):
    from vtdata.dataset.codecs import tactile_crf

    videos = sorted((dataset / "videos").rglob("*.mp4"))
    settings = {p.parent.parent.name: p.read_bytes() for p in videos}  # x264 writes its options into the stream
    assert b"crf=23.0" in settings[schema.SCENE_KEY]
    for finger in ("thumb", "index", "middle", "ring"):
        assert f"crf={tactile_crf('h264')}.0".encode() in settings[schema.tactile_key(finger)]
