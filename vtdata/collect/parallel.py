"""``vtdata record --workers N``: episodes simulated in N processes, merged into one LeRobot dataset.

The episodes to add are planned as in one process (slot and mode of each, :func:`plan_jobs`) and split
into N contiguous chunks. Worker *k* records its chunk into ``OUT.shards/shard-KKK``, a complete vtdata
dataset written through a :class:`~vtdata.dataset.recorder.Recorder` (so a kill costs at most the episode
being saved, as in one process). The workers start while the parent opens OUT and plans the episodes,
and get their chunks when both are done. When the workers are done, or stopped, the finished episodes of
the shards are merged after OUT's own (:mod:`vtdata.collect.merge`).
"""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing as mp
import os
import queue as queue_module
import shutil
import signal
import time
import traceback
from collections.abc import Callable
from pathlib import Path

from tqdm import tqdm

from teleop.env import EnvConfig, SimEnv
from vtdata.collect import stop
from vtdata.collect.merge import merge_shards, shards_root
from vtdata.collect.record import RecordConfig, plan_jobs, record_jobs, recording_spec
from vtdata.dataset.lock import FolderLock
from vtdata.dataset.reader import EpisodeRecord, VtDataset
from vtdata.dataset.recorder import Recorder
from vtdata.errors import VtdataError

logger = logging.getLogger(__name__)


def _seconds(values: list[float]) -> str:
    return ", ".join(f"{v:.1f}" for v in values) or "-"


def open_output(config: RecordConfig, env_config: EnvConfig) -> tuple[Recorder, int, list]:
    """The output of a spread recording: its Recorder (validates OUT against the spec on ``--resume``,
    repairs it, holds the lock), the episodes it had, and the ``(slot, mode)`` jobs still to record."""
    env = SimEnv(config.task, env_config)
    spec = recording_spec(env, config.codec)
    env.close()
    recorder = Recorder(config.out, spec, exist=config.exist)
    return recorder, recorder.num_episodes, plan_jobs(config, recorder)


def record_shard(
    shard: Path, jobs: list, config: RecordConfig, env_config: EnvConfig, exist: str = "error",
    saved: Callable[[EpisodeRecord], None] | None = None, before: Callable[[SimEnv, Recorder], list] | None = None,
) -> int:  # fmt: skip
    """Record ``jobs`` into the shard dataset ``shard`` (its own simulation and Recorder); ``before`` may
    record some of them first and returns the rest. Returns the episodes the shard holds."""
    env = SimEnv(config.task, env_config)
    try:
        spec = recording_spec(env, config.codec)
        with Recorder(Path(shard), spec, exist=exist) as recorder:
            rest = before(env, recorder) if before is not None else jobs
            record_jobs(env, recorder, spec, rest, config, saved)
            return recorder.num_episodes
    finally:
        env.close()


