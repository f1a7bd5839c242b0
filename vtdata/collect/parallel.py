"""``vtdata record --workers N``: episodes simulated in N processes, merged into one LeRobot dataset.

The episodes to add are planned as in one process (slot and mode of each, :func:`plan_jobs`). This
process records the first of them into OUT itself, from the moment OUT is open; N - 1 spawned workers
start meanwhile, and once they are all ready the jobs not started yet are divided into N contiguous
chunks (:class:`JobSplit`): the first stays this process's, worker *k* records chunk *k* into
``OUT.shards/shard-KKK``, a complete vtdata dataset written through a
:class:`~vtdata.dataset.recorder.Recorder` (so a kill costs at most the episode being saved, as in one
process). So no core waits for another's start-up. When all are done, or stopped, the finished
episodes of the shards are merged after OUT's own (:mod:`vtdata.collect.merge`): the dataset holds the
episodes in the order one process would have recorded them.
"""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing as mp
import os
import queue as queue_module
import shutil
import signal
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path

from tqdm import tqdm

from teleop.env import EnvConfig, SimEnv
from vtdata.collect import stop
from vtdata.collect.merge import merge_shards, shards_root
from vtdata.collect.record import RecordConfig, plan_jobs, record_jobs, recording_spec
from vtdata.dataset.lock import FolderLock
from vtdata.dataset.reader import EpisodeRecord, VtDataset
from vtdata.dataset.recorder import Recorder
from vtdata.dataset.spec import RecordingSpec
from vtdata.errors import VtdataError

logger = logging.getLogger(__name__)


def _seconds(values: list[float]) -> str:
    return ", ".join(f"{v:.1f}" for v in values) or "-"


def open_output(config: RecordConfig, env_config: EnvConfig) -> tuple[SimEnv, RecordingSpec, Recorder, int, list]:
    """The output of a spread recording: the parent's simulation and spec, its Recorder (validates OUT
    against the spec on ``--resume``, repairs it, holds the lock), the episodes it had, and the
    ``(slot, mode)`` jobs still to record."""
    env = SimEnv(config.task, env_config)
    try:
        spec = recording_spec(env, config.codec)
        recorder = Recorder(config.out, spec, exist=config.exist)
    except BaseException:
        env.close()
        raise
    return env, spec, recorder, recorder.num_episodes, plan_jobs(config, recorder)


