"""Evaluation reports: success rates with 95 % intervals, as JSON, a Markdown table and a bar plot PNG."""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

import numpy as np


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a success rate (95 % for z = 1.96); sound at 0 and n successes."""
    if trials < 1:
        raise ValueError("trials must be >= 1")
    p = successes / trials
    denom = 1 + z**2 / trials
    centre = (p + z**2 / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z**2 / (4 * trials**2)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mcnemar(a: list[bool], b: list[bool]) -> dict:
    """Exact McNemar test of two planners' outcomes over the same trials: the discordant pairs, and the
    two-sided binomial p-value of the split between them (1 when there are none)."""
    only_a = sum(x and not y for x, y in zip(a, b, strict=True))
    only_b = sum(y and not x for x, y in zip(a, b, strict=True))
    n, k = only_a + only_b, min(only_a, only_b)
    p = min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2**n) if n else 1.0
    both = sum(x and y for x, y in zip(a, b, strict=True))
    return {"both": both, "only_a": only_a, "only_b": only_b, "neither": len(a) - both - n, "p": p}


def model_names(checkpoints: list[Path] | list[str]) -> list[str]:
    """Short unique names of checkpoints: their run folder names (numbered when they clash); a reference
    planner (``oracle``, ``copy-last``, ``random``) by its own name."""
    names = [Path(c).parent.name or Path(c).stem for c in checkpoints]
    return [f"{n}#{i}" if names.count(n) > 1 else n for i, n in enumerate(names)]


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def bar_plot(
    path: Path, labels: list[str], values: list[float], intervals: list[tuple[float, float]], title: str, top: float
) -> None:
    """A bar per label with its interval as a whisker, drawn with OpenCV (no plotting dependency). A label
    ``group/name`` is written on two lines, and bars of one name share a colour (a planner across tasks)."""
    import cv2

    width, height, margin = max(320, 110 * len(labels) + 80), 300, 50
    img = np.full((height, width, 3), 255, np.uint8)
    plot_h = height - 2 * margin
    top = max(top, 1e-9)

    def y(v: float) -> int:
        return int(height - margin - plot_h * min(max(v, 0.0), top) / top)

    cv2.line(img, (margin, margin), (margin, height - margin), (0, 0, 0), 1)
    cv2.line(img, (margin, height - margin), (width - 10, height - margin), (0, 0, 0), 1)
    for frac in (0.0, 0.5, 1.0):
        cv2.putText(img, f"{top * frac:.2g}", (4, y(top * frac) + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1)
    colours = [(180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148)]
    names = list(dict.fromkeys(label.split("/")[-1] for label in labels))  # in order of appearance
    for i, (label, value, (lo, hi)) in enumerate(zip(labels, values, intervals, strict=True)):
        if not all(math.isfinite(v) for v in (value, lo, hi)):  # no samples: an empty slot
            value = lo = hi = 0.0
        x0 = margin + 20 + i * 110
        colour = colours[names.index(label.split("/")[-1]) % len(colours)]
        cv2.rectangle(img, (x0, y(value)), (x0 + 70, height - margin), colour, -1)
        cx = x0 + 35
        cv2.line(img, (cx, y(lo)), (cx, y(hi)), (0, 0, 0), 2)
        for v in (lo, hi):
            cv2.line(img, (cx - 8, y(v)), (cx + 8, y(v)), (0, 0, 0), 2)
        for row, text in enumerate(label.split("/")[-2:]):
            at = (x0, height - margin + 16 + 14 * row)
            cv2.putText(img, text[:16], at, cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1)
        cv2.putText(img, f"{value:.2f}", (x0 + 10, y(value) - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    cv2.putText(img, title[:60], (margin, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    cv2.imwrite(str(path), img[..., ::-1])


def write_report(report: dict, out: Path, markdown: str, plot: tuple) -> list[Path]:
    """``out`` (JSON), and beside it ``<stem>.md`` and ``<stem>.png``; returns the three paths."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    md, png = out.with_suffix(".md"), out.with_suffix(".png")
    md.write_text(markdown)
    bar_plot(png, *plot)
    return [out, md, png]


def plan_report(task: str, trials: int, mpc: bool, models: dict[str, dict]) -> dict:
    """``eval-plan``'s report: per model (by name) success rate, 95 % interval and plan time."""
    for result in models.values():
        result["ci95"] = list(wilson_interval(result["successes"], len(result["per_trial"])))
    names = list(models)
    paired = {}
    for i, a in enumerate(names):  # the same seeds: a paired test between every two planners
        for b in names[i + 1 :]:
            ra, rb = models[a]["per_trial"], models[b]["per_trial"]
            if [r.get("seed") for r in ra] == [r.get("seed") for r in rb]:  # (runs still going: seeds apart)
                paired[f"{a} vs {b}"] = mcnemar([r["success"] for r in ra], [r["success"] for r in rb])
    return {
        "task": task,
        "trials": trials,
        "mpc": mpc,
        "success_rate": {n: r["success_rate"] for n, r in models.items()},
        "ci95": {n: r["ci95"] for n, r in models.items()},
        "plan_time_s": {n: r["plan_time_s"] for n, r in models.items()},
        "paired": paired,
        "models": models,
    }


def by_task(report: dict) -> dict[str, dict]:
    """The per-task parts of a report: a multi-task report's ``per_task``, else the report itself."""
    return report["per_task"] if "per_task" in report else {str(report["task"]): report}


def tasks_plan_report(reports: dict[str, dict]) -> dict:
    """Several tasks' :func:`plan_report` as one: per task, then per model (the paper's table)."""
    first = next(iter(reports.values()))
    return {
        "task": list(reports),
        "trials": first["trials"],
        "mpc": first["mpc"],
        **{key: {t: r[key] for t, r in reports.items()} for key in ("success_rate", "ci95", "plan_time_s", "paired")},
        "per_task": reports,
    }


