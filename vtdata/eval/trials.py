"""Running ``vtdata eval-plan``'s trials: in one process or several, each kept as it finishes.

:func:`evaluate_plans` is the per-planner part of a report: it loads the planner (a checkpoint's world
model or a reference one) with the encoders and the action scale of its datasets, runs each trial of
:func:`vtdata.eval.plan.run_trial`, in ``workers`` spawned processes if asked, and keeps every finished
trial in a :class:`~vtdata.eval.trial_log.TrialLog` (so a killed evaluation resumes).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from teleop.env import SimEnv
from teleop.tasks import load
from vtdata.dataset.reader import VtDataset
from vtdata.dataset.spec import CONTACT_BEFORE
from vtdata.errors import VtdataError
from vtdata.eval.observe import LiveEncoder, checkpoint_dataset, checkpoint_datasets
from vtdata.eval.plan import PlanEvalConfig, dataset_goals, make_planner, oracle_encoder, planning_episode, run_trial
from vtdata.eval.planners import REFERENCES
from vtdata.eval.trial_log import TrialLog, defaults, identity
from vtwm.cem import ActionScale

logger = logging.getLogger(__name__)


def evaluate_plans(
    checkpoint: Path | str,
    cfg: PlanEvalConfig,
    dataset: Path | list[Path] | None = None,
    progress: bool = True,
    trace: list[dict] | None = None,
    log: Path | None = None,
    resume: bool = True,
) -> dict:
    """Run ``cfg.trials`` trials with one checkpoint (or a reference planner: ``oracle``, ``copy-last``,
    ``random``, observed through ``dataset``'s encoders); the per-model part of a report.

    With ``cfg.workers`` > 1 the trials run in that many processes (each trial depends only on its
    seed, so the rows are those of one process; only the timings differ). With ``log``, each trial is
    kept there as it finishes (:class:`~vtdata.eval.trial_log.TrialLog`) and, with ``resume``, the
    trials already there are not run again: a killed evaluation continues where it stopped."""
    import dataclasses

    spec = str(checkpoint)
    t0 = time.perf_counter()
    # the task's contact settings change its physics, so every row; a log begun before them ran CONTACT_BEFORE
    ident = identity(
        spec, {**dataclasses.asdict(cfg), "dataset": dataset, "contact": load(cfg.task).contact_settings()}
    )
    trials = TrialLog(log, ident, resume, {**defaults(cfg), "contact": CONTACT_BEFORE})
    todo = [k for k in range(cfg.trials) if k not in trials.rows]
    if todo and cfg.workers > 1 and len(todo) > 1:
        if trace is not None:
            raise VtdataError("--view logs the trials of one process; drop it or use --workers 1")
        _parallel_trials(spec, cfg, dataset, todo, trials, progress)
    elif todo:
        _run_trials(spec, cfg, dataset, todo, progress, trace, trials.add)
    rows = [trials.rows[k] for k in range(cfg.trials)]
    assert trials.about is not None
    wall = time.perf_counter() - t0
    settings = {k: v for k, v in ident.items() if k != "checkpoint"}
    return summarize(spec, rows, trials.about, cfg.protocol, cfg.cost, cfg.workers, wall, cfg.wrist_weight, settings)


def summarize(
    spec: str,
    rows: list[dict],
    about: dict,
    protocol: str,
    cost: str,
    workers: int = 1,
    wall_s: float = float("nan"),
    wrist_weight: float = 0.0,
    settings: dict | None = None,
) -> dict:
    """The per-model part of a report from its trials' rows (all of them, or those finished so far).

    Args:
        spec: The checkpoint or reference planner.
        rows: One per trial, in trial order.
        about: What the trials said about the planner (name, tactile use, action scale, dataset).
        protocol: paper or final.
        cost: latent or privileged.
        workers: Processes that ran the trials.
        wall_s: Wall time of the evaluation [s].
        wrist_weight: The weight of the wrist term in the planner's cost (0: none).
        settings: Every evaluation setting the rows depend on (:func:`~vtdata.eval.trial_log.identity`
            without the checkpoint), kept as the report's ``settings`` where given.
    """
    successes = sum(r["success"] for r in rows)
    subgoals = [s for r in rows for s in r["subgoals"]]
    return {
        "checkpoint": spec,
        "planner": about["planner"],
        "use_tactile": about["use_tactile"],
        "successes": successes,
        "success_rate": successes / len(rows),
        "subgoal_rate": sum(s["reached"] for s in subgoals) / max(len(subgoals), 1),
        # the demonstrator from the same seeds: what following its subgoals can reach (goal_dataset aside)
        "demo_successes": sum(bool(r["demo_success"]) for r in rows),
        "plan_time_s": float(np.mean([r["plan_time_s"] for r in rows])),  # per trial
        "plan_time_per_plan_s": float(np.mean([r["plan_time_per_plan_s"] for r in rows])),
        "wall_s": wall_s,
        "workers": workers,
        "per_trial": rows,
        "action_scale": about["action_scale"],
        "dataset": about["dataset"],
        "trained_on_task": about["trained_on_task"],
        "protocol": protocol,
        "cost": cost,
        "wrist_weight": wrist_weight,
        **({"settings": settings} if settings is not None else {}),
    }


def _parallel_trials(
    spec: str,
    cfg: PlanEvalConfig,
    dataset: Path | list[Path] | None,
    todo: list[int],
    trials: TrialLog,
    progress: bool,
) -> None:
    """Each trial of ``todo`` in a pool of ``cfg.workers`` spawned processes (torch and physics one
    thread each), kept in ``trials`` as it finishes."""
    import dataclasses
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    one = dataclasses.replace(cfg, workers=1, threads=1)
    bar = tqdm(total=len(todo), desc=f"eval-plan {cfg.task} {Path(spec).parent.name or spec} x{cfg.workers}",
               disable=not progress)  # fmt: skip
    context = mp.get_context("spawn")
    with ProcessPoolExecutor(
        cfg.workers, mp_context=context, initializer=_worker_init, initargs=(os.getpid(),)
    ) as pool:
        futures = {pool.submit(_run_trials, spec, one, dataset, [k], False, None): k for k in todo}
        try:
            for future in as_completed(futures):
                rows, about = future.result()
                trials.add(futures[future], rows[0], about)
                bar.update(1)
        except BaseException:  # Ctrl-C or a failed trial: the unfinished trials are dropped (a resume runs them)
            stop_pool(pool)
            raise
        finally:
            bar.close()


def stop_pool(pool: Any) -> None:
    """Cancel a process pool's queued tasks and end its workers now, running tasks included (a plain
    shutdown waits for them: minutes per trial)."""
    workers = list((getattr(pool, "_processes", None) or {}).values())  # (shutdown forgets them)
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in workers:
        proc.terminate()
    left = _wait_ended(workers, 5.0)
    for proc in left:  # one that outlived SIGTERM (caught mid-start-up, say) gets SIGKILL
        proc.kill()
    _wait_ended(left, 5.0)


def _wait_ended(procs: list[Any], timeout_s: float) -> list[Any]:
    """Wait up to ``timeout_s`` [s] for ``procs`` to exit; those still running.

    A process has ended once its sentinel is readable. Its ``is_alive()`` is not to be trusted here:
    the pool's own manager thread reaps its workers too, and a ``waitpid`` that loses that race
    reads as "still running" until the winner records the exit code."""
    from multiprocessing.connection import wait

    def running(p: Any) -> bool:
        try:
            return p.exitcode is None  # (raises on a closed process)
        except ValueError:  # closed, which only a finished process can be
            return False

    deadline = time.monotonic() + timeout_s
    left = [p for p in procs if running(p)]
    while left:
        ready = wait([p.sentinel for p in left], max(0.0, deadline - time.monotonic()))
        left = [p for p in left if p.sentinel not in ready and running(p)]
        if time.monotonic() >= deadline:
            break
    return left


def _worker_init(parent: int) -> None:
    """A trial worker: torch on one thread, and gone within a second of its parent (killed, say),
    instead of finishing a trial nobody will read."""
    torch.set_num_threads(1)
    threading.Thread(target=exit_with_parent, args=(parent,), daemon=True).start()


def exit_with_parent(parent: int, period_s: float = 0.5) -> None:
    """Exit this process once ``parent`` is no longer its parent (checked every ``period_s`` [s])."""
    while os.getppid() == parent:
        time.sleep(period_s)
    os._exit(1)


def _run_trials(
    spec: str,
    cfg: PlanEvalConfig,
    dataset: Path | list[Path] | None,
    trials: Iterable[int],
    progress: bool,
    trace: list[dict] | None,
    done: Callable[[int, dict, dict], None] | None = None,
) -> tuple[list[dict], dict]:
    """Trials ``cfg.seed + k`` for each ``k`` of ``trials``: their rows, and what the report says about
    the planner (name, tactile use, action scale, dataset); ``done(k, row, about)`` is called as each
    trial finishes."""
    from vtwm.checkpoint import load_model

    model, ckpt = (None, {}) if spec in REFERENCES else load_model(Path(spec))
    if model is None:
        roots = [Path(d) for d in (dataset if isinstance(dataset, list) else [dataset] if dataset else [])]
        if not roots:
            raise VtdataError(f"{spec} needs --dataset DIR: the encoders and recording it plans through")
        from vtdata.dataset.reader import dataset_for_task

        root = dataset_for_task(roots, cfg.task) or roots[0]
        # the oracle's touch cost reads the goal frames' touch: observe through the tactile encoders too
        encoder = oracle_encoder(root, touch=spec == "oracle" and cfg.cost == "latent+touch")
    else:
        roots = checkpoint_datasets(Path(spec), ckpt, dataset)
        root = checkpoint_dataset(Path(spec), ckpt, dataset, cfg.task)
        encoder = LiveEncoder(root, ckpt)
    trained_on_task = VtDataset(root).task == cfg.task
    if not trained_on_task:
        logger.info("%s was not trained on %s: observing it through %s's encoders", spec, cfg.task, root)
    scale = action_scale(roots, root, cfg)
    planner = make_planner(spec, cfg, root, scale, model, encoder)
    env = SimEnv(cfg.task, VtDataset(root).env_config(render_tactile=encoder.use_tactile))
    goals = None
    if cfg.goal_dataset is not None:
        phases = planning_episode(env, cfg.protocol, cfg.start, cfg.subgoals).subgoals
        goals = dataset_goals(cfg.goal_dataset, cfg.task, phases)
    about = {"planner": planner.name, "use_tactile": encoder.use_tactile, "action_scale": scale.to_dict(),
             "dataset": str(root), "trained_on_task": trained_on_task}  # fmt: skip
    rows = []
    try:
        for k in tqdm(
            list(trials), desc=f"eval-plan {cfg.task} {Path(spec).parent.name or spec}", disable=not progress
        ):
            images = goals[k % len(goals)] if goals is not None else None
            rows.append(run_trial(env, encoder, planner, cfg.seed + k, cfg, images, trace))
            if done is not None:
                done(k, rows[-1], about)
    finally:
        env.close()
        planner.close()
    return rows, about


def action_scale(roots: list[Path], root: Path, cfg: PlanEvalConfig) -> ActionScale:
    """CEM's action scale for ``cfg.task`` (``cfg.action_scale``): from every dataset of ``roots``
    (``shared``), or from ``root``, the planner's dataset of the task, alone (``task``)."""
    from vtdata.learning.cache import load_caches

    if cfg.action_scale == "task":
        if VtDataset(root).task != cfg.task:
            found = ", ".join(f"{r} ({VtDataset(r).task})" for r in roots)
            raise VtdataError(
                f"--action-scale task needs a dataset of task {cfg.task!r}; the planner has {found}. "
                "Pass one with --dataset, or use --action-scale shared"
            )
        roots = [root]
    chunks = np.concatenate(load_caches(roots, use_tactile=False).actions)  # (N, A, 8)
    return ActionScale.from_chunks(chunks)
