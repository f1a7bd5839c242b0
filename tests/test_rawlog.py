"""Raw MCAP logs: every stream at its own rate while recording, readable after a crash, clear errors."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from teleop.env import EnvConfig
from vtdata.collect.record import RecordConfig, record
from vtdata.dataset import VtDataset, schema
from vtdata.dataset.reader import raw_log_path
from vtdata.ingest.rawlog import (
    TOPICS,
    RawLogError,
    RawLogWriter,
    decode_image,
    read_messages,
    stamp_seconds,
    tactile_topic,
)


def test_recording_with_raw_log_keeps_every_stream_at_its_rate(tmp_path):
    out = tmp_path / "push"
    cfg = RecordConfig(task="push", episodes=1, out=out, failure_rate=0.0, max_seconds=0.5, raw_log=True)
    record(cfg, EnvConfig(tactile_rate=60.0), progress=False)
    messages, stopped = read_messages(raw_log_path(out, 0))
    assert stopped is None
    counts = Counter(m.topic for m in messages)
    _ep = VtDataset(out).episode(0)
    table, videos = _ep.columns, _ep.videos
    n = len(table["frame_index"])
    assert counts[TOPICS["scene"]] == counts[TOPICS["joints"]] == counts[TOPICS["action"]] == n
    for finger in ("thumb", "index", "middle", "ring"):  # 60 Hz tactile: two samples per 30 Hz frame
        assert counts[tactile_topic(finger, "image")] == counts[tactile_topic(finger, "wrench")] == 2 * n - 1
    tactile_times = [m.time for m in messages if m.topic == tactile_topic("index", "image")]
    assert np.all(np.diff(tactile_times) > 0) and np.diff(tactile_times).max() == pytest.approx(1 / 60, abs=2e-3)
    # the same values as the dataset's frames, stamped as in the message's own header
    joints = np.array([m.data["position"] for m in messages if m.topic == TOPICS["joints"]])
    np.testing.assert_allclose(joints, np.asarray(table[schema.STATE_KEY])[:, 8:], atol=1e-6)
    actions = np.array([m.data["value"] for m in messages if m.topic == TOPICS["action"]])
    np.testing.assert_allclose(actions, np.asarray(table[schema.ACTION_KEY]), atol=1e-6)
    scene = [m for m in messages if m.topic == TOPICS["scene"]]
    assert scene[3].schema == "foxglove.CompressedImage" and stamp_seconds(scene[3].data["timestamp"]) == scene[3].time
    image = decode_image(scene[3].data)
    assert image.shape == videos[schema.SCENE_KEY][3].shape
    assert np.abs(image.astype(float) - videos[schema.SCENE_KEY][3]).mean() < 4  # lossless PNG vs the h264 video
    events = [m.data["message"] for m in messages if m.topic == TOPICS["events"]]
    assert events[0].startswith("start task=push") and events[-1].startswith("end success=")


def test_a_crashed_or_damaged_log_gives_back_its_readable_prefix(tmp_path):
    image = np.random.default_rng(0).integers(0, 255, (12, 16, 3), dtype=np.uint8)
    writer = RawLogWriter(tmp_path / "a.mcap", chunk_size=2048)
    for k in range(40):
        writer.image("/scene/image", k / 30, image, "scene")
    writer._file.flush()  # a crash: no summary, no footer
    messages, stopped = read_messages(tmp_path / "a.mcap")
    assert len(messages) > 30 and "a.mcap" in stopped and "/scene/image" in stopped
    np.testing.assert_array_equal(decode_image(messages[0].data), image)
    writer.close()
    full, stopped = read_messages(tmp_path / "a.mcap")
    assert len(full) == 40 and stopped is None
    data = (tmp_path / "a.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    part, stopped = read_messages(tmp_path / "cut.mcap")
    assert 0 < len(part) < 40 and [m.time for m in part] == [m.time for m in full[: len(part)]]
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(RawLogError, match=r"junk\.mcap.*after 0 messages"):
        read_messages(tmp_path / "junk.mcap")
    with pytest.raises(RawLogError, match="no raw log"):
        read_messages(tmp_path / "missing.mcap")


def test_converting_the_raw_logs_gives_the_directly_recorded_dataset(tmp_path, capsys):
    from vtdata.cli import main as cli_main

    direct = tmp_path / "direct"
    cfg = RecordConfig(task="push", episodes=2, out=direct, failure_rate=0.5, max_seconds=0.4, raw_log=True)
    record(cfg, EnvConfig(tactile_rate=60.0, proprio_rate=250.0), progress=False)
    logs = [str(raw_log_path(direct, e)) for e in range(2)]
    joints = [m for m in read_messages(logs[0])[0] if m.topic == TOPICS["joints"]]
    times = np.array([m.time for m in joints])
    assert np.all(np.diff(times) > 0) and np.median(np.diff(times)) == pytest.approx(1 / 250, abs=1e-3)  # 250 Hz
    converted = tmp_path / "converted"
    assert cli_main(["convert", *logs, "--out", str(converted)]) == 0
    for e in range(2):
        _ep = VtDataset(direct).episode(e)
        a_table, a_videos = _ep.columns, _ep.videos
        _ep = VtDataset(converted).episode(e)
        b_table, b_videos = _ep.columns, _ep.videos
        for key in (schema.STATE_KEY, schema.ACTION_KEY, schema.ENV_KEY, schema.FORCE_KEY, schema.SUCCESS_KEY):
            np.testing.assert_array_equal(np.asarray(b_table[key]), np.asarray(a_table[key]), err_msg=key)
        np.testing.assert_allclose(b_table["timestamp"], a_table["timestamp"], atol=1e-6)
        for key, frames in a_videos.items():  # the same images went into the same encoder
            np.testing.assert_array_equal(np.stack(b_videos[key]), np.stack(frames), err_msg=key)
    assert VtDataset(converted).episodes() == VtDataset(direct).episodes()  # seeds, modes, outcomes, lengths
    capsys.readouterr()
    assert cli_main(["convert", logs[0], "--out", str(converted)]) == 2  # exists: no silent overwrite
    assert "converted" in capsys.readouterr().err


def _rewrite(src, dst, keep=lambda m: True, topic_map=None):
    """Copy a raw log message by message (metadata included), dropping what ``keep`` refuses."""
    meta: dict = {}
    messages, _ = read_messages(src, meta)
    writer = RawLogWriter(dst)
    for name, values in meta.items():
        writer.metadata(name, values)
    for m in messages:
        if keep(m):
            writer.write((topic_map or {}).get(m.topic, m.topic), m.schema, m.time, m.data)
    writer.close()
    return dst


def test_convert_flags_gaps_and_names_what_is_wrong(tmp_path, capsys):
    from vtdata.cli import main as cli_main

    out = tmp_path / "direct"
    record(
        RecordConfig(task="push", episodes=1, out=out, max_seconds=0.5, raw_log=True, failure_rate=0.0), progress=False
    )
    log = raw_log_path(out, 0)
    # the index sensor drops out between 0.2 and 0.3 s: those frames are left out, not filled with old images
    gappy = _rewrite(
        log, tmp_path / "gap.mcap", keep=lambda m: not (m.topic.startswith("/tactile/index") and 0.2 < m.time < 0.3)
    )
    assert cli_main(["convert", str(gappy), "--out", str(tmp_path / "g")]) == 0
    text = capsys.readouterr().out
    assert "frames left out" in text and "image:index missed" in text
    _ep = VtDataset(tmp_path / "g").episode(0)
    table, _ = _ep.columns, _ep.videos
    assert 0 < len(table["frame_index"]) < 15
    # a missing topic, a scene image of another size, a file that is not an MCAP: one clear error each
    nowrench = _rewrite(log, tmp_path / "nw.mcap", keep=lambda m: m.topic != tactile_topic("ring", "wrench"))
    assert cli_main(["convert", str(nowrench), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "nw.mcap" in err and "/tactile/ring/wrench" in err and "Traceback" not in err
    small = np.zeros((8, 8, 3), np.uint8)
    from vtdata.dataset.spec import encode_png

    def shrink(m):
        if m.topic == TOPICS["scene"] and m.time > 0.1:
            m.data = {**m.data, "data": encode_png(small)}
        return True

    assert (
        cli_main(["convert", str(_rewrite(log, tmp_path / "small.mcap", keep=shrink)), "--out", str(tmp_path / "y")])
        == 2
    )
    assert "/scene/image at 0.1" in capsys.readouterr().err
    (tmp_path / "junk.mcap").write_bytes(b"\x00" * 64)
    assert cli_main(["convert", str(tmp_path / "junk.mcap"), "--out", str(tmp_path / "z")]) == 2
    assert "junk.mcap" in capsys.readouterr().err
    # a log cut short by a crash converts as far as it reaches
    data = log.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: int(len(data) * 0.6)])
    assert cli_main(["convert", str(tmp_path / "cut.mcap"), "--out", str(tmp_path / "c")]) == 0
    assert "converted up to where it stops" in capsys.readouterr().out
    _ep = VtDataset(tmp_path / "c").episode(0)
    table, _ = _ep.columns, _ep.videos
    assert 0 < len(table["frame_index"]) < 15


def test_view_opens_a_raw_log_directly(tmp_path):
    import rerun.chunk as rrc

    from vtdata.cli import main as cli_main

    out = tmp_path / "push"
    record(
        RecordConfig(task="push", episodes=1, out=out, max_seconds=0.3, raw_log=True, failure_rate=0.0), progress=False
    )
    rrd = tmp_path / "raw.rrd"
    assert cli_main(["view", str(raw_log_path(out, 0)), "--save", str(rrd)]) == 0
    rows: Counter = Counter()
    for chunk in rrc.RrdReader(rrd).store().stream():
        if "frame_index" in chunk.timeline_names:
            rows[chunk.entity_path] += chunk.num_rows
    assert rows["/scene"] == 9 and rows["/tactile/index/image"] == 9


def test_convert_keeps_a_window_of_tactile_samples(tmp_path):
    out = tmp_path / "push"
    cfg = RecordConfig(task="push", episodes=1, out=out, failure_rate=0.0, max_seconds=0.4, raw_log=True)
    record(cfg, EnvConfig(tactile_rate=60.0), progress=False)
    from vtdata.ingest.convert import ConvertConfig, convert

    log = raw_log_path(out, 0)
    convert(ConvertConfig([log], tmp_path / "w", tactile_window=2), progress=False)
    _ep = VtDataset(tmp_path / "w").episode(0)
    table, videos = _ep.columns, _ep.videos
    messages, _ = read_messages(log)
    samples = [m for m in messages if m.topic == tactile_topic("middle", "image")]  # 1 at reset, then 2 per frame
    n = len(table["frame_index"])
    assert n == 11  # the first frame has no earlier sample: left out
    for i, k in enumerate(range(1, n + 1)):
        now, before = decode_image(samples[2 * k].data), decode_image(samples[2 * k - 1].data)
        assert np.abs(videos[schema.tactile_key("middle")][i].astype(float) - now).mean() < 3
        assert np.abs(videos[schema.tactile_key("middle", 1)][i].astype(float) - before).mean() < 3


def test_proprio_sampling_does_not_change_the_simulation():
    from teleop.action import Action
    from teleop.env import SimEnv

    runs = []
    for rate in (0.0, 500.0):
        env = SimEnv("push", EnvConfig(proprio_rate=rate, render_camera=False, render_tactile=False))
        env.reset(3)
        frames = [env.step(Action(np.array([0.002, 0.0, -0.001]), np.array([1.0, 0, 0, 0]), 0.3)) for _ in range(5)]
        runs.append(frames)
        env.close()
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a.arm_q, b.arm_q)
        np.testing.assert_array_equal(a.hand_q, b.hand_q)
    assert runs[0][-1].proprio_samples == [] and len(runs[1][-1].proprio_samples) in (16, 17)  # every physics step
    last = runs[1][-1].proprio_samples[-1]
    assert last.time == pytest.approx(runs[1][-1].time) and np.array_equal(last.arm_q, runs[1][-1].arm_q)
