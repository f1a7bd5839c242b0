"""Stage times kept in one file by several processes at once (studies of other options in one folder)."""

import json
import multiprocessing as mp

import pytest

from vtdata.eval.stage_times import StageClock, StageTimes, union_length


def _add_many(path: str, stage: str, n: int, offset: float) -> None:
    times = StageTimes(path)
    for k in range(n):  # n disjoint spans of 1 s
        times.span(stage, offset + 2.0 * k, offset + 2.0 * k + 1.0)


def _clock(path: str, stage: str, seconds: float) -> None:
    import time

    with StageClock(StageTimes(path), stage, every=0.2) as clock:
        time.sleep(seconds)
        clock.did = True


def test_processes_adding_at_once_lose_no_seconds_and_leave_no_temporary_files(tmp_path):
    path = tmp_path / "stages.json"
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_add_many, args=(str(path), f"plan-{i % 2}", 40, 1000.0 * i)) for i in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    assert StageTimes(path).read() == {"plan-0": 80.0, "plan-1": 80.0}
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


def test_union_length_counts_overlaps_once():
    assert union_length([]) == 0.0
    assert union_length([[0.0, 2.0], [1.0, 3.0], [5.0, 6.0]]) == 4.0
    assert union_length([[0.0, 10.0], [2.0, 3.0]]) == 10.0


def test_one_stage_run_by_two_processes_at_once_counts_its_wall_time_once(tmp_path):
    """The held-out stage's planners split over two commands at once: its time is the wall time, not the sum."""
    import time

    path = tmp_path / "stages.json"
    ctx = mp.get_context("spawn")
    t0 = time.time()
    procs = [ctx.Process(target=_clock, args=(str(path), "held_out", 1.5)) for _ in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    wall = time.time() - t0
    assert [p.exitcode for p in procs] == [0, 0]
    spans = json.loads(path.read_text())["held_out"]["spans"]
    assert len(spans) == 2 and all(end - start >= 1.5 for start, end, _ in spans)
    assert 1.5 <= StageTimes(path).read()["held_out"] <= wall < 3.0


def test_a_stage_resumed_later_adds_its_new_span_to_the_old_time_and_old_files_still_read(tmp_path):
    path = tmp_path / "stages.json"
    path.write_text(json.dumps({"record": 251.0, "train": 10.0}))  # a file from before spans
    times = StageTimes(path)
    assert times.read() == {"record": 251.0, "train": 10.0}
    times.span("train", 100.0, 104.0)
    times.span("train", 100.0, 105.0)  # the same run, later: extended, not added
    times.span("train", 200.0, 202.0)  # resumed
    assert times.read() == {"record": 251.0, "train": 17.0}