def _worker(
    shard: str, jobs: mp.Queue, config: RecordConfig, env_config: EnvConfig, events: mp.Queue,
    core: int | None = None,
) -> None:  # fmt: skip
    """One worker process: record into ``shard`` the jobs that ``jobs`` gives once the worker is ready
    (its start-up overlaps the parent's opening of the output; ``None``: record nothing), reporting each
    saved episode to ``events``; on ``core`` only, when given."""

    def ready(env: SimEnv, recorder: Recorder) -> list:  # simulation built, LeRobot imported: recording starts
        events.put(("ready", shard, ""))
        parent = mp.parent_process()
        while True:
            try:
                return jobs.get(timeout=1.0) or []
            except queue_module.Empty:
                if parent is not None and not parent.is_alive():
                    return []

    if core is not None:  # before the renderer's and the encoder's threads start: they inherit it
        os.sched_setaffinity(0, {core})
    try:
        with stop.catching():
            record_shard(
                Path(shard), [], config, env_config,
                saved=lambda r: events.put(("saved", r.mode, r.success)),
                before=ready,
            )  # fmt: skip
    except KeyboardInterrupt:
        events.put(("stopped", shard, ""))
    except BaseException as exc:  # reported to the parent, which raises it as one line
        events.put(("error", shard, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
    else:
        events.put(("done", shard, ""))


def worker_cores(workers: int) -> list[int | None]:
    """The core each of ``workers`` workers is pinned to: one each, when this process may use at least
    that many cores; else none (the OS spreads them)."""
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_setaffinity") else []
    return list(cores[:workers]) if workers <= len(cores) else [None] * workers


def record_parallel(config: RecordConfig, env_config: EnvConfig, progress: bool = True) -> list[EpisodeRecord]:
    """:func:`~vtdata.collect.record.record` with ``config.workers`` processes (see the module docstring).
    Logs where the wall time went (``split`` in the record's extras: seconds from the call to the output
    opened, to each worker ready and done, and the merge)."""
    t0 = time.perf_counter()
    workers = min(config.workers, config.episodes)
    root = shards_root(config.out)
    shards_lock = FolderLock(root, "shards")  # what a `--resume` of OUT checks before it merges leftovers
    try:
        root.mkdir(parents=True, exist_ok=True)
        shard_config = dataclasses.replace(config, workers=1, exist="error")
        context = mp.get_context("spawn")  # a fresh interpreter per worker: no forked EGL or thread state
        events: mp.Queue = context.Queue()
        inboxes: list[mp.Queue] = [context.Queue() for _ in range(workers)]
        cores = worker_cores(workers) if config.pin_workers else [None] * workers
        procs = [
            context.Process(
                target=_worker,
                args=(str(root / f"shard-{k:03d}"), inboxes[k], shard_config, env_config, events, cores[k]),
                name=f"vtdata-record-{k}",
            )
            for k in range(workers)
        ]
        for proc in procs:
            proc.start()  # their start-up (imports, model compile) overlaps the output's opening
        try:
            recorder, start, jobs = open_output(config, env_config)
        except BaseException:
            for inbox in inboxes:
                inbox.put(None)
            for proc in procs:
                proc.join()
            shutil.rmtree(root, ignore_errors=True)  # the workers' empty shards
            raise
        opened = time.perf_counter() - t0
        chunks = [jobs[k * len(jobs) // workers : (k + 1) * len(jobs) // workers] for k in range(workers)]
        for inbox, chunk in zip(inboxes, chunks, strict=True):
            inbox.put(chunk)
        return _run_workers(config, procs, events, recorder, start, len(jobs), t0, opened, progress)
    finally:
        shards_lock.release()


def _run_workers(
    config: RecordConfig, procs: list, events: mp.Queue, recorder: Recorder, start: int, jobs: int, t0: float,
    opened: float, progress: bool,
) -> list[EpisodeRecord]:  # fmt: skip
    """Follow the started workers to their end, then merge their shards (see :func:`record_parallel`)."""
    workers = len(procs)
    ready: list[float] = []  # [s] after the call
    done: list[float] = []
    bar = tqdm(total=jobs, desc=f"record {config.task} x{workers}", unit="ep", disable=not progress)
    errors: list[str] = []
    clean: set[str] = set()  # shards whose worker ended normally or on Ctrl-C, between saves
    interrupted = False
    try:
        finished = 0
        while finished < len(procs):
            try:
                kind, first, second = events.get(timeout=1.0)
            except queue_module.Empty:
                if not any(p.is_alive() for p in procs) and events.empty():
                    break  # a worker died without a word (killed)
                continue
            if kind == "saved":
                bar.set_postfix(mode=first, success=second)
                bar.update(1)
            elif kind == "ready":
                ready.append(time.perf_counter() - t0)
            else:
                done.append(time.perf_counter() - t0)
                finished += 1
                if kind == "error":
                    errors.append(second)
                else:
                    clean.add(Path(first).name)
    except KeyboardInterrupt:
        interrupted = True  # each worker keeps its finished episodes and drops the one it was on
        for proc in procs:
            if proc.is_alive() and proc.pid is not None:
                os.kill(proc.pid, signal.SIGINT)  # those a terminal's Ctrl-C did not reach
    finally:
        for proc in procs:
            proc.join()
        bar.close()
        t_merge = time.perf_counter()
        try:
            merge_shards(config.out, frozenset(clean))  # every finished episode, also after an error or Ctrl-C
        finally:
            recorder.close()
        split = {"opened": opened, "ready": ready, "done": done, "merge": time.perf_counter() - t_merge}
        logger.info("%d workers: output opened after %.1f s, workers ready after %s s, done after %s s, merge %.1f s",
                    workers, opened, _seconds(ready), _seconds(done), split["merge"], extra={"split": split})  # fmt: skip
    if interrupted:
        raise KeyboardInterrupt
    if errors:
        logger.error("a recording worker failed:\n%s", errors[0])
        raise VtdataError(f"a recording worker failed: {errors[0].splitlines()[0]}")
    failed = [p.name for p in procs if p.exitcode not in (0, None)]
    if failed:
        raise VtdataError(f"recording worker(s) {', '.join(failed)} died; the finished episodes are merged")
    return list(VtDataset(config.out).episodes())[start:]
