"""``vtdata record --workers N``: the same dataset as one process, merged by LeRobot's aggregation,
and nothing lost or doubled when a parallel recording is interrupted."""

from __future__ import annotations

import queue
import shutil
from pathlib import Path

import numpy as np
import pytest

from teleop.env import EnvConfig, SimEnv
from vtdata.collect.merge import (
    _boundaries,
    _check_merged,
    fix_episode_file_indices,
    pending,
    settle_merge,
    shards_root,
    stage_episode_metadata,
)
from vtdata.collect.parallel import JobSplit, _worker, worker_cores
from vtdata.collect.record import RecordConfig, plan_jobs, record, recording_spec, worker_count
from vtdata.dataset import schema
from vtdata.dataset.check import check_dataset
from vtdata.dataset.reader import VtDataset, raw_log_path
from vtdata.dataset.recorder import Recorder
from vtdata.errors import VtdataError


def _config(out: Path, workers: int, **kw) -> RecordConfig:
    base = {"task": "push", "episodes": 3, "out": out, "max_seconds": 1.0, "failure_rate": 0.34, "raw_log": True}
    return RecordConfig(**{**base, **kw}, workers=workers)


@pytest.fixture(scope="module")
def pair(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("parallel")
    record(_config(root / "one", 1), progress=False)
    record(_config(root / "two", 2), progress=False)
    return root / "one", root / "two"


def test_two_workers_record_the_same_episodes_frame_for_frame(pair):
    one, two = (VtDataset(p) for p in pair)
    assert one.episodes() == two.episodes()  # seed, mode, outcome, length, index: same order
    assert len({r.mode for r in one.episodes()}) == 2  # a failure among them
    keys = [k for k, f in one.features.items() if f["dtype"] != "video"]
    a, b = one.read_columns(keys), two.read_columns(keys)
    for key in keys:
        assert np.array_equal(np.stack(list(a[key])), np.stack(list(b[key]))), key
    cameras = [schema.SCENE_KEY, schema.tactile_key("index")]
    for e in range(one.total_episodes):
        va, vb = one.episode(e, cameras).videos, two.episode(e, cameras).videos
        for key in cameras:
            assert np.array_equal(va[key], vb[key]), (e, key)
        assert raw_log_path(two.root, e).read_bytes() == raw_log_path(one.root, e).read_bytes()
    assert check_dataset(two.root) == [] and not pending(two.root)

    def files(root: Path) -> list[str]:  # one data and one video file per episode and stream, as one process writes
        return sorted(
            str(p.relative_to(root)) for d in ("data", "videos") for p in (root / d).rglob("*") if p.is_file()
        )

    assert files(two.root) == files(one.root) and len(files(one.root)) == one.total_episodes * (1 + len(one.video_keys))
    assert fix_episode_file_indices(two.root) == 0  # LeRobot's aggregation mis-numbers them; fixed after


def test_an_interrupted_parallel_recording_is_merged_by_resume_without_a_duplicate(pair, tmp_path):
    out = tmp_path / "resumed"
    shutil.copytree(pair[1], out)
    # what a killed `--workers` run leaves: a shard holding a finished episode, never merged
    config = _config(out, 1, episodes=1)
    env = SimEnv("push", EnvConfig())
    with Recorder(out, recording_spec(env, "h264"), exist="resume") as recorder:
        jobs = plan_jobs(config, recorder)
    env.close()
    events: queue.Queue = queue.Queue()
    inbox: queue.Queue = queue.Queue()
    inbox.put(jobs)
    _worker(str(shards_root(out) / "shard-000"), inbox, config, EnvConfig(), events)  # type: ignore[arg-type]
    assert [events.get_nowait()[0] for _ in range(3)] == ["ready", "saved", "done"] and pending(out)
    with pytest.raises(VtdataError, match="--resume to merge them"):
        record(_config(out, 2, episodes=1), progress=False)
    record(_config(out, 2, episodes=2, exist="resume"), progress=False)
    seeds = [r.seed for r in VtDataset(out).episodes()]
    assert len(seeds) == 3 + 1 + 2 and len(set(seeds)) == len(seeds)
    assert check_dataset(out) == [] and not pending(out)
    assert all(raw_log_path(out, e).is_file() for e in range(len(seeds)))


def test_the_merge_check_finds_a_wrong_span_misplaced_rows_and_a_missing_video(pair, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    assert _boundaries(2, [3, 1]) == [2, 4, 5] and _boundaries(0, [1]) == [0]
    all_three = range(3)
    assert _check_merged(pair[1], 3, all_three, [0, 2]) == []

    def broken(name: str, column: str, episode: int, delta: float) -> Path:
        root = tmp_path / name
        shutil.copytree(pair[1], root)
        path = next((root / "meta" / "episodes").rglob("*.parquet"))
        table = pq.read_table(path)
        values = table.column(column).to_pylist()
        values[episode] += delta
        i = table.column_names.index(column)
        table = table.set_column(i, table.schema.field(column), pa.array(values, type=table.schema.field(column).type))
        pq.write_table(table, path)
        return root

    scene = f"videos/{schema.SCENE_KEY}"
    problems = _check_merged(broken("span", f"{scene}/to_timestamp", 1, 0.5), 3, all_three, [])
    assert len(problems) == 1 and problems[0].startswith(f"episode 1: {schema.SCENE_KEY} spans")
    problems = _check_merged(broken("rows", "dataset_from_index", 2, 1), 3, all_three, [])
    assert len(problems) == 1 and problems[0].startswith("episode 2: rows")
    root = tmp_path / "missing"
    shutil.copytree(pair[1], root)
    video = sorted((root / "videos" / schema.tactile_key("index")).rglob("*.mp4"))[1]
    video.unlink()
    assert _check_merged(root, 3, all_three, [])[0].startswith("it does not load")  # LeRobot's load notices


def test_a_source_is_staged_with_its_episodes_metadata_in_one_file_and_left_as_it_was(pair, tmp_path):
    from lerobot.datasets.io_utils import load_episodes

    one = pair[0]  # one process: a metadata file per episode
    files = sorted((one / "meta" / "episodes").rglob("*.parquet"))
    before = [p.read_bytes() for p in files]
    assert len(files) == 3
    staged = stage_episode_metadata(one, tmp_path / "staged")
    assert [p.relative_to(staged) for p in (staged / "meta" / "episodes").rglob("*.parquet")] == [
        Path("meta/episodes/chunk-000/file-000.parquet")
    ]
    assert [p.read_bytes() for p in sorted((one / "meta" / "episodes").rglob("*.parquet"))] == before
    a, b = load_episodes(one).to_pandas(), load_episodes(staged).to_pandas()
    assert list(b["meta/episodes/file_index"]) == [0, 0, 0]
    index = ["meta/episodes/chunk_index", "meta/episodes/file_index"]
    assert a.drop(columns=index).equals(b.drop(columns=index))
    video = next((one / "videos").rglob("*.mp4"))
    assert (staged / video.relative_to(one)).stat().st_ino == video.stat().st_ino  # linked, not copied
    assert stage_episode_metadata(pair[1], tmp_path / "again") == pair[1]  # merged: one file already


def test_an_output_refused_while_the_workers_start_leaves_it_as_it_was(pair, tmp_path):
    from vtdata.errors import SchemaMismatch

    out = tmp_path / "other_task"
    shutil.copytree(pair[1], out)
    before = VtDataset(out).episodes()
    # the workers are started before the output is opened; press_button's features are not push's
    with pytest.raises(SchemaMismatch):
        record(_config(out, 2, task="press_button", episodes=2, exist="resume"), progress=False)
    assert VtDataset(out).episodes() == before and check_dataset(out) == [] and not pending(out)


def test_a_merge_killed_between_its_steps_is_completed_or_undone(tmp_path):
    out = tmp_path / "ds"

    def folders(*names: str) -> None:
        for name in names:
            path = out.with_name(out.name + name) if name else out
            path.mkdir()
            (path / "which").write_text(name or "out")

    folders(".old", ".merging", ".shards")  # killed between OUT -> OUT.old and OUT.merging -> OUT
    settle_merge(out)
    assert (out / "which").read_text() == ".merging" and not pending(out)
    for p in tmp_path.iterdir():
        shutil.rmtree(p)
    folders("", ".old", ".shards")  # swapped, the shards not deleted yet
    settle_merge(out)
    assert (out / "which").read_text() == "out" and not pending(out)
    for p in tmp_path.iterdir():
        shutil.rmtree(p)
    folders("", ".merging", ".shards")  # never swapped: the shards keep their episodes
    settle_merge(out)
    assert (out / "which").read_text() == "out" and shards_root(out).is_dir() and pending(out)


def test_the_parent_records_from_the_front_until_the_workers_are_ready_then_the_rest_is_split_in_order():
    jobs = [(slot, "success") for slot in range(10)]
    inboxes: list[queue.Queue] = [queue.Queue(), queue.Queue()]
    split = JobSplit(jobs, inboxes)
    parent = split.parent_jobs()
    first = [next(parent) for _ in range(3)]  # the workers are starting up
    split.hand_out()  # both ready: the 7 jobs the parent has not started, in 3 chunks
    split.hand_out()  # once only
    mine = first + list(parent)
    theirs = [inbox.get_nowait() for inbox in inboxes]
    assert mine + theirs[0] + theirs[1] == jobs  # every job once, in order: OUT's, then shard 1's, shard 2's
    assert [len(mine) - 3, *map(len, theirs)] == [2, 2, 3] and all(i.empty() for i in inboxes)
    # workers slower than the whole run: the parent leaves one job each, so every shard is merged
    split = JobSplit(jobs[:4], inboxes)
    assert list(split.parent_jobs()) == jobs[:2]
    split.hand_out()
    assert [inbox.get_nowait() for inbox in inboxes] == [[jobs[2]], [jobs[3]]]
    # a worker failed before the hand-out: the others get nothing, the parent stops after its episode
    split = JobSplit(jobs, inboxes)
    parent = split.parent_jobs()
    assert next(parent) == jobs[0]
    split.cancel()
    assert list(parent) == [] and [inbox.get_nowait() for inbox in inboxes] == [None, None]
    assert JobSplit(jobs, []).parent_jobs().__next__() == jobs[0]  # no workers: all the parent's
    assert list(JobSplit(jobs, []).parent_jobs()) == jobs


def test_workers_are_pinned_one_per_core_only_when_there_are_enough_cores():
    import os

    cores = sorted(os.sched_getaffinity(0))
    assert worker_cores(len(cores)) == cores and worker_cores(1) == cores[:1]
    assert worker_cores(len(cores) + 1) == [None] * (len(cores) + 1)


def test_worker_counts_are_checked():
    assert worker_count("auto") >= 1 and worker_count("3") == 3
    with pytest.raises(VtdataError, match="--workers must be >= 1 or auto"):
        RecordConfig(workers=0)
    with pytest.raises(VtdataError, match="--view shows one simulation"):
        RecordConfig(workers=2, view=True)


@pytest.fixture()
def ray_cluster(tmp_path, monkeypatch):
    """A real local Ray cluster on 127.0.0.1: a head and one more worker node, each one CPU, with token
    authentication (a token made for the test); its tasks see FAIL_ONCE, so the first batch fails once
    after saving an episode."""
    import os
    import secrets
    import socket
    import subprocess
    import sys

    import ray  # the `ray` extra, installed by scripts/setup.sh

    from vtdata.collect.distributed import FAIL_ONCE

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    marker = tmp_path / "failed-once"
    auth = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(16)}
    for key, value in auth.items():
        monkeypatch.setenv(key, value)  # the driver (this process) uses the same token
    env = {**os.environ, **auth, FAIL_ONCE: str(marker), "RAY_USAGE_STATS_ENABLED": "0"}
    cli = str(Path(sys.executable).with_name("ray"))
    common = ["--num-cpus", "1", "--disable-usage-stats"]
    head = subprocess.run([cli, "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port),
                           "--include-dashboard", "false", *common], env=env, capture_output=True, text=True)  # fmt: skip
    assert head.returncode == 0, head.stderr[-2000:]
    try:
        subprocess.run([cli, "start", "--address", f"127.0.0.1:{port}", "--node-ip-address", "127.0.0.1", *common],
                       env=env, check=True, capture_output=True)  # fmt: skip
        yield f"127.0.0.1:{port}", marker
    finally:
        ray.shutdown()
        subprocess.run([cli, "stop", "--force"], env=env, capture_output=True)


def test_ray_tasks_record_the_same_episodes_and_a_failed_task_is_retried(pair, ray_cluster, tmp_path):
    import ray

    address, marker = ray_cluster
    out = tmp_path / "on_ray"
    record(_config(out, 1, ray=address, ray_batch=2), progress=False)
    assert marker.is_file()  # a task failed once (after saving an episode) and its retry finished the shard
    assert len(ray.nodes()) == 2
    one, cluster = VtDataset(pair[0]), VtDataset(out)
    assert cluster.episodes() == one.episodes()
    keys = [k for k, f in one.features.items() if f["dtype"] != "video"]
    a, b = one.read_columns(keys), cluster.read_columns(keys)
    for key in keys:
        assert np.array_equal(np.stack(list(a[key])), np.stack(list(b[key]))), key
    for e in range(one.total_episodes):
        assert np.array_equal(one.episode(e, [schema.SCENE_KEY]).videos[schema.SCENE_KEY],
                              cluster.episode(e, [schema.SCENE_KEY]).videos[schema.SCENE_KEY])  # fmt: skip
    assert check_dataset(out) == [] and not pending(out)


def test_ray_without_ray_installed_or_with_workers_is_one_clear_error(monkeypatch, tmp_path):
    import builtins

    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(VtdataError, match=r"pip install 'vtdata\[ray\]'"):
        record(_config(tmp_path / "x", 1, ray="local"), progress=False)
    with pytest.raises(VtdataError, match="give one of them"):
        RecordConfig(workers=2, ray="auto")