def plan_markdown(report: dict) -> str:
    """One row per task and model (a single-task report or :func:`tasks_plan_report`)."""
    per_task = by_task(report)
    rows = [
        [
            task,
            name,
            _inputs(r),
            f"{r['successes']}/{len(r['per_trial'])}",
            f"{r['success_rate']:.2f} [{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]",
            f"{r.get('subgoal_rate', float('nan')):.2f}",
            f"{r['demo_successes']}/{len(r['per_trial'])}" if "demo_successes" in r else "",
            f"{r['plan_time_per_plan_s']:.2f}",
            f"{r['plan_time_s']:.2f}",
            f"{r['workers']}, {r['wall_s']:.0f}" if math.isfinite(r.get("wall_s", math.nan)) else "-",
        ]
        for task, one in per_task.items()
        for name, r in one["models"].items()
    ]
    header = ["task", "model", "planner", "successes", "success rate [95% CI]", "subgoals reached", "demonstrator", "s / plan", "plan s / trial", "workers, wall of its last run [s]"]  # fmt: skip
    title = ", ".join(per_task)
    first = next(iter(next(iter(per_task.values()))["models"].values()))
    mode = f"{'MPC' if report['mpc'] else 'open loop'}, protocol {first.get('protocol', 'final')}"
    text = f"# eval-plan: {title} ({mode})\n\n" + markdown_table(header, rows)
    for task, one in per_task.items():
        for pair, t in one.get("paired", {}).items():
            text += (
                f"\nPaired over the same seeds, {task}, {pair}: both {t['both']}, only the first {t['only_a']}, "
                f"only the second {t['only_b']}, neither {t['neither']}; exact McNemar p = {t['p']:.3g}\n"
            )
    for task, one in per_task.items():
        phases = {name: subgoal_phases(r["per_trial"]) for name, r in one["models"].items()}
        if any(phases.values()):
            text += f"\nWhere the planners stop, {task}:\n\n" + phases_table(phases)
    return text


def subgoal_phases(per_trial: list[dict]) -> dict[str, dict]:
    """Where a planner stops, per phase of the planning episode (a subgoal ``grasp+90`` counts to
    ``grasp``), in the order the trials meet them on average: the subgoal states planned (``states``),
    ``reached``, the median distance [m] the plans left to them (``median_distance_m``) and the median
    distance of the farthest object from its subgoal place (``median_object_m``), each None where the rows
    do not say. Empty for trials without subgoals."""
    out: dict[str, dict] = {}
    distances: dict[str, list[float]] = {}
    farthest: dict[str, list[float]] = {}
    places: dict[str, list[int]] = {}  # where in its trial each phase's subgoals come
    for row in per_trial:
        for k, goal in enumerate(row.get("subgoals", [])):
            phase = str(goal.get("phase", f"subgoal {k}")).split("+")[0]
            entry = out.setdefault(
                phase, {"states": 0, "reached": 0, "median_distance_m": None, "median_object_m": None}
            )
            entry["states"] += 1
            entry["reached"] += bool(goal.get("reached"))
            places.setdefault(phase, []).append(k)
            if goal.get("final_distance_m") is not None:
                distances.setdefault(phase, []).append(float(goal["final_distance_m"]))
            if goal.get("object_distance_m") is not None:
                farthest.setdefault(phase, []).append(float(goal["object_distance_m"]))
    for phase, values in distances.items():
        out[phase]["median_distance_m"] = statistics.median(values)
    for phase, values in farthest.items():
        out[phase]["median_object_m"] = statistics.median(values)
    return {p: out[p] for p in sorted(out, key=lambda p: statistics.mean(places[p]))}


def phases_table(per_planner: dict[str, dict[str, dict]]) -> str:
    """:func:`subgoal_phases` of several planners side by side, as Markdown: ``reached/states (median
    distance left; median farthest object)`` per phase (rows, the first planner's order first) and planner
    (columns), each distance where the rows say it."""
    order = list(dict.fromkeys(p for table in per_planner.values() for p in table))
    rows = []
    for phase in order:
        cells = []
        for table in per_planner.values():
            entry = table.get(phase) or {}
            left = [f"{100 * entry['median_distance_m']:.1f} cm"] if entry.get("median_distance_m") is not None else []
            if entry.get("median_object_m") is not None:
                left.append(f"farthest object {100 * entry['median_object_m']:.1f} cm")
            cell = f"{entry['reached']}/{entry['states']}" if entry else "-"
            cells.append(cell + (f" ({'; '.join(left)})" if left else ""))
        rows.append([phase, *cells])
    return markdown_table(["phase: subgoal states reached (median distance left)", *per_planner], rows)


def _inputs(result: dict) -> str:
    planner = result.get("planner", "world model")
    wrist = f", wrist term x{result['wrist_weight']:g}" if result.get("wrist_weight") else ""
    if planner == "world model":
        return ("world model, touch" if result["use_tactile"] else "world model, vision only") + wrist
    return f"{planner} ({result.get('cost', 'latent')} cost{wrist})" if planner == "oracle" else planner + wrist


def plan_plot(report: dict) -> tuple:
    """Bars (one per task and model) with their intervals, for :func:`bar_plot`."""
    per_task = by_task(report)
    several = len(per_task) > 1
    labels, values, intervals = [], [], []
    for task, one in per_task.items():
        for name, r in one["models"].items():
            labels.append(f"{task}/{name}" if several else name)
            values.append(r["success_rate"])
            intervals.append(tuple(r["ci95"]))
    return labels, values, intervals, f"{', '.join(per_task)}: success rate", 1.0
