"""Join ``vtdata eval-plan`` reports run over different seed ranges, then pair the planners over the seeds they share.

Usage:
    python scripts/pair_reports.py LABEL=REPORT[,REPORT...] LABEL=REPORT[,REPORT...] ... [--json OUT]

Each ``LABEL=`` names one planner: the reports after it (each one planner, or a planner picked with
``REPORT:NAME``) are joined over their seeds. They must be of the same task, protocol, cost, wrist weight and
dataset, and of the same evaluation settings but the first seed (where both reports keep their ``settings``),
with no seed twice (the checks name what differs; a field missing from an older report is not compared, with a
warning). Prints each planner's successes with the Wilson
95 % interval and subgoal rate, every pair's exact McNemar test over the seeds both were run on, and where
each planner stops: per phase of the task's planning episode (a subgoal ``grasp+90`` counts to ``grasp``),
the subgoal states reached of those planned and the median distance left [cm], as Markdown.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vtdata.eval.report import markdown_table, mcnemar, phases_table, subgoal_phases, wilson_interval

SAME = ("protocol", "cost", "wrist_weight", "dataset")  # model fields that must agree within one label
JOINABLE = ("seed",)  # the evaluation settings that may differ within one label (each report its own seeds)


def _model(spec: str) -> tuple[str, dict, str]:
    """(task, the model's entry, where it came from) of ``REPORT`` or ``REPORT:NAME``."""
    path, _, name = spec.partition(":")
    report = json.loads(Path(path).read_text())
    models = report["models"]
    if not name:
        if len(models) != 1:
            raise SystemExit(f"{path} holds {len(models)} planners; pick one: {path}:NAME, NAME one of {list(models)}")
        name = next(iter(models))
    if name not in models:
        raise SystemExit(f"{path} has no planner {name!r}. Available: {', '.join(models)}")
    return report["task"], models[name], f"{path}:{name}"


def join(label: str, specs: list[str]) -> tuple[str, dict[int, dict]]:
    """The task and the per-seed trial rows of one planner over all its reports."""
    rows: dict[int, dict] = {}
    first: dict | None = None
    origin = ""
    for spec in specs:
        this_task, model, where = _model(spec)
        fields = {"task": this_task, **{k: model.get(k) for k in SAME}}
        settings = model.get("settings")  # every evaluation setting (older reports lack it)
        fields["settings"] = None if settings is None else {k: v for k, v in settings.items() if k not in JOINABLE}
        if first is None:
            first, origin = fields, where
        else:
            # a field an older report lacks (reports began to name the wrist weight in 8d2c7bf) is not compared
            missing = [k for k in fields if (fields[k] is None) != (first[k] is None)]
            for key in missing:
                print(f"warning: {label}: {key} is missing from {where if fields[key] is None else origin}; "
                      "not compared", file=sys.stderr)  # fmt: skip
            diff = {k: (first[k], fields[k]) for k in fields if k not in missing and fields[k] != first[k]}
            if "settings" in diff:  # name the settings that differ, not the whole of both
                a, b = diff.pop("settings")
                diff.update({f"settings.{k}": (a.get(k), b.get(k)) for k in sorted(a.keys() | b.keys())
                             if a.get(k) != b.get(k)})  # fmt: skip
            if diff:
                raise SystemExit(f"{label}: {where} differs from {origin} in {diff}")
        for row in model["per_trial"]:
            if row["seed"] in rows:
                raise SystemExit(f"{label}: seed {row['seed']} is in two of its reports ({where} and another)")
            rows[row["seed"]] = row
    assert first is not None
    return first["task"], rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("planners", nargs="+", help="LABEL=REPORT[,REPORT...]")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args()
    joined: dict[str, dict[int, dict]] = {}
    tasks = set()
    for item in args.planners:
        label, sep, specs = item.partition("=")
        if not sep or not specs:
            raise SystemExit(f"{item!r}: expected LABEL=REPORT[,REPORT...]")
        task, joined[label] = join(label, specs.split(","))
        tasks.add(task)
    if len(tasks) > 1:
        raise SystemExit(f"the reports are of several tasks: {sorted(tasks)}")
    out: dict = {"task": tasks.pop(), "planners": {}, "pairs": []}
    rows = []
    for label, trials in joined.items():
        wins = sum(r["success"] for r in trials.values())
        lo, hi = wilson_interval(wins, len(trials))
        reached = sum(r["subgoals_reached"] for r in trials.values())
        total = sum(len(r["subgoals"]) for r in trials.values())
        seeds = sorted(trials)
        out["planners"][label] = {"successes": wins, "trials": len(trials), "ci95": [lo, hi], "seeds": seeds,
                                  "subgoal_rate": reached / total if total else None}  # fmt: skip
        rows.append([label, f"{wins}/{len(trials)}", f"{wins / len(trials):.2f} [{lo:.2f}, {hi:.2f}]",
                     f"{reached / total:.2f}" if total else "-", f"{seeds[0]}-{seeds[-1]}"])  # fmt: skip
    print(f"# {out['task']}\n")
    print(markdown_table(["planner", "successes", "rate [Wilson 95 %]", "subgoal states", "seeds"], rows))
    pair_rows = []
    for a, b in itertools.combinations(joined, 2):
        common = sorted(set(joined[a]) & set(joined[b]))
        if not common:
            continue
        test = mcnemar([joined[a][s]["success"] for s in common], [joined[b][s]["success"] for s in common])
        out["pairs"].append({"a": a, "b": b, "seeds": len(common), **test})
        pair_rows.append([f"{a} vs {b}", str(len(common)), str(test["both"]), str(test["only_a"]),
                          str(test["only_b"]), str(test["neither"]), f"{test['p']:.3g}"])  # fmt: skip
    if pair_rows:
        print()
        print(markdown_table(["pair", "seeds", "both", "only first", "only second", "neither", "exact McNemar p"],
                             pair_rows))  # fmt: skip
    per_phase = {label: subgoal_phases(list(trials.values())) for label, trials in joined.items()}
    out["phases"] = per_phase
    print()
    print(phases_table(per_phase))
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
