"""Nothing lost, nothing clobbered: kills and full disks at every file-system step of an episode save, two
writers on one folder, and a stale lock."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vtdata.cli import main as cli_main

TESTS = Path(__file__).resolve().parent
CHILD = """
import sys
sys.path.insert(0, {tests!r})
import faultinject
faultinject.install(at=int(sys.argv[2]), mode=sys.argv[3])
from test_faults import save_synthetic
save_synthetic(sys.argv[1], seed=int(sys.argv[4]))
print("steps", faultinject.STATE["count"])
"""


def synthetic_spec():
    from teleop.env_config import EnvConfig
    from vtdata.dataset import RecordingInfo, RecordingSpec, schema

    features = schema.build_features((32, 48), (24, 32), ["box.x"])
    backgrounds = {f: np.full((24, 32, 3), 100, np.uint8) for f in schema.FINGERS}
    info = RecordingInfo("push", "push it", ("box",), schema.FINGERS, env=EnvConfig())
    return RecordingSpec(info, features, backgrounds)


def save_synthetic(root, seed: int, frames: int = 12) -> None:
    """One synthetic episode appended to ``root`` (created when absent) through the Recorder."""
    from vtdata.dataset import schema
    from vtdata.dataset.recorder import Recorder

    rng = np.random.default_rng(seed)
    root = Path(root)
    with Recorder(root, synthetic_spec(), exist="resume" if root.exists() else "error") as rec:
        for _ in range(frames):
            frame = schema.build_frame(
                scene=rng.integers(0, 255, (32, 48, 3), dtype=np.uint8),
                tactile={f: rng.integers(0, 255, (24, 32, 3), dtype=np.uint8) for f in schema.FINGERS},
                state=np.zeros(31), tactile_force=np.zeros(12), env_state=np.zeros(1), action=np.zeros(8),
                success=False, instruction="push it", phase="approach",
            )  # fmt: skip
            rec.add_frame(frame)
        rec.save_episode(seed=seed, mode="success", success=True)


def _child(root: Path, at: int, mode: str = "kill", seed: int = 2) -> subprocess.CompletedProcess:
    code = CHILD.format(tests=str(TESTS))
    return subprocess.run([sys.executable, "-c", code, str(root), str(at), mode, str(seed)], capture_output=True, text=True, timeout=300)  # fmt: skip


def _loads(root: Path) -> bool:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    try:
        ds = LeRobotDataset("vtdata/x", root=root, video_backend="pyav")
        _ = ds[ds.num_frames - 1]
        return True
    except Exception:
        return False


@pytest.fixture(scope="module")
def forks():
    """Children forked from one server that imported everything once (a sweep is ~60 saves)."""
    from forkserver import ForkServer

    with ForkServer(TESTS) as server:
        yield server


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("faults") / "base"
    save_synthetic(root, seed=1)
    return root


def _check_after(root: Path, capsys) -> int:
    """Loadable as is, or after `vtdata repair`; 1 or 2 whole episodes; resumable. Returns the episodes."""
    from vtdata.dataset import VtDataset
    from vtdata.dataset.check import check_dataset

    if not _loads(root):
        assert cli_main(["repair", str(root)]) == 0, capsys.readouterr()
        assert _loads(root)
    n = VtDataset(root).total_episodes
    assert n in (1, 2)
    assert check_dataset(root) == []
    assert [r.seed for r in VtDataset(root).episodes()] == [1, 2][:n]  # never a duplicate or misaligned one
    save_synthetic(root, seed=3)  # and recording goes on
    assert [r.seed for r in VtDataset(root).episodes()] == [*[1, 2][:n], 3] and check_dataset(root) == []
    return n


@pytest.mark.slow
def test_a_kill_at_every_step_of_a_save_loses_no_finished_episode(base, forks, tmp_path, capsys):
    dry = tmp_path / "dry"
    shutil.copytree(base, dry)
    result = _child(dry, 0)  # a plain child process counts the steps ...
    assert result.returncode == 0, result.stderr[-2000:]
    steps = int(result.stdout.split("steps")[-1])
    assert steps > 10
    shutil.rmtree(dry)
    shutil.copytree(base, dry)
    forked = forks.run(dry, 0)  # ... and a forked one sees the same steps
    assert forked.returncode == 0 and int(forked.stdout.split("steps")[-1]) == steps, forked.stderr[-2000:]
    outcomes = []
    for at in range(1, steps + 1):
        root = tmp_path / f"kill{at}"
        shutil.copytree(base, root)
        result = forks.run(root, at)
        assert result.returncode == 137, (at, result.stderr[-2000:])
        outcomes.append(_check_after(root, capsys))
        shutil.rmtree(root)
    assert outcomes[0] == 1 and set(outcomes) <= {1, 2}  # killed early: before the episode; late: with it


@pytest.mark.slow
def test_a_full_disk_at_any_step_leaves_the_dataset_as_it_was(base, forks, tmp_path):
    from vtdata.dataset import VtDataset
    from vtdata.dataset.check import check_dataset

    dry = tmp_path / "dry"
    shutil.copytree(base, dry)
    steps = int(forks.run(dry, 0, mode="enospc").stdout.split("steps")[-1])  # the steps that take space
    assert steps > 5
    for at in range(1, steps + 1):
        root = tmp_path / f"full{at}"
        shutil.copytree(base, root)
        result = forks.run(root, at, mode="enospc")
        assert result.returncode == 1 and "no space left" in result.stderr, (at, result.stderr[-1500:])
        assert VtDataset(root).total_episodes == 1 and check_dataset(root) == []  # as before the episode
        assert not (root / ".vtdata-journal").exists() and not list(root.glob("tmp*"))
        save_synthetic(root, seed=2)
        assert VtDataset(root).total_episodes == 2


def test_a_second_writer_is_refused_naming_the_first_and_a_dead_ones_lock_is_taken_over(tmp_path):
    from vtdata.dataset.lock import FolderLock, FolderLocked

    folder = tmp_path / "ds"
    first = FolderLock(folder)
    with pytest.raises(FolderLocked, match=rf"being written by process {__import__('os').getpid()}"):
        FolderLock(folder)
    first.release()
    FolderLock(folder).release()  # free again
    # a writer killed while holding the lock: the kernel dropped it, the next one just takes it
    code = f"import os\nfrom vtdata.dataset.lock import FolderLock\nlock = FolderLock({str(folder)!r})\nos._exit(137)"
    child = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=TESTS.parent)
    assert child.returncode == 137
    FolderLock(folder).release()


def test_two_recordings_into_one_folder_the_second_is_refused(base, tmp_path):
    from vtdata.dataset.lock import FolderLock, FolderLocked

    root = tmp_path / "shared"
    shutil.copytree(base, root)
    holder = FolderLock(root)  # a first writer, mid-recording
    try:
        with pytest.raises(FolderLocked):
            save_synthetic(root, seed=5)
    finally:
        holder.release()
    save_synthetic(root, seed=5)


def test_a_run_folder_being_trained_is_refused_to_a_second_trainer(tmp_path, capsys):
    from vtdata.dataset.lock import FolderLock

    run = tmp_path / "run"
    holder = FolderLock(run)  # a first train-wm, mid-training
    try:
        argv = ["train-wm", "--dataset", str(tmp_path / "nothing"), "--out", str(run), "--steps", "1"]
        assert cli_main(argv) == 2
        err = capsys.readouterr().err
        assert f"being written by process {__import__('os').getpid()}" in err and len(err.strip().splitlines()) == 1
    finally:
        holder.release()
    assert not run.exists()  # nothing was written into it
