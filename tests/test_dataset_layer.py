"""The dataset layer: a vtdata dataset stays a complete vtdata dataset through LeRobot's own editing tools,
datasets of the earlier layout still read everywhere, and only the dataset modules know the layout."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from teleop.config import to_dict
from vtdata.cli import main as cli_main
from vtdata.collect.record import RecordConfig, episode_seed, record
from vtdata.dataset import VtDataset, schema
from vtdata.errors import MetadataMissing, SchemaMismatch, VtdataError

ROOT = Path(__file__).resolve().parents[1]
EDIT = str(Path(sys.executable).with_name("lerobot-edit-dataset"))


def _record(out: Path, episodes: int, seed: int = 0, exist: str = "error", failure_rate: float = 0.5) -> None:
    cfg = RecordConfig(
        task="push", episodes=episodes, out=out, seed=seed, failure_rate=failure_rate, max_seconds=0.4, exist=exist
    )
    record(cfg, progress=False)


def _edit(*args: str) -> None:
    """The real ``lerobot-edit-dataset``, as a user runs it."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result = subprocess.run([EDIT, *args], capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]


def _info(root: Path, capsys) -> dict:
    capsys.readouterr()
    assert cli_main(["info", str(root), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("layer") / "push4"
    _record(out, 4)
    return out


def test_the_recording_spec_lives_in_lerobots_own_metadata(recorded):
    info = json.loads((recorded / "meta/info.json").read_text())
    assert info["features"]["action"]["vtdata"]["recording"]["task"] == "push"
    assert "background_png" in info["features"][schema.tactile_key("ring")]["vtdata"]
    assert not (recorded / "meta/vtdata").exists()  # no sidecar for LeRobot's tools to drop
    ds = VtDataset(recorded)
    assert not ds.legacy and ds.fingers == list(schema.FINGERS)
    assert [r.seed for r in ds.episodes()] == [episode_seed(0, i) for i in range(4)]
    assert sorted(r.mode for r in ds.episodes()).count("success") == 2
    assert ds.env_config().tactile.width == 160 and ds.env_config(render_tactile=False).render_tactile is False


def test_delete_episodes_keeps_records_task_and_success_and_resume_appends_new_seeds(recorded, tmp_path, capsys):
    before = VtDataset(recorded).episodes()
    out = tmp_path / "deleted"
    _edit("--repo_id", "vtdata/push4", "--root", str(recorded), "--new_repo_id", "vtdata/deleted", "--new_root",
          str(out), "--operation.type", "delete_episodes", "--operation.episode_indices", "[1]")  # fmt: skip
    summary = _info(out, capsys)
    kept = [before[0], before[2], before[3]]
    assert summary["episodes"] == 3 and summary["task"] == "push"
    assert summary["contact"] == {"friction_cone": "pyramidal", "impratio": 10.0}  # kept through LeRobot's edit
    assert summary["modes"] == {m: sum(r.mode == m for r in kept) for m in {r.mode for r in kept}}
    assert summary["success_rate"] == pytest.approx(np.mean([r.success for r in kept]))
    assert [(r.seed, r.mode) for r in VtDataset(out).episodes()] == [(r.seed, r.mode) for r in kept]
    # resume: slot 3 is still recorded, so the new episode takes slot 4 (never a seed twice)
    _record(out, 1, exist="resume", failure_rate=0.0)
    records = VtDataset(out).episodes()
    assert len(records) == 4 and records[-1].seed == episode_seed(0, 4)
    assert len({r.seed for r in records}) == 4
    fresh = tmp_path / "fresh"  # the same slot and mode recorded from scratch is the same episode, frame for frame
    _record(fresh, 5, failure_rate=0.0)
    a, b = VtDataset(out).episode(3, videos=()), VtDataset(fresh).episode(4, videos=())
    np.testing.assert_array_equal(np.stack(a.columns[schema.STATE_KEY]), np.stack(b.columns[schema.STATE_KEY]))
    assert cli_main(["info", str(out), "--check"]) == 0


def test_a_changed_recording_configuration_is_refused_on_resume_naming_each_difference(recorded, tmp_path, capsys):
    out = tmp_path / "copy"
    shutil.copytree(recorded, out)
    argv = ["record", "--out", str(out), "--episodes", "1", "--max-seconds", "0.3", "--resume"]
    assert cli_main([*argv, "--tactile-rate", "60", "--codec", "libsvtav1"]) == 2
    err = capsys.readouterr().err
    assert "recording env.tactile_rate: 30.0 -> 60.0" in err and "recording codec: 'h264' -> 'libsvtav1'" in err
    assert cli_main([*argv, "--task", "wipe_cloth"]) == 2
    err = capsys.readouterr().err
    assert "observation.environment_state" in err and "recording task: 'push' -> 'wipe_cloth'" in err
    assert VtDataset(out).total_episodes == 4  # nothing appended


@pytest.mark.slow
def test_split_merge_and_remove_feature_keep_a_complete_vtdata_dataset(recorded, tmp_path, capsys):
    before = VtDataset(recorded).episodes()
    _edit("--repo_id", "vtdata/push4", "--root", str(recorded), "--new_root", str(tmp_path / "split"),
          "--operation.type", "split", "--operation.splits", '{"train": [0, 1, 2], "val": [3]}')  # fmt: skip
    train, val = VtDataset(tmp_path / "split/train"), VtDataset(tmp_path / "split/val")
    assert [r.seed for r in train.episodes()] == [r.seed for r in before[:3]]
    assert [(r.seed, r.mode, r.success) for r in val.episodes()] == [
        (before[3].seed, before[3].mode, before[3].success)
    ]
    assert np.array_equal(val.background("index"), VtDataset(recorded).background("index"))
    # two recordings of one schema merge into what behaves as one recording
    second = tmp_path / "second"
    _record(second, 2, seed=1)
    merged = tmp_path / "merged"
    _edit("--new_repo_id", "vtdata/merged", "--new_root", str(merged), "--operation.type", "merge",
          "--operation.repo_ids", "['vtdata/push4', 'vtdata/second']",
          "--operation.roots", f"['{recorded}', '{second}']")  # fmt: skip
    summary = _info(merged, capsys)
    assert summary["episodes"] == 6 and summary["task"] == "push"
    both = before + VtDataset(second).episodes()
    assert [r.seed for r in VtDataset(merged).episodes()] == [r.seed for r in both]
    assert sum(summary["modes"].values()) == 6
    _record(merged, 1, exist="resume")  # episode 6 from slot 6 of seed 0 (not taken)
    assert VtDataset(merged).episodes()[-1].seed == episode_seed(0, 6)
    assert cli_main(["train-encoder", str(merged), "--steps", "3", "--every", "10"]) == 0
    assert cli_main(["encode", str(merged)]) == 0
    assert cli_main(["view", str(merged), "--episode", "5", "--save", str(tmp_path / "m.rrd")]) == 0
    # a feature vtdata does not use is added by LeRobot's API and removed by its CLI: still a vtdata dataset
    from lerobot.datasets.dataset_tools import add_features
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("vtdata/push4", root=recorded, video_backend="pyav")
    rewards = np.zeros((VtDataset(recorded).total_frames, 1), np.float32)
    add_features(dataset, {"reward": (rewards, {"dtype": "float32", "shape": [1], "names": None})},
                 output_dir=tmp_path / "rewarded", repo_id="vtdata/rewarded")  # fmt: skip
    _edit("--repo_id", "vtdata/rewarded", "--root", str(tmp_path / "rewarded"), "--new_repo_id", "vtdata/plain",
          "--new_root", str(tmp_path / "plain"), "--operation.type", "remove_feature",
          "--operation.feature_names", "['reward']")  # fmt: skip
    plain = tmp_path / "plain"
    assert [r.seed for r in VtDataset(plain).episodes()] == [r.seed for r in before]
    _record(plain, 1, exist="resume")
    assert cli_main(["train-encoder", str(plain), "--steps", "3", "--every", "10"]) == 0
    assert cli_main(["encode", str(plain)]) == 0
    assert cli_main(["view", str(plain), "--episode", "4", "--save", str(tmp_path / "p.rrd")]) == 0
    # stats recomputed and videos re-encoded by LeRobot: the metadata is still there
    for op in ("recompute_stats", "reencode_videos"):
        _edit("--repo_id", "vtdata/push4", "--root", str(recorded), "--new_repo_id", f"vtdata/{op}",
              "--new_root", str(tmp_path / op), "--operation.type", op)  # fmt: skip
        assert [r.mode for r in VtDataset(tmp_path / op).episodes()] == [r.mode for r in before]
        assert VtDataset(tmp_path / op).backgrounds.keys() == set(schema.FINGERS)


def make_layout1(src: Path, dst: Path) -> Path:
    """``src`` as the previous release wrote it: the per-episode records, the recording description and the
    tactile backgrounds in a ``meta/vtdata/`` sidecar, nothing of vtdata's in the features."""
    from lerobot.datasets.dataset_tools import remove_feature
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = VtDataset(src)
    remove_feature(
        LeRobotDataset("vtdata/src", root=src, video_backend="pyav"),
        [*schema.EPISODE_KEYS, schema.PHASE_KEY],
        output_dir=dst,
    )
    info = json.loads((dst / "meta/info.json").read_text())
    for ft in info["features"].values():
        ft.pop("vtdata", None)
    (dst / "meta/info.json").write_text(json.dumps(info, indent=4))
    side = dst / "meta/vtdata"
    side.mkdir()
    rows = [{"episode_index": r.index, "seed": r.seed, "task": r.task, "mode": r.mode, "success": r.success, "length": r.length} for r in ds.episodes()]  # fmt: skip
    (side / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    import cv2

    for finger, image in ds.backgrounds.items():
        cv2.imwrite(str(side / f"tactile_background_{finger}.png"), image[..., ::-1])
    env = to_dict(ds.recording.env)
    recording = {
        "task": ds.task,
        "instruction": ds.instruction,
        "objects": list(ds.recording.objects),
        "fingers": list(ds.fingers),
        "tactile_backgrounds": {f: f"meta/vtdata/tactile_background_{f}.png" for f in ds.fingers},
        "env_config": env,
    }
    (side / "recording.json").write_text(json.dumps(recording, indent=2))
    return dst


@pytest.mark.slow
def test_datasets_of_the_previous_layout_still_load_everywhere_and_upgrade(recorded, tmp_path, capsys):
    old = make_layout1(recorded, tmp_path / "old")
    ds = VtDataset(old)
    assert ds.legacy and ds.task == "push" and ds.recording.codec == "h264"
    assert [(r.seed, r.mode, r.success, r.length) for r in ds.episodes()] == [
        (r.seed, r.mode, r.success, r.length) for r in VtDataset(recorded).episodes()
    ]
    assert np.array_equal(ds.background("thumb"), VtDataset(recorded).background("thumb"))
    assert _info(old, capsys)["layout"] == 1
    assert cli_main(["view", str(old), "--save", str(tmp_path / "o.rrd")]) == 0
    assert cli_main(["train-encoder", str(old), "--steps", "3", "--every", "10"]) == 0
    assert cli_main(["encode", str(old)]) == 0
    capsys.readouterr()
    assert cli_main(["record", "--out", str(old), "--episodes", "1", "--max-seconds", "0.3", "--resume"]) == 2
    assert "vtdata upgrade" in capsys.readouterr().err
    assert cli_main(["upgrade", str(old)]) == 0
    assert (tmp_path / "old.layout1").is_dir()
    new = VtDataset(old)
    assert not new.legacy and new.episodes() == ds.episodes()
    assert (old / "encoders/scene.pt").is_file()  # derived files come along
    _record(old, 1, exist="resume")
    assert VtDataset(old).total_episodes == 5
    # an old dataset edited by LeRobot lost its sidecar: one error saying how to restore it
    edited = tmp_path / "edited"
    _edit("--repo_id", "vtdata/o", "--root", str(tmp_path / "old.layout1"), "--new_repo_id", "vtdata/e",
          "--new_root", str(edited), "--operation.type", "delete_episodes", "--operation.episode_indices", "[0]")  # fmt: skip
    with pytest.raises(MetadataMissing, match="vtdata upgrade"):
        _ = VtDataset(edited).spec


def test_bad_dataset_folders_are_one_line_errors(tmp_path, capsys):
    (tmp_path / "broken/meta").mkdir(parents=True)
    (tmp_path / "broken/meta/info.json").write_text("{not json")
    for root, fragment in ((tmp_path / "none", "not a LeRobot dataset"), (tmp_path / "broken", "malformed")):
        capsys.readouterr()
        assert cli_main(["info", str(root)]) == 2
        err = capsys.readouterr().err
        assert fragment in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    with pytest.raises(VtdataError, match="not a LeRobot dataset"):
        VtDataset(tmp_path / "none")


def test_resume_compares_the_whole_spec(recorded):
    from vtdata.dataset.recorder import spec_problems

    spec = VtDataset(recorded).spec
    assert spec_problems(spec, spec) == []
    env = dataclasses.replace(spec.info.env, camera_width=256)
    other = dataclasses.replace(spec, info=dataclasses.replace(spec.info, env=env))
    assert spec_problems(spec, other) == ["recording env.camera_width: 320 -> 256"]
    with pytest.raises(SchemaMismatch, match="Unknown recording source"):
        dataclasses.replace(spec.info, source="dream")


def test_only_the_dataset_modules_spell_the_layout():
    pattern = re.compile(r"info\.json|tactile_background|observation\.images\.tactile_")
    offenders = []
    for package in ("vtdata", "vtwm", "viz"):
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel.startswith("vtdata/dataset/"):
                continue
            offenders += [
                f"{rel}:{n}" for n, line in enumerate(path.read_text().splitlines(), 1) if pattern.search(line)
            ]
    assert offenders == []


def test_convert_and_the_dataset_reader_do_not_load_the_simulator():
    code = (
        "import sys\n"
        "import vtdata.ingest.convert, vtdata.ingest.rig, vtdata.dataset.reader, vtdata.dataset.recorder\n"
        "print(sorted(m for m in ('mujoco', 'mink', 'teleop.env', 'teleop.tasks', 'vtdata.collect') if m in sys.modules))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