class JobSplit:
    """Which of the jobs the parent records into OUT itself and which go to the workers' shards.

    The parent takes jobs from the front (:meth:`parent_jobs`) from the moment OUT is open, while the
    workers start up (a spawned interpreter imports LeRobot and builds its simulation: seconds). Once
    every worker is ready, :meth:`hand_out` divides the jobs after the one the parent is on into equal
    contiguous chunks: the first stays the parent's, the others go to the workers in order, so OUT holds
    the parent's episodes, then each shard's, as one process would have written them, and no core waits
    for another's start-up. Until then the parent leaves the last job per worker, so each worker
    records at least one (the merge is then never skipped).

    Args:
        jobs: The ``(slot, mode)`` of every episode to add, in order.
        inboxes: One queue per worker: its chunk (a list of jobs), or None for nothing.
    """

    def __init__(self, jobs: list, inboxes: list) -> None:
        self.jobs, self.inboxes = jobs, inboxes
        self.taken = 0  # jobs the parent has started
        self.end: int | None = None  # the parent's last job + 1, once handed out
        self.lock = threading.Lock()

    def parent_jobs(self) -> Iterator[tuple[int, str]]:
        """The parent's jobs, one at a time, in order."""
        while True:
            with self.lock:
                limit = self.end if self.end is not None else len(self.jobs) - len(self.inboxes)
                if self.taken >= limit:
                    return
                self.taken += 1
                job = self.jobs[self.taken - 1]
            yield job

    def hand_out(self) -> None:
        """Give each worker its chunk of the jobs the parent has not started (once)."""
        with self.lock:
            if self.end is not None:
                return
            rest, n = self.jobs[self.taken :], len(self.inboxes) + 1
            chunks = [rest[k * len(rest) // n : (k + 1) * len(rest) // n] for k in range(n)]
            self.end = self.taken + len(chunks[0])
            for inbox, chunk in zip(self.inboxes, chunks[1:], strict=True):
                inbox.put(chunk)

    def cancel(self) -> None:
        """Give the workers nothing (they end), where nothing was handed out yet."""
        with self.lock:
            if self.end is None:
                self.end = self.taken
                for inbox in self.inboxes:
                    inbox.put(None)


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
    (its start-up overlaps the parent's first episodes; ``None``: record nothing), reporting each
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
    """:func:`~vtdata.collect.record.record` with ``config.workers`` processes: this one and
    ``workers - 1`` spawned ones (see the module docstring). Logs where the wall time went (``split``
    in the record's extras: seconds from the call to the output opened, to each worker ready and done,
    to the parent's own share done, and the merge)."""
    t0 = time.perf_counter()
    workers = min(config.workers, config.episodes)
    root = shards_root(config.out)
    shards_lock = FolderLock(root, "shards")  # what a `--resume` of OUT checks before it merges leftovers
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    cores: list[int | None] = [None] * workers
    try:
        root.mkdir(parents=True, exist_ok=True)
        shard_config = dataclasses.replace(config, workers=1, exist="error")
        context = mp.get_context("spawn")  # a fresh interpreter per worker: no forked EGL or thread state
        events: mp.Queue = context.Queue()
        inboxes: list[mp.Queue] = [context.Queue() for _ in range(workers - 1)]
        if config.pin_workers:
            cores = worker_cores(workers)
        procs = [
            context.Process(
                target=_worker,
                args=(str(root / f"shard-{k:03d}"), inboxes[k - 1], shard_config, env_config, events, cores[k]),
                name=f"vtdata-record-{k}",
            )
            for k in range(1, workers)
        ]
        for proc in procs:
            proc.start()  # their start-up (imports, model compile) overlaps the parent's first episodes
        if cores[0] is not None:  # after the spawns (they would inherit it), before the parent's renderer
            os.sched_setaffinity(0, {cores[0]})
        try:
            env, spec, recorder, start, jobs = open_output(config, env_config)
        except BaseException:
            for inbox in inboxes:
                inbox.put(None)
            for proc in procs:
                proc.join()
            shutil.rmtree(root, ignore_errors=True)  # the workers' empty shards
            raise
        try:
            run = _Run(config, procs, events, JobSplit(jobs, inboxes), t0, progress)
            run.split["opened"] = time.perf_counter() - t0
            run.record(env, spec, recorder)
        finally:
            env.close()
        return list(VtDataset(config.out).episodes())[start:]
    finally:
        if affinity is not None and cores[0] is not None:
            os.sched_setaffinity(0, affinity)
        shards_lock.release()


class _Run:
    """One spread recording once OUT is open: the parent records its share of the jobs while a thread
    follows the workers' events (progress, readiness: then :meth:`JobSplit.hand_out`); then the
    workers are waited for and the shards merged into OUT after the parent's episodes."""

    def __init__(
        self, config: RecordConfig, procs: list, events: mp.Queue, jobs: JobSplit, t0: float, progress: bool
    ) -> None:
        self.config, self.procs, self.events, self.jobs, self.t0 = config, procs, events, jobs, t0
        self.bar = tqdm(total=len(jobs.jobs), desc=f"record {config.task} x{len(procs) + 1}", unit="ep",
                        disable=not progress)  # fmt: skip
        self.bar_lock = threading.Lock()
        self.split: dict = {"opened": 0.0, "ready": [], "done": [], "parent_done": 0.0, "merge": 0.0}
        self.errors: list[str] = []
        self.clean: set[str] = set()  # shards whose worker ended normally or on Ctrl-C, between saves
        self.finished = 0
        self.stop = threading.Event()

    def saved(self, mode: str, success: object) -> None:
        with self.bar_lock:
            self.bar.set_postfix(mode=mode, success=success)
            self.bar.update(1)

    def follow(self) -> None:
        """The workers' events until every worker has ended (or :attr:`stop`)."""
        while self.finished < len(self.procs) and not self.stop.is_set():
            try:
                kind, first, second = self.events.get(timeout=0.2)
            except queue_module.Empty:
                if not any(p.is_alive() for p in self.procs) and self.events.empty():
                    break  # a worker died without a word (killed)
                continue
            now = time.perf_counter() - self.t0
            if kind == "saved":
                self.saved(first, second)
            elif kind == "ready":
                self.split["ready"].append(now)
                if len(self.split["ready"]) == len(self.procs):
                    self.jobs.hand_out()
            else:
                self.split["done"].append(now)
                self.finished += 1
                if kind == "error":
                    self.errors.append(second)
                    self.jobs.cancel()  # nothing more handed out: the parent stops after its episode
                else:
                    self.clean.add(Path(first).name)
        if self.procs and not any(p.is_alive() for p in self.procs):
            self.jobs.cancel()  # every worker gone before the hand-out: none will take jobs

    def record(self, env: SimEnv, spec: RecordingSpec, recorder: Recorder) -> None:
        follower = threading.Thread(target=self.follow, name="vtdata-record-events", daemon=True)
        follower.start()
        interrupted = False
        try:
            record_jobs(env, recorder, spec, self.jobs.parent_jobs(), self.config,
                        lambda r: self.saved(r.mode, r.success))  # fmt: skip
            self.split["parent_done"] = time.perf_counter() - self.t0
            while follower.is_alive():  # the workers' shares
                follower.join(0.2)
                stop.check()
        except BaseException as exc:  # each process keeps its finished episodes and drops the one it was on
            interrupted = isinstance(exc, KeyboardInterrupt)
            self.jobs.cancel()
            for proc in self.procs:
                if proc.is_alive() and proc.pid is not None:
                    os.kill(proc.pid, signal.SIGINT)  # those a terminal's Ctrl-C did not reach
            if not interrupted:
                raise
        finally:
            for proc in self.procs:
                proc.join()
            follower.join(5.0)  # the workers' last events
            self.stop.set()
            follower.join()
            self.bar.close()
            t_merge = time.perf_counter()
            try:
                merge_shards(self.config.out, frozenset(self.clean))  # every finished episode, after an error too
            finally:
                recorder.close()
            self.split["merge"] = time.perf_counter() - t_merge
            s = self.split
            logger.info("%d workers: output opened after %.1f s, workers ready after %s s, done after %s s, "
                        "this process's share after %.1f s, merge %.1f s", len(self.procs) + 1, s["opened"],
                        _seconds(s["ready"]), _seconds(s["done"]), s["parent_done"], s["merge"],
                        extra={"split": s})  # fmt: skip
        if interrupted:
            raise KeyboardInterrupt
        if self.errors:
            logger.error("a recording worker failed:\n%s", self.errors[0])
            raise VtdataError(f"a recording worker failed: {self.errors[0].splitlines()[0]}")
        failed = [p.name for p in self.procs if p.exitcode not in (0, None)]
        if failed:
            raise VtdataError(f"recording worker(s) {', '.join(failed)} died; the finished episodes are merged")
