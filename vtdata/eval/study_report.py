"""The study's report: every table and interval of :mod:`vtdata.eval.study`, in one Markdown file."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path
from typing import TYPE_CHECKING

from vtdata.cli.fields import changed_flags
from vtdata.eval import trial_log
from vtdata.eval.report import markdown_table, plan_markdown, plan_plot, plan_report, tasks_plan_report, write_report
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
            rows.append([run.parent.name, h, f"{row['l1']:.4f}", f"{row['copy_last_l1']:.4f}", better, f"{row['action_sensitivity']:.3f}"])  # fmt: skip
    header = ["model", "horizon (6 Hz steps)", "L1", "copy-last L1", "beats copy-last", "action sensitivity"]
    return markdown_table(header, rows)


def _plans(study: Study, tasks: list[str]) -> tuple[dict | None, list[str]]:
    """The plan report of ``tasks`` from the finished evaluations, with the trials finished so far of
    those still running (or stopped), and a line naming each of those."""
    reports, running = {}, []
    for task in tasks:
        folder = study.plans / task
        models = {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))} if folder.is_dir() else {}
        for log in sorted(folder.glob("*.trials.jsonl")) if folder.is_dir() else []:
            name = log.name.removesuffix(".trials.jsonl")
            header, rows, about = trial_log.read(log)
            if name in models or not rows or about is None:
                continue
            done = [rows[k] for k in sorted(rows)]
            models[name] = summarize(header["checkpoint"], done, about, header["protocol"], header["cost"])
            running.append(f"{task} / {name}: {len(done)} of {study.cfg.trials} trials so far")
        if models:
            reports[task] = plan_report(task, study.cfg.trials, False, models)
    if not reports:
        return None, running
    return (next(iter(reports.values())) if len(reports) == 1 else tasks_plan_report(reports)), running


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
        f"{platform.system()}; wall time per stage [s], summed over the runs that resumed it: "
        + ", ".join(f"{k} {v:.0f}" for k, v in timings.items())
        + f" (total {sum(timings.values()) / 3600:.1f} h).",
        "",
        "Settings: " + ", ".join(f"{k}={v}" for k, v in vars(cfg).items() if k != "out") + ".",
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
             "the copy-last baseline's, and how much shuffling the actions across samples moves the imagination "
             "(relative to the true change).", "", _imagination_table(study)]  # fmt: skip
    rollouts = _load(out / "rollouts.json")
    if rollouts:
        text += ["## Object permanence and causal compliance (eval-rollouts)", rollout_markdown(rollouts)]
    report: dict = {"config": {k: str(v) for k, v in vars(cfg).items()}, "timings": timings, "ranking": ranking}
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
    path = out / f"report{suffix}.md"
    path.write_text("\n".join(text) + "\n")
    (out / f"report{suffix}.json").write_text(json.dumps(report, indent=2, default=str))
    return path
