"""``scripts/pair_reports.py``: reports over different seed ranges joined per planner, then paired by seed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "pair_reports.py"


def _report(path: Path, name: str, outcomes: dict[int, bool], wrist_weight: float = 3.0) -> str:
    trials = [{"seed": s, "success": ok, "subgoals": [{}, {}], "subgoals_reached": 2 if ok else 1}
              for s, ok in outcomes.items()]  # fmt: skip
    model = {"protocol": "paper", "cost": "latent", "wrist_weight": wrist_weight, "dataset": "d", "per_trial": trials}
    path.write_text(json.dumps({"task": "push", "models": {name: model}}))
    return str(path)


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)


def test_joined_reports_are_paired_over_their_shared_seeds(tmp_path: Path) -> None:
    # a: wins 0-5 of seeds 0-9 in two reports; b: wins nothing, seeds 0-7 only
    a1 = _report(tmp_path / "a1.json", "vt", {s: s < 4 for s in range(5)})
    a2 = _report(tmp_path / "a2.json", "vt", {s: s == 5 for s in range(5, 10)})
    b = _report(tmp_path / "b.json", "copy-last", {s: False for s in range(8)})
    out = tmp_path / "pairs.json"
    done = _run(f"vt={a1},{a2}", f"floor={b}", "--json", str(out))
    assert done.returncode == 0, done.stderr
    figures = json.loads(out.read_text())
    assert figures["planners"]["vt"]["successes"] == 5 and figures["planners"]["vt"]["trials"] == 10
    assert figures["planners"]["vt"]["subgoal_rate"] == pytest.approx(15 / 20)
    (pair,) = figures["pairs"]
    assert (pair["seeds"], pair["only_a"], pair["only_b"], pair["neither"]) == (8, 5, 0, 3)
    assert pair["p"] == pytest.approx(2 / 2**5)
    assert "| vt | 5/10 |" in done.stdout


def test_reports_that_disagree_or_overlap_are_refused(tmp_path: Path) -> None:
    a = _report(tmp_path / "a.json", "vt", {0: True, 1: False})
    other_weight = _report(tmp_path / "w.json", "vt", {2: True}, wrist_weight=0.0)
    done = _run(f"vt={a},{other_weight}")
    assert done.returncode != 0 and "wrist_weight" in done.stderr
    older = tmp_path / "older.json"  # a report from before reports named the wrist weight
    report = json.loads(Path(other_weight).read_text())
    del report["models"]["vt"]["wrist_weight"]
    older.write_text(json.dumps(report))
    done = _run(f"vt={a},{older}")
    assert done.returncode == 0 and "wrist_weight is missing" in done.stderr
    # reports that keep their settings: another first seed joins, another object tolerance does not
    settings = {"task": "push", "seed": 10000, "object_tolerance": 0.02, "cem": {"population": 36}}
    kept = []
    for name, seeds, changed in (("s1", {0: True}, {}), ("s2", {1: False}, {"seed": 10001}),
                                 ("s3", {2: True}, {"object_tolerance": 0.01})):  # fmt: skip
        path = Path(_report(tmp_path / f"{name}.json", "vt", seeds))
        report = json.loads(path.read_text())
        report["models"]["vt"]["settings"] = {**settings, **changed}
        path.write_text(json.dumps(report))
        kept.append(str(path))
    assert _run(f"vt={kept[0]},{kept[1]}").returncode == 0
    done = _run(f"vt={kept[0]},{kept[2]}")
    assert done.returncode != 0 and "settings.object_tolerance': (0.02, 0.01)" in done.stderr
    assert "settings.cem" not in done.stderr  # only what differs is named
    done = _run(f"vt={a},{a}")
    assert done.returncode != 0 and "seed 0" in done.stderr
    done = _run(f"vt={a}:oracle")
    assert done.returncode != 0 and "Available: vt" in done.stderr


def test_phases_count_each_planners_subgoal_states_in_trial_order(tmp_path: Path) -> None:
    def goal(phase: str, reached: bool, cm: float, object_cm: float | None = None) -> dict:
        row = {"phase": phase, "reached": reached, "final_distance_m": cm / 100}
        return row if object_cm is None else {**row, "object_distance_m": object_cm / 100}

    trials = [  # the first trial has no "align": ordered by mean place in the trials, not by first sight
        {"seed": 0, "success": True, "subgoals_reached": 2,
         "subgoals": [goal("grasp", True, 1), goal("place+60", True, 1, object_cm=0.5)]},
        {"seed": 1, "success": False, "subgoals_reached": 1,
         "subgoals": [goal("grasp", True, 3), goal("align", False, 12), goal("align+30", False, 2), goal("place", False, 20)]},
    ]  # fmt: skip
    model = {"protocol": "paper", "cost": "latent", "wrist_weight": 3.0, "dataset": "d", "per_trial": trials}
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"task": "stack_cubes", "models": {"oracle": model}}))
    out = tmp_path / "pairs.json"
    done = _run(f"oracle={path}", "--json", str(out))
    assert done.returncode == 0, done.stderr
    table = json.loads(out.read_text())["phases"]["oracle"]
    assert list(table) == ["grasp", "align", "place"]
    assert [(t["states"], t["reached"]) for t in table.values()] == [(2, 2), (2, 0), (2, 1)]
    assert table["grasp"]["median_distance_m"] == pytest.approx(0.02)
    assert table["align"]["median_distance_m"] == pytest.approx(0.07)
    assert "| align | 0/2 (7.0 cm) |" in done.stdout and "exact McNemar" not in done.stdout
    assert table["place"]["median_object_m"] == pytest.approx(0.005) and table["grasp"]["median_object_m"] is None
    assert "| place | 1/2 (10.5 cm; farthest object 0.5 cm) |" in done.stdout  # where the rows say it
