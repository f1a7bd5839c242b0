"""Rerun views: an .rrd saved for a generated episode holds every stream, one row per frame."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rrc

from vtdata.cli import main as cli_main
from vtdata.collect.record import RecordConfig, record

FINGERS = ("thumb", "index", "middle", "ring")


def _rows_per_entity(path: Path, timeline: str = "frame_index") -> Counter:
    rows: Counter = Counter()
    for chunk in rrc.RrdReader(path).store().stream():
        if timeline in chunk.timeline_names:
            rows[chunk.entity_path] += chunk.num_rows
    return rows


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("viz") / "ds"
    record(RecordConfig(task="push", episodes=1, out=out, failure_rate=0.0, max_seconds=0.5), progress=False)
    return out


def test_saved_episode_has_every_stream_with_one_row_per_frame(small_dataset, tmp_path):
    rrd = tmp_path / "ep.rrd"
    assert cli_main(["view", str(small_dataset), "--episode", "0", "--save", str(rrd)]) == 0
    rows = _rows_per_entity(rrd)
    n = 15  # 0.5 s at 30 fps
    expected = ["/scene", "/world/wrist", "/world/wrist_trajectory", "/world/objects/fruit", "/world/fingertip_forces"]
    expected += [f"/tactile/{f}/image" for f in FINGERS] + [f"/tactile/{f}/contact" for f in FINGERS]
    expected += [f"/plots/normal_force/{f}" for f in FINGERS] + ["/plots/state/hand", "/plots/state/success"]
    expected += [f"/plots/action/{a}" for a in ("dx", "dy", "dz", "dqw", "dqx", "dqy", "dqz", "hand")]
    for entity in expected:
        assert rows[entity] == n, (entity, rows[entity])
    assert rows["/log"] == 1
    assert _rows_per_entity(rrd, "timestamp")["/scene"] == n


def test_view_errors_are_clear(small_dataset, tmp_path, capsys):
    assert cli_main(["view", str(small_dataset), "--episode", "3", "--save", str(tmp_path / "x.rrd")]) == 2
    assert "valid episodes are 0..0" in capsys.readouterr().err
    assert cli_main(["view", str(small_dataset), "--save", str(tmp_path / "x.mp4")]) == 2
    assert "must name a .rrd file" in capsys.readouterr().err


def test_record_live_view_writes_the_same_layout(tmp_path):
    rrd = tmp_path / "live.rrd"
    out = tmp_path / "live_ds"
    record(
        RecordConfig(task="push", episodes=1, out=out, failure_rate=0.0, max_seconds=0.3), progress=False, view_sink=rrd
    )
    rows = _rows_per_entity(rrd)
    assert rows["/scene"] == 9 and rows["/tactile/index/image"] == 9 and rows["/world/wrist_trajectory"] == 9


def test_rollout_beside_ground_truth(tmp_path):
    import rerun as rr

    from viz.blueprint import rollouts_blueprint
    from viz.rollout import log_rollout

    rec = rr.RecordingStream("vtdata-test", recording_id="rollout")
    path = tmp_path / "rollout.rrd"
    rec.save(path, default_blueprint=rollouts_blueprint(["vt"]))
    real = np.zeros((6, 16, 16, 3), np.uint8)
    log_rollout(real + 10, real, fps=6.0, start_index=3, entity="rollout/vt", recording=rec)
    rec.flush()
    rec.disconnect()
    rows = _rows_per_entity(path)
    assert rows["/rollout/vt/real"] == rows["/rollout/vt/predicted"] == rows["/rollout/vt/error"] == 6
    with pytest.raises(ValueError, match="must both be"):
        log_rollout(real[:3], real, fps=6.0, recording=rec)


def test_everything_but_viz_imports_without_rerun():
    code = (
        "import sys; sys.modules['rerun'] = None\n"
        "import teleop, teleop.env, teleop.demos, vtdata.cli, vtdata.collect.record, vtdata.dataset.recorder\n"
        "import vtdata.view, vtdata.dataset.reader\n"
        "print('ok')"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0 and "ok" in result.stdout, result.stderr


@pytest.mark.slow
def test_lerobot_dataset_viz_opens_our_dataset(small_dataset, tmp_path):
    exe = Path(sys.executable).with_name("lerobot-dataset-viz")
    result = subprocess.run(
        [
            str(exe),
            "--repo-id",
            f"vtdata/{small_dataset.name}",
            "--root",
            str(small_dataset),
            "--episode-index",
            "0",
            "--save",
            "1",
            "--output-dir",
            str(tmp_path),
            "--num-workers",
            "0",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    (rrd,) = tmp_path.glob("*.rrd")
    rows: Counter = Counter()
    for chunk in rrc.RrdReader(rrd).store().stream():
        rows[chunk.entity_path] += chunk.num_rows
    assert rows["/observation.images.scene"] == 15
    assert all(rows[f"/observation.images.tactile_{f}"] == 15 for f in FINGERS)
    assert rows["/action"] == 15 and rows["/state"] == 15
