"""The study's report: every table and interval of :mod:`vtdata.eval.study`, in one Markdown file."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path
from typing import TYPE_CHECKING

from vtdata.cli.fields import changed_flags
from vtdata.eval import trial_log
from vtdata.eval.report import (
    markdown_table,
    mcnemar,
    plan_markdown,
    plan_plot,
    plan_report,
    tasks_plan_report,
    wilson_interval,
    write_report,
)
from vtdata.eval.study_config import option_parts
from vtdata.eval.trials import summarize

if TYPE_CHECKING:
    from vtdata.eval.study import Study


def _load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None


def _data_table(study: Study) -> str:
    from vtdata.dataset.check import summarize
    from vtdata.dataset.reader import is_dataset

    rows = []
    for task in [*study.cfg.tasks, study.cfg.held_out]:
        root = study.data(task)
        if not is_dataset(root):
            continue
        s = summarize(root)
        modes = ", ".join(f"{m} {n} ({s['successes_per_mode'][m]} ok)" for m, n in sorted(s["modes"].items()))
        rows.append([task, str(s["episodes"]), str(s["frames"]), f"{s['success_rate']:.2f}", modes])
    return markdown_table(["task", "episodes", "frames", "success rate", "modes (successful)"], rows)


def _ranking_table(ranking: dict) -> str:
    rows = [
        [
            t,
            f"{r['spearman_objects']:.3f}",
            f"{r['spearman_objects_and_wrist']:.3f}",
            str(r["episodes_with_moving_objects"]),
            _candidates(r.get("candidates")),
            _candidates(r.get("near_goal")),
            _picks(r.get("near_goal")),
        ]
        for t, r in ranking.items()
    ]
    header = ["task", "Spearman(latent, objects)", "Spearman(latent, objects + wrist)", "episodes with moving objects",
              "Spearman over the oracle's candidates (per seed)", "the same around the subgoal",
              "around the subgoal: the latent's pick / the best [cm]"]  # fmt: skip
    return markdown_table(header, rows)


def _candidates(result: dict | None) -> str:
    if not result:
        return "not measured"
    seeds = ", ".join(f"{r['spearman']:.2f}" for r in result["per_seed"])
    return f"{result['spearman']:.2f} ({seeds})"


def _picks(result: dict | None) -> str:
    if not result:
        return "not measured"
    return ", ".join(f"{100 * r['latent_pick_m']:.1f} / {100 * r['best_privileged_m']:.1f}" for r in result["per_seed"])


def _imagination_table(study: Study) -> str:
    rows = []
    for run in sorted((study.out / "runs").glob("*/imagination.json")):
        report = json.loads(run.read_text())
        for h, row in report.get("horizons", {}).items():
            better = "yes" if row["l1"] < row["copy_last_l1"] else "no"
            touch = f"{row['touch_sensitivity']:.3f}" if "touch_sensitivity" in row else "-"
            rows.append([run.parent.name, h, f"{row['l1']:.4f}", f"{row['copy_last_l1']:.4f}", better, f"{row['action_sensitivity']:.3f}", touch])  # fmt: skip
    header = ["model", "horizon (6 Hz steps)", "L1", "copy-last L1", "beats copy-last", "action sensitivity",
              "touch sensitivity"]  # fmt: skip
    return markdown_table(header, rows)


def _kept(task_dir: Path) -> dict[str, dict | Path]:
    """The evaluations kept in one task's folder of a plan folder: planner -> its finished report (a
    dict), or the path of its trial log where it has none (running or stopped). A finished report wins
    over its log."""
    if not task_dir.is_dir():
        return {}
    kept: dict[str, dict | Path] = {p.stem: json.loads(p.read_text()) for p in sorted(task_dir.glob("*.json"))}
    for log in sorted(task_dir.glob("*.trials.jsonl")):
        kept.setdefault(log.name.removesuffix(".trials.jsonl"), log)
    return kept


def _plans(study: Study, tasks: list[str]) -> tuple[dict | None, list[str]]:
    """The plan report of ``tasks`` from the finished evaluations, with the trials finished so far of
    those still running (or stopped), and a line naming each of those."""
    reports, running = {}, []
    for task in tasks:
        models = {}
        for name, found in _kept(study.plans / task).items():
            if isinstance(found, dict):
                models[name] = found
                continue
            header, rows, about = trial_log.read(found)
            if not rows or about is None:
                continue
            done = [rows[k] for k in sorted(rows)]
            settings = {k: v for k, v in header.items() if k != "checkpoint"}
            models[name] = summarize(header["checkpoint"], done, about, header["protocol"], header["cost"],
                                     wrist_weight=header.get("wrist_weight", 0.0), settings=settings)  # fmt: skip
            running.append(f"{task} / {name}: {len(done)} of {study.cfg.trials} trials so far")
        if models:
            reports[task] = plan_report(task, study.cfg.trials, False, models)
    if not reports:
        return None, running
    return (next(iter(reports.values())) if len(reports) == 1 else tasks_plan_report(reports)), running


def plan_outcomes(folder: Path) -> dict[str, dict[str, tuple[dict[int, bool], bool]]]:
    """Every evaluation kept in one plan folder (``reports/plan<options>``): task -> planner ->
    (trial seed -> success, finished). A finished evaluation's report wins over its trial log; a log
    alone (running or stopped) gives the trials finished so far."""
    out: dict[str, dict[str, tuple[dict[int, bool], bool]]] = {}
    for task_dir in sorted(p for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []:
        found: dict[str, tuple[dict[int, bool], bool]] = {}
        for name, kept in _kept(task_dir).items():
            finished = isinstance(kept, dict)
            trials = kept.get("per_trial", []) if isinstance(kept, dict) else trial_log.read(kept)[1].values()
            found[name] = ({int(t["seed"]): bool(t["success"]) for t in trials}, finished)
        if found:
            out[task_dir.name] = found
    return out


def options_comparison(reports: Path) -> tuple[str, list[dict]]:
    """What each planning option moved: every evaluation kept under options other than the paper's
    (``reports/plan-<options>``), paired over the trial seeds both ran (exact McNemar) with the same
    task and planner under the nearest options it extends (the most options of its own that some other
    folder ran alone, the paper's at least: ``scale-task-touch-cost`` against ``scale-task``). Returns
    the Markdown table and its rows ("" and [] when no option other than the paper's was run)."""
    folders = {f: option_parts(f) for f in sorted(reports.glob("plan*")) if f.is_dir()}
    outcomes = {f: plan_outcomes(f) for f in folders}
    rows: list[dict] = []
    for folder, parts in folders.items():
        if not parts:
            continue
        for task, planners in outcomes[folder].items():
            for planner, (seeds, finished) in planners.items():
                k, n = sum(seeds.values()), len(seeds)
                if n == 0:
                    continue
                row = {"options": folder.name.removeprefix("plan-"), "task": task, "planner": planner,
                       "successes": k, "trials": n, "finished": finished, "interval": wilson_interval(k, n)}  # fmt: skip
                bases = [f for f, q in folders.items() if q < parts and planner in outcomes[f].get(task, {})]
                if bases:
                    base = max(bases, key=lambda f: len(folders[f]))
                    theirs = outcomes[base][task][planner][0]
                    shared = sorted(set(seeds) & set(theirs))
                    if shared:
                        test = mcnemar([theirs[s] for s in shared], [seeds[s] for s in shared])
                        row["against"] = {"options": base.name.removeprefix("plan-") if folders[base] else "paper",
                                          "successes": sum(theirs[s] for s in shared), "trials": len(shared), **test}  # fmt: skip
                rows.append(row)
    if not rows:
        return "", []
    table = []
    for r in rows:
        lo, hi = r["interval"]
        cell = f"{r['successes']}/{r['trials']} ({r['successes'] / r['trials']:.2f} [{lo:.2f}, {hi:.2f}])"
        if not r["finished"]:
            cell += ", running"
        if "against" in r:
            t = r["against"]
            versus = [
                t["options"],
                f"{t['successes']}/{t['trials']}",
                f"{t['only_a']} / {t['only_b']}, p = {t['p']:.3g}",
            ]
        else:
            versus = ["-", "not run", "-"]
        table.append([r["options"], r["task"], r["planner"], cell, *versus])
    header = ["options", "task", "planner", "successes", "against the options", "their successes, same seeds",
              "only theirs / only these, exact McNemar"]  # fmt: skip
    return markdown_table(header, table), rows


RUN_ONLY = ("planners", "workers", "threads")  # settings of one run, not of the study (nor of its results)


def write_study_report(study: Study) -> Path:
    """``reports/report.md`` (and ``report.json``, ``plan.png``) from whatever the stages have written;
    ``report-<options>.md`` and so on under planning options other than the paper's (see ``Study.plans``)."""
    from vtdata.eval.rollouts import rollout_markdown

    cfg = study.cfg
    out = study.reports
    out.mkdir(parents=True, exist_ok=True)
    timings = study.timings()
    cpu = platform.processor() or platform.machine()
    command = " ".join(["vtdata study --out", str(cfg.out), *changed_flags(cfg, skip=("out",))])
    text = [
        "# The CPU-scale planning study",
        "",
        f"Command: `{command}`; machine: {os.cpu_count()} cores ({cpu}), "
        f"{platform.system()}; wall time per stage [s], over the runs that resumed it (runs at once counted once): "
        + ", ".join(f"{k} {v:.0f}" for k, v in timings.items())
        + f" (total {sum(timings.values()) / 3600:.1f} h).",
        "",
        "Settings: " + ", ".join(f"{k}={v}" for k, v in vars(cfg).items() if k not in ("out", *RUN_ONLY)) + ". "
        "Which planners ran with how many workers is each planning table's own (the command above is the "
        "report's; the planning runs may have split the planners over several commands).",
        "",
        "## Data",
        _data_table(study),
    ]
    ranking = _load(out / "ranking.json")
    if ranking:
        text += ["## Does the latent cost rank states?", "Per episode, the rank correlation between each frame's "
                 "vision-latent distance to the episode's last frame and the task objects' (and wrist's) distance to "
                 "where they end, averaged over episodes (1: the latent cost orders states exactly as the task does); "
                 "and over the states a planner scores: from each of the first trials' start, the oracle's first "
                 "CEM candidates run in the simulator, their latent cost ranked against their privileged distance "
                 "to the first subgoal; and the same around that subgoal (the candidates start at its state, "
                 "with a quarter of CEM's spread: how precise the cost is where plans end), with the privileged "
                 "distance of the candidate the latent cost picks against the nearest one's.",
                 "", _ranking_table(ranking)]  # fmt: skip
    text += ["## Imagination against copy-last", "On validation episodes (context 1): L1 of the imagined vision latents, "
             "the copy-last baseline's, how much shuffling the actions across samples moves the imagination "
             "(relative to the true change), and for a model with touch how much shuffling the context's tactile "
             "latents moves it.", "", _imagination_table(study)]  # fmt: skip
    rollouts = _load(study.rollouts)
    if rollouts:
        text += ["## Object permanence and causal compliance (eval-rollouts)", rollout_markdown(rollouts)]
    report: dict = {"config": {k: str(v) for k, v in vars(cfg).items()}, "timings": timings, "ranking": ranking}
    choices = [r for t in cfg.tasks if (r := _load(study.plan_ranking / f"{t}.json")) is not None]
    if choices:
        from vtdata.eval.plan_ranking import ranking_markdown

        text += ["## Can the models choose between CEM's candidates? (eval-ranking)", "Per trial seed and subgoal, "
                 "CEM's first candidates drawn as the planner draws them, from the demonstrator's state as the "
                 "subgoal's planning begins (`draw`), the same after 5 CEM iterations on the wrist term alone (`refined`) "
                 "and around the subgoal (`near`, a quarter of the spread), run "
                 "in the simulator and imagined by each model: the Spearman correlation of the imagined latent cost "
                 "with the true one (the oracle's) and with the privileged distance, and how far the picked "
                 "candidate ends from the subgoal, by the image term and by the whole cost (the wrist term alone "
                 "is copy-last's pick).", "", ranking_markdown(choices)]  # fmt: skip
        report["plan_ranking"] = {r["task"]: r["summary"] for r in choices}
    suffix = study.options  # "" under the paper's planning options
    options = f", options {suffix[1:]}" if suffix else ""
    for title, tasks, key in (
        (f"Planning on the training tasks (paper protocol{options})", cfg.tasks, f"plan{suffix}"),
        (f"Planning on the held-out {cfg.held_out} ({cfg.held_out_episodes} demos added, training continued{options})", [cfg.held_out], f"held_out{suffix}"),
    ):  # fmt: skip
        plans, running = _plans(study, tasks)
        if plans is not None:
            text += [f"## {title}", plan_markdown(plans)]
            if running:
                text += ["Not finished (the rows above count the trials finished so far; the study resumes them): "
                         + "; ".join(running) + "."]  # fmt: skip
            write_report(plans, out / f"{key}.json", plan_markdown(plans), plan_plot(plans))
            report[key] = plans
    table, compared = options_comparison(out)
    if compared:
        text += ["## What the planning options moved", "Every evaluation kept under planning options other than "
                 "the paper's (`reports/plan-<options>`), against the same planner under the nearest options it "
                 "extends (the paper's at least), on the trial seeds both ran.", "", table]  # fmt: skip
        report["options"] = compared
    path = out / f"report{suffix}.md"
    path.write_text("\n".join(text) + "\n")
    (out / f"report{suffix}.json").write_text(json.dumps(report, indent=2, default=str))
    return path
