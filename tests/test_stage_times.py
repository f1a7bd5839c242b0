"""Stage times kept in one file by several processes at once (studies of other options in one folder)."""

import json
import multiprocessing as mp

import pytest

from vtdata.eval.stage_times import StageClock, StageTimes


def _add_many(path: str, stage: str, n: int) -> None:
    times = StageTimes(path)
    for _ in range(n):
        times.add(stage, 1.0)


def test_processes_adding_at_once_lose_no_seconds_and_leave_no_temporary_files(tmp_path):
    path = tmp_path / "stages.json"
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_add_many, args=(str(path), f"plan-{i % 2}", 40)) for i in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    assert json.loads(path.read_text()) == {"plan-0": 80.0, "plan-1": 80.0}
    assert sorted(f.name for f in tmp_path.iterdir()) == ["stages.json", "stages.json.lock"]


def test_a_clock_of_a_stage_that_did_nothing_counts_nothing_and_one_that_worked_counts_its_time(tmp_path):
    times = StageTimes(tmp_path / "stages.json")
    with StageClock(times, "record", every=10.0):
        pass
    assert times.read() == {}
    with StageClock(times, "train", every=10.0) as clock:
        clock.did = True
    assert set(times.read()) == {"train"} and times.read()["train"] >= 0.0
    with pytest.raises(ValueError, match="every must be > 0"):
        StageClock(times, "plan", every=0.0)
