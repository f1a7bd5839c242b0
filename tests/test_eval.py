"""Evaluation end to end: the camera projection, and eval-plan / eval-rollouts on tiny models."""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

from vtdata.cli import main as cli_main
from vtdata.collect.record import RecordConfig, record
from vtdata.eval.report import wilson_interval


def test_projection_matches_the_rendered_camera():
    """A red sphere placed at a world point renders where `project` says it does."""
    import mujoco

    from teleop.camera import SceneCamera, project
    from teleop.scene import SCENE_CAMERA, SCENE_FOVY, add_workspace

    spec = mujoco.MjSpec()
    pos, target = (1.1, -0.55, 0.7), (0.45, 0.0, 0.2)
    add_workspace(spec, pos, target)
    point = np.array([0.35, 0.12, 0.3])
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01, 0, 0], pos=point, rgba=[1, 0, 0, 1])
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    camera = SceneCamera(model, SCENE_CAMERA, 192, 320)
    image = camera.render(data)
    camera.close()
    red = (image[..., 0] > 150) & (image[..., 1] < 60) & (image[..., 2] < 60)
    rows, cols = np.nonzero(red)
    assert len(rows) > 3
    u, v = project(point, pos, target, SCENE_FOVY, 192, 320)
    assert abs(cols.mean() + 0.5 - u) < 1.5 and abs(rows.mean() + 0.5 - v) < 1.5


def _rows(rrd: Path) -> Counter:
    import rerun.chunk as rrc

    rows: Counter = Counter()
    for chunk in rrc.RrdReader(rrd).store().stream():
        rows[chunk.entity_path] += chunk.num_rows
    return rows


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """A 3-episode push dataset, its encoders and cache, a tiny VT-WM and a tiny V-WM."""
    root = tmp_path_factory.mktemp("eval")
    data = root / "push"
    record(RecordConfig(task="push", episodes=3, out=data, seed=2, failure_rate=0.0, max_seconds=3.0), progress=False)
    assert cli_main(["train-encoder", str(data), "--steps", "30"]) == 0
    assert cli_main(["encode", str(data)]) == 0
    for name, extra in (("vt", []), ("v", ["--no-tactile"])):
        argv = ["train-wm", "--dataset", str(data), "--out", str(root / name), "--steps", "8", "--batch-size", "2"]
        assert cli_main([*argv, *extra]) == 0
    return {"data": data, "vt": root / "vt" / "ckpt.pt", "v": root / "v" / "ckpt.pt", "root": root}


def test_eval_plan_runs_both_models_and_writes_a_valid_report(runs, capsys):
    out = runs["root"] / "plan" / "report.json"
    argv = ["eval-plan", "--task", "push", "--checkpoint", str(runs["vt"]), str(runs["v"]), "--out", str(out)]
    small = ["--trials", "2", "--attempts", "2", "--population", "8", "--iterations", "2", "--horizon", "3"]
    small += ["--protocol", "final", "--max-demo-seconds", "2"]
    rrd = runs["root"] / "plan" / "plans.rrd"
    assert cli_main([*argv, *small, "--save", str(rrd)]) == 0
    report = json.loads(out.read_text())
    assert {"task", "trials", "success_rate", "ci95", "plan_time_s"} <= set(report)
    assert report["task"] == "push" and report["trials"] == 2 and set(report["success_rate"]) == {"vt", "v"}
    for name, model in report["models"].items():
        lo, hi = report["ci95"][name]
        assert 0.0 <= lo <= report["success_rate"][name] <= hi <= 1.0
        assert len(model["per_trial"]) == 2 and report["plan_time_s"][name] > 0
        assert model["demo_successes"] == sum(t["demo_success"] for t in model["per_trial"])  # the goals' ceiling
        for trial in model["per_trial"]:
            (goal,) = trial["subgoals"]  # the final protocol: one goal
            assert 1 <= goal["calls"] <= 2 and trial["plans"] == goal["calls"]  # open loop: one plan per call
            assert goal["reached"] or goal["calls"] == 2  # an unreached goal used every call
            wrist, farthest = goal["wrist_distance_m"], goal["object_distance_m"]  # what the reached test read
            assert goal["object_tolerance_m"] == 0.02  # no hand lets go here: the default everywhere
            assert goal["reached"] == (wrist <= 0.03 and farthest <= goal["object_tolerance_m"])
            assert wrist + farthest <= goal["final_distance_m"] + 1e-9  # the privileged distance sums them all
    assert report["models"]["vt"]["use_tactile"] and not report["models"]["v"]["use_tactile"]
    settings = report["models"]["vt"]["settings"]  # every setting the rows depend on, for the record
    assert settings["protocol"] == "final" and settings["cem"]["population"] == 8 and settings["attempts"] == 2
    assert settings["object_tolerance"] == 0.02 and "checkpoint" not in settings and "workers" not in settings
    assert "| push | vt | world model, touch |" in out.with_suffix(".md").read_text()
    assert "| demonstrator |" in out.with_suffix(".md").read_text()
    assert out.with_suffix(".png").stat().st_size > 1000
    rows = _rows(rrd)  # each trial's first plan, imagined beside executed (3 steps x 2 trials)
    assert rows["/rollout/vt/predicted"] == rows["/rollout/vt/real"] == rows["/rollout/v/predicted"] == 6
    # MPC replans after every executed step
    mpc = runs["root"] / "plan" / "mpc.json"
    mpc_argv = ["eval-plan", "--task", "push", "--checkpoint", str(runs["v"]), "--out", str(mpc), "--mpc"]
    assert cli_main([*mpc_argv, *small[:2], "--attempts", "1", *small[4:]]) == 0
    # the floors plan through the same dataset: copy-last and random, in one report with a paired test
    floors = runs["root"] / "plan" / "floors.json"
    argv = ["eval-plan", "--task", "push", "--checkpoint", "copy-last", "random", "--dataset", str(runs["data"])]
    assert cli_main([*argv, "--out", str(floors), *small]) == 0
    report = json.loads(floors.read_text())
    assert set(report["models"]) == {"copy-last", "random"} and "copy-last vs random" in report["paired"]
    assert report["models"]["random"]["planner"] == "random"
    assert cli_main([*argv, "--out", str(floors), *small, "--cost", "privileged"]) == 2  # a world model's cost only
    assert cli_main(["eval-plan", "--task", "push", "--checkpoint", "oracle"]) == 2  # needs --dataset
    trials = json.loads(mpc.read_text())["models"]["v"]["per_trial"]
    assert all(t["plans"] == 3 for t in trials)
    capsys.readouterr()
    assert cli_main(["eval-plan", "--task", "fly", "--checkpoint", str(runs["v"])]) == 2
    assert "push" in capsys.readouterr().err  # lists the valid tasks
    assert cli_main(["eval-plan", "--task", "push", "--checkpoint", str(runs["root"] / "none.pt")]) == 2
    assert "train-wm" in capsys.readouterr().err


def test_the_wrist_term_reaches_every_planner_and_is_named_in_the_report(runs):
    """--wrist-weight: copy-last (whose latent cost is flat) then heads for the goal's wrist; a world model takes it too."""
    small = ["--trials", "2", "--attempts", "1", "--population", "16", "--iterations", "3", "--horizon", "3"]
    small += ["--protocol", "final", "--max-demo-seconds", "2", "--dataset", str(runs["data"])]
    ends = {}
    for weight in ("0", "3"):
        out = runs["root"] / "wrist" / f"copy-{weight}.json"
        argv = ["eval-plan", "--task", "push", "--checkpoint", "copy-last", *small, "--wrist-weight", weight]
        assert cli_main([*argv, "--out", str(out)]) == 0
        model = json.loads(out.read_text())["models"]["copy-last"]
        assert model["wrist_weight"] == float(weight)
        ends[weight] = np.mean([t["subgoals"][0]["final_distance_m"] for t in model["per_trial"]])
    assert ends["3"] < ends["0"], ends  # the same seeds and goals: the wrist term moves the wrist to the goal's
    assert "| copy-last, wrist term x3 |" in out.with_suffix(".md").read_text()
    out = runs["root"] / "wrist" / "vt.json"
    argv = ["eval-plan", "--task", "push", "--checkpoint", str(runs["vt"]), *small, "--wrist-weight", "1"]
    assert cli_main([*argv, "--out", str(out)]) == 0
    assert "| world model, touch, wrist term x1 |" in out.with_suffix(".md").read_text()


def spy_on_cem_spreads(monkeypatch) -> list[tuple[float, float]]:
    """The (init_std, bound) of every CEM call the planners make from now on, in order."""
    from vtdata.eval import planners

    seen: list[tuple[float, float]] = []
    real_cem = planners.cem

    def spy(cost, dim, cfg, mean):
        seen.append((cfg.init_std, cfg.bound))
        return real_cem(cost, dim, cfg, mean)

    monkeypatch.setattr(planners, "cem", spy)
    return seen


def test_first_spread_widens_cem_for_the_first_subgoal_alone(runs, monkeypatch):
    """--first-spread 2: the first subgoal's CEM calls start from twice the spread and clip, every later
    subgoal's from the config's own; a plan drawn with twice both is exactly twice the plan."""
    from vtdata.errors import VtdataError
    from vtdata.eval import planners
    from vtdata.eval.plan_config import PlanEvalConfig
    from vtwm.cem import ActionScale, CEMConfig

    scale = ActionScale(np.full(3, 0.02, np.float32), np.full(3, 0.1, np.float32))
    random = planners.RandomPlanner(scale, CEMConfig(init_std=1.0, bound=1.5))
    obs = planners.Observation(torch.zeros(1, 2, 3), None, torch.zeros(0, 3, 8))
    one, two = (random.plan(obs, None, 6, seed=5, spread=f).actions for f in (1.0, 2.0))  # type: ignore[arg-type]
    torch.testing.assert_close(two, 2 * one)
    assert one.abs().max() == 1.5 and two.abs().max() == 3.0  # the clip scales too
    seen = spy_on_cem_spreads(monkeypatch)
    out = runs["root"] / "first" / "copy.json"
    argv = ["eval-plan", "--task", "push", "--checkpoint", "copy-last", "--dataset", str(runs["data"])]
    small = ["--trials", "1", "--attempts", "1", "--population", "8", "--iterations", "2", "--horizon", "3"]
    small += ["--init-std", "0.5", "--bound", "1"]  # the paper protocol: push has several subgoals
    assert cli_main([*argv, *small, "--first-spread", "2", "--out", str(out)]) == 0
    (trial,) = json.loads(out.read_text())["models"]["copy-last"]["per_trial"]
    assert len(trial["subgoals"]) >= 2 and trial["plans"] == len(seen) == len(trial["subgoals"])  # one per subgoal
    assert seen == [(1.0, 2.0)] + [(0.5, 1.0)] * (len(seen) - 1)
    with pytest.raises(VtdataError, match="--first-spread must be > 0"):
        PlanEvalConfig(first_spread=0.0)
    with pytest.raises(VtdataError, match=r"--first-spread 0.01 gives the first subgoal: .*min_std"):
        PlanEvalConfig(first_spread=0.01)  # a spread under CEM's min_std, refused before the first trial


def test_phase_subgoals_plan_through_every_phase_end_of_the_demonstrator(runs):
    """--phase-subgoals: a trial plans through a subgoal at each phase end of the demonstrator, the
    protocol's own among them in their order; refused where the goals do not come from the demonstrator."""
    from vtdata.errors import VtdataError
    from vtdata.eval.plan_config import PlanEvalConfig

    argv = ["eval-plan", "--task", "push", "--checkpoint", "copy-last", "--dataset", str(runs["data"])]
    small = ["--trials", "1", "--attempts", "1", "--population", "6", "--iterations", "1", "--horizon", "2"]
    phases = {}
    for name, extra in (("paper", []), ("phases", ["--phase-subgoals"])):
        out = runs["root"] / "phase-subgoals" / f"{name}.json"
        assert cli_main([*argv, *small, *extra, "--out", str(out)]) == 0
        (trial,) = json.loads(out.read_text())["models"]["copy-last"]["per_trial"]
        phases[name] = [s["phase"] for s in trial["subgoals"]]
    assert len(phases["phases"]) > len(phases["paper"]) and len(set(phases["phases"])) == len(phases["phases"])
    assert [p for p in phases["phases"] if p in phases["paper"]] == phases["paper"]  # the protocol's, in order
    assert phases["phases"][-1] == phases["paper"][-1]  # and nothing after its last
    with pytest.raises(VtdataError, match=r"--phase-subgoals .* needs --goal demo and --protocol paper"):
        PlanEvalConfig(phase_subgoals=True, protocol="final")


def test_object_tolerance_decides_when_a_subgoal_is_reached(runs, monkeypatch):
    """--object-tolerance: an object 1.5 cm from its subgoal place counts as there under the default 2 cm
    and not under 1 cm (the wrist still within 3 cm); eval-plan asks every subgoal's test with it."""
    from types import SimpleNamespace

    from vtdata.errors import VtdataError
    from vtdata.eval import plan, planners
    from vtdata.eval.plan_config import PlanEvalConfig

    objects = np.array([[0.4, 0.0, 0.1], [0.5, 0.1, 0.1]])
    goal = planners.Goal(torch.zeros(1, 2), np.zeros(3), objects)
    pose = np.tile(np.array([0, 0, 0, 1.0, 0, 0, 0]), (2, 1))  # 7 numbers per object: position, quaternion
    moved = objects + np.array([[0.015, 0.0, 0.0], [0.0, 0.0, 0.0]])
    frame = SimpleNamespace(wrist_pos=np.array([0.0, 0.02, 0.0]), env_state=np.hstack([moved, pose[:, 3:]]).ravel())
    assert planners.reached(frame, goal) and not planners.reached(frame, goal, 0.01)  # type: ignore[arg-type]
    assert planners.goal_gaps(frame, goal) == pytest.approx((0.02, 0.015))  # type: ignore[arg-type]
    frame.wrist_pos = np.array([0.0, 0.04, 0.0])  # the wrist too far: not reached, whatever the objects
    assert not planners.reached(frame, goal, 1.0)  # type: ignore[arg-type]
    asked = []

    def spy(frame, goal, object_tolerance=planners.OBJECT_REACHED):
        asked.append(object_tolerance)
        return planners.reached(frame, goal, object_tolerance)

    monkeypatch.setattr(plan, "reached", spy)
    out = runs["root"] / "tolerance" / "copy.json"
    argv = ["eval-plan", "--task", "push", "--checkpoint", "copy-last", "--dataset", str(runs["data"])]
    small = ["--trials", "1", "--attempts", "1", "--population", "8", "--iterations", "2", "--horizon", "3"]
    assert cli_main([*argv, *small, "--object-tolerance", "0.01", "--out", str(out)]) == 0
    assert asked and set(asked) == {0.01}
    with pytest.raises(VtdataError, match=r"--object-tolerance must be > 0 \[m\] \(the default: 0.02\)"):
        PlanEvalConfig(object_tolerance=-0.01)


def test_place_tolerance_holds_only_the_subgoals_after_which_the_closed_hand_opens():
    """--place-tolerance: a subgoal with the hand closed and the next one's opened at least 0.2 is a
    placement and gets the place tolerance; closing, holding, a hand already half open and the last
    subgoal keep the object tolerance."""
    from vtdata.errors import VtdataError
    from vtdata.eval.plan_config import PlanEvalConfig
    from vtdata.eval.planners import object_tolerances

    hands = [0.0, 1.0, 1.0, 0.6, 0.0, 1.0, 0.9, 1.0]  # open, grasp, hold, let go, open, grasp, ..., last
    assert object_tolerances(hands, 0.02) == [0.02] * len(hands)  # no place tolerance: the default everywhere
    assert object_tolerances(hands, 0.02, 0.005) == [0.02, 0.02, 0.005, 0.02, 0.02, 0.02, 0.02, 0.02]
    assert object_tolerances([1.0, 0.85, 0.0], 0.03, 0.01) == [0.03, 0.01, 0.03]  # 0.15 less is no letting go
    assert object_tolerances([], 0.02, 0.01) == []
    with pytest.raises(VtdataError, match=r"--place-tolerance must be > 0 \[m\]"):
        PlanEvalConfig(place_tolerance=0.0)


def test_grasp_and_release_spreads_narrow_cem_where_the_hand_closes_and_opens(runs, monkeypatch):
    """--grasp-spread / --release-spread: a subgoal on the way to which the hand closes by at least 0.2 to
    0.8 or more is a grasp, one where a hand closed 0.8 or more opens by at least 0.2 a release; their CEM
    calls start from that factor on the spread and clip, on top of the first subgoal's."""
    from vtdata.errors import VtdataError
    from vtdata.eval import plan as plan_module
    from vtdata.eval import planners
    from vtdata.eval.plan_config import PlanEvalConfig

    assert planners.hand_moves([0.0, 1.0, 1.0, 0.0, 0.9, 0.7], 0.0) == [0, 1, 0, -1, 1, -1]
    assert planners.hand_moves([1.0, 1.0], 0.0) == [1, 0]  # closed on the way to the first
    assert planners.hand_moves([1.0, 0.5], 0.9) == [0, -1]  # started with it closed: held, then let go
    assert planners.hand_moves([0.7, 0.85, 0.7], 0.6) == [0, 0, 0]  # 0.7 is not closed; 0.15 is no grasp, no release
    assert planners.hand_moves([], 0.0) == []
    seen = spy_on_cem_spreads(monkeypatch)
    moves = []  # what the hand does on the way to each subgoal, as the trial judged it

    def judged(subgoal_hands, start_hand):
        moves.extend(planners.hand_moves(subgoal_hands, start_hand))
        return moves

    monkeypatch.setattr(plan_module, "hand_moves", judged)
    out = runs["root"] / "grasp" / "copy.json"
    argv = ["eval-plan", "--task", "stack_cubes", "--checkpoint", "copy-last", "--dataset", str(runs["data"])]
    small = ["--trials", "1", "--attempts", "1", "--population", "8", "--iterations", "2", "--horizon", "3"]
    small += ["--phase-subgoals", "--subgoals", "lift", "release", "--first-spread", "2"]
    assert cli_main([*argv, *small, "--grasp-spread", "0.5", "--release-spread", "0.25", "--out", str(out)]) == 0
    (trial,) = json.loads(out.read_text())["models"]["copy-last"]["per_trial"]
    phases = ["approach", "descend", "grasp", "lift", "carry", "align", "lower", "release"]
    assert [s["phase"] for s in trial["subgoals"]] == phases and len(seen) == len(phases)  # one call each
    assert moves == [0, 0, 1, 0, 0, 0, 0, -1]  # the hand closes at the grasp and opens at the release
    assert seen == [(2.0, 4.0), (1.0, 2.0), (0.5, 1.0), *[(1.0, 2.0)] * 4, (0.25, 0.5)]
    for flag in ("grasp_spread", "release_spread"):
        with pytest.raises(VtdataError, match=f"--{flag.replace('_', '-')} must be > 0"):
            PlanEvalConfig(**{flag: -1.0})
    with pytest.raises(VtdataError, match=r"--grasp-spread 0.01 gives a grasp's subgoal: .*min_std"):
        PlanEvalConfig(grasp_spread=0.01)
    with pytest.raises(VtdataError, match=r"--release-spread 0.01 gives a release's subgoal: .*min_std"):
        PlanEvalConfig(release_spread=0.01)


def test_the_touch_cost_plans_with_a_model_that_imagines_touch_only(runs, capsys):
    out = runs["root"] / "touch" / "report.json"
    small = ["--trials", "1", "--attempts", "1", "--population", "8", "--iterations", "2", "--horizon", "3"]
    small += ["--protocol", "final", "--max-demo-seconds", "2", "--cost", "latent+touch", "--touch-weight", "2"]
    assert cli_main(["eval-plan", "--task", "push", "--checkpoint", str(runs["vt"]), "--out", str(out), *small]) == 0
    (trial,) = json.loads(out.read_text())["models"]["vt"]["per_trial"]
    assert np.isfinite(trial["final_cost"]) and trial["plans"] == 1
    capsys.readouterr()
    for spec in (str(runs["v"]), "copy-last"):
        argv = ["eval-plan", "--task", "push", "--checkpoint", spec, "--dataset", str(runs["data"]), *small]
        assert cli_main([*argv, "--out", str(out.with_name(f"{Path(spec).stem}.json"))]) == 2, spec
        assert "only a world model with a tactile stream (VT-WM) or the oracle" in capsys.readouterr().err
    # the oracle feels its candidates' fingertips through the dataset's tactile encoders
    argv = ["eval-plan", "--task", "push", "--checkpoint", "oracle", "--dataset", str(runs["data"]), *small]
    assert cli_main([*argv, "--out", str(out.with_name("oracle.json"))]) == 0
    oracle = json.loads(out.with_name("oracle.json").read_text())["models"]["oracle"]
    assert oracle["cost"] == "latent+touch" and np.isfinite(oracle["per_trial"][0]["final_cost"])
    assert (
        cli_main(["eval-plan", "--task", "push", "--checkpoint", str(runs["vt"]), *small, "--touch-weight", "0"]) == 2
    )


def test_the_oracles_touch_cost_adds_the_distance_to_the_goals_touch(runs):
    """Under latent+touch the oracle's candidates cost their latent cost plus the weighted distance of
    their fingertip latents to the goal's: never less, and more the further the goal's touch is."""
    from teleop.env import SimEnv
    from vtdata.dataset.reader import VtDataset
    from vtdata.eval.plan import PlanEvalConfig, make_planner, oracle_encoder
    from vtdata.eval.planners import Goal, Observation
    from vtdata.learning.cache import load_caches
    from vtwm.cem import ActionScale, CEMConfig, touch_balance

    root = runs["data"]
    live = oracle_encoder(root, touch=True)
    env = SimEnv("push", VtDataset(root).env_config(render_tactile=True))
    frame = env.reset(3)
    goal = Goal.of_frame(live.encode_scene(frame.scene), frame)
    goal.touch = live.encode_touch(frame)
    obs = Observation(torch.zeros(0), None, torch.zeros(0), env.snapshot())
    scale = ActionScale.from_chunks(np.concatenate(load_caches([root], use_tactile=False).actions))
    cem = CEMConfig(population=4, iterations=1, horizon=2, elites=2)
    plan = torch.randn(4, 2, 7, generator=torch.Generator().manual_seed(0))
    costs = {}
    for cost, weight in (("latent", 1.0), ("latent+touch", 1.0), ("latent+touch", 3.0)):
        cfg = PlanEvalConfig(task="push", cem=cem, cost=cost, touch_weight=weight)
        planner = make_planner("oracle", cfg, root, scale, live=live)
        costs[cost, weight] = planner.batched_cost(obs, goal)(plan)
        far = dataclasses.replace(goal, touch=goal.touch + 1.0)
        costs[cost, weight, "far"] = planner.batched_cost(obs, far)(plan)
        planner.close()
    env.close()
    seen = costs["latent", 1.0]
    assert torch.allclose(costs["latent", 1.0, "far"], seen)  # the latent cost does not read touch
    for weight in (1.0, 3.0):
        felt, far = costs["latent+touch", weight] - seen, costs["latent+touch", weight, "far"] - seen
        assert (felt >= -1e-5).all() and (far > felt).all()
        balance = touch_balance(goal.latent, goal.touch, weight)
        # the goal's touch moved by 1 per element: the touch term can grow by at most that much
        assert (far - felt <= balance * goal.touch.numel() ** 0.5 + 1e-3).all()
    assert (costs["latent+touch", 3.0, "far"] - seen > costs["latent+touch", 1.0, "far"] - seen).all()


TIMINGS = ("plan_time_s", "plan_time_per_plan_s", "wall_s")


def _untimed(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMINGS} for r in rows]


def test_eval_plan_trials_in_two_processes_give_the_rows_of_one(runs):
    from vtdata.eval.plan_config import PlanEvalConfig
    from vtdata.eval.trials import evaluate_plans
    from vtwm.cem import CEMConfig

    cem = CEMConfig(population=8, iterations=2, horizon=3)
    base = {"task": "push", "trials": 3, "attempts": 1, "protocol": "final", "max_demo_seconds": 2.0, "cem": cem}
    one = evaluate_plans(runs["vt"], PlanEvalConfig(**base), progress=False)
    two = evaluate_plans(runs["vt"], PlanEvalConfig(**base, workers=2), progress=False)
    assert len(one["per_trial"]) == 3 and two["workers"] == 2
    assert _untimed(two["per_trial"]) == _untimed(one["per_trial"])
    assert {k: v for k, v in two.items() if k not in (*TIMINGS, "per_trial", "workers")} == {
        k: v for k, v in one.items() if k not in (*TIMINGS, "per_trial", "workers")
    }


def test_a_killed_evaluation_keeps_its_finished_trials_and_runs_only_the_rest(runs, tmp_path):
    from vtdata.errors import VtdataError
    from vtdata.eval.plan_config import PlanEvalConfig
    from vtdata.eval.trials import evaluate_plans
    from vtwm.cem import CEMConfig

    cem = CEMConfig(population=8, iterations=2, horizon=3)
    base = {"task": "push", "attempts": 1, "protocol": "final", "max_demo_seconds": 2.0, "cem": cem}
    log = tmp_path / "vt.trials.jsonl"
    first = evaluate_plans(runs["vt"], PlanEvalConfig(**base, trials=2), progress=False, log=log)
    with log.open("a") as f:
        f.write('{"trial": 2, "row": {"seed": 10')  # the line a kill cut short
    # the same evaluation with a third trial: the two finished ones are read back, not run again
    both = evaluate_plans(runs["vt"], PlanEvalConfig(**base, trials=3, workers=2), progress=False, log=log)
    assert both["per_trial"][:2] == first["per_trial"]  # timings included: not rerun
    fresh = evaluate_plans(runs["vt"], PlanEvalConfig(**base, trials=3), progress=False)
    assert _untimed(both["per_trial"]) == _untimed(fresh["per_trial"])
    assert len(log.read_text().splitlines()) == 1 + 3  # the header and the trials, the cut line dropped
    with pytest.raises(VtdataError, match="differs in: attempts"):  # trials of another evaluation are not mixed in
        evaluate_plans(runs["vt"], PlanEvalConfig(**{**base, "attempts": 2}, trials=3), progress=False, log=log)
    # a log begun before a setting existed: its header lacks it, which stands for the setting's default
    lines = log.read_text().splitlines()
    header = json.loads(lines[0])
    del header["header"]["cem"]["hand_constant"], header["header"]["subgoal_every"], header["header"]["contact"]
    log.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    older = evaluate_plans(runs["vt"], PlanEvalConfig(**base, trials=3), progress=False, log=log)
    assert older["per_trial"] == both["per_trial"]  # read back, not run again
    with pytest.raises(VtdataError, match="differs in: cem"):  # not the default: those trials did not run so
        constant = dataclasses.replace(cem, hand_constant=True)
        evaluate_plans(runs["vt"], PlanEvalConfig(**{**base, "cem": constant}, trials=3), progress=False, log=log)
    header["header"]["contact"] = {"friction_cone": "elliptic", "impratio": 10.0}  # run under other physics
    log.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    with pytest.raises(VtdataError, match="differs in: contact"):
        evaluate_plans(runs["vt"], PlanEvalConfig(**base, trials=3), progress=False, log=log)
    restart = evaluate_plans(runs["vt"], PlanEvalConfig(**base, trials=1), progress=False, log=log, resume=False)
    assert restart["per_trial"][0]["plan_time_s"] != first["per_trial"][0]["plan_time_s"]  # run again
    with pytest.raises(VtdataError, match="needs --dataset"):  # failed before its first trial: no log left
        evaluate_plans("oracle", PlanEvalConfig(**base, trials=1), progress=False, log=tmp_path / "none.jsonl")
    assert not (tmp_path / "none.jsonl").exists()


def test_the_study_report_counts_the_trials_of_an_unfinished_evaluation(runs, tmp_path):
    """A study's report written while (or after) its plan stage stopped shows the trials finished so far."""
    from types import SimpleNamespace

    from vtdata.eval.plan_config import PlanEvalConfig
    from vtdata.eval.report import plan_markdown
    from vtdata.eval.study_report import _plans
    from vtdata.eval.trials import evaluate_plans
    from vtwm.cem import CEMConfig

    folder = tmp_path / "plan" / "push"
    folder.mkdir(parents=True)
    cfg = PlanEvalConfig(task="push", attempts=1, protocol="final", max_demo_seconds=2.0, trials=2,
                         cem=CEMConfig(population=8, iterations=2, horizon=3))  # fmt: skip
    full = evaluate_plans(runs["vt"], cfg, progress=False, log=folder / "vt.trials.jsonl")
    with (folder / "vt.trials.jsonl").open("a") as f:
        f.write('{"trial": 2, "row": {"seed": 10')  # the line a kill cut short: not counted
    (folder / "copy-last.json").write_text(json.dumps({**full, "per_trial": full["per_trial"][:1], "successes": 0}))
    study = SimpleNamespace(plans=tmp_path / "plan", cfg=SimpleNamespace(trials=5))
    report, running = _plans(study, ["push"])  # type: ignore[arg-type]
    assert running == ["push / vt: 2 of 5 trials so far"]
    vt = report["models"]["vt"]
    assert [r["seed"] for r in vt["per_trial"]] == [10000, 10001] and vt["successes"] == full["successes"]
    assert report["paired"] == {}  # 1 trial against 2: no pairing over seeds that differ
    md = plan_markdown(report)
    assert f"| {full['successes']}/2 |" in md
    rows = {line.split(" | ")[1]: line for line in md.splitlines() if line.startswith("| push |")}
    assert rows["vt"].endswith("| - |")  # still running: no run's workers and wall yet
    assert rows["copy-last"].endswith(
        f"| {full['workers']}, {full['wall_s']:.0f} |"
    )  # those of the run that finished it
    (folder / "vt.json").write_text(json.dumps(full))  # finished: its report, not its log, counts
    assert _plans(study, ["push"])[1] == []


def test_candidate_ranking_scores_the_oracles_own_candidates_both_ways(runs):
    from vtdata.eval.encoders import candidate_ranking

    result = candidate_ranking(runs["data"], "push", [10000, 10001], population=6, horizon=2, near_goal=0.25)
    assert len(result["per_seed"]) == 2 and result["encoder"].startswith("conv_ae:scene:")
    for row in result["per_seed"]:
        assert -1.0 <= row["spearman"] <= 1.0 and row["phase"] == "contact"
        assert row["latent_pick_m"] >= row["best_privileged_m"] > 0  # the latent's pick is at best the best
    near = result["near_goal"]  # from the same demonstrations
    assert near["spread"] == 0.25
    for far_row, near_row in zip(result["per_seed"], near["per_seed"], strict=True):
        # from the subgoal's own state with a quarter of the spread, the candidates end around the goal
        assert near_row["median_privileged_m"] < far_row["median_privileged_m"]
        assert near_row["latent_pick_m"] >= near_row["best_privileged_m"] >= 0


def test_final_success_counts_the_last_subgoal_reached_only_with_the_task_done(runs, tmp_path):
    out = tmp_path / "final.json"
    argv = [
        "eval-plan",
        "--task",
        "push",
        "--checkpoint",
        "copy-last",
        "--dataset",
        str(runs["data"]),
        "--out",
        str(out),
    ]
    small = ["--trials", "3", "--attempts", "2", "--population", "6", "--iterations", "1", "--horizon", "2"]
    assert cli_main([*argv, *small, "--final-success"]) == 0
    report = json.loads(out.read_text())
    assert report["models"]["copy-last"]["settings"]["final_success"] is True
    for trial in report["models"]["copy-last"]["per_trial"]:
        last = trial["subgoals"][-1]
        assert not last["reached"] or trial["success"]  # reached only with the task's predicate holding
        assert last["reached"] or last["calls"] == 2  # else every call is spent on it


@pytest.mark.parametrize("wrist_weight", [0.0, 1e6])
def test_eval_ranking_scores_each_models_pick_against_the_simulators(runs, tmp_path, wrist_weight):
    out = tmp_path / "ranking.json"
    argv = ["eval-ranking", "--task", "push", "--checkpoint", str(runs["vt"]), str(runs["v"]), "--out", str(out)]
    small = ["--trials", "2", "--population", "6", "--horizon", "2", "--near-goal", "0.25", "--refine", "3"]
    assert cli_main([*argv, *small, "--wrist-weight", str(wrist_weight)]) == 0
    report = json.loads(out.read_text())
    assert report["task"] == "push" and report["wrist_weight"] == wrist_weight
    planners = {"vt", "v", "oracle", "wrist only", "random", "best"}
    assert set(report["summary"]) == {"draw", "refined", "near"} and set(report["summary"]["draw"]) == planners
    rows = report["rows"]
    groups: dict[tuple, dict] = {}
    for r in rows:
        groups.setdefault((r["seed"], r["subgoal"], r["kind"]), {})[r["planner"]] = r
    assert {s for s, _, _ in groups} == {10000, 10001} and len(rows) == 6 * len(groups)
    for group in groups.values():
        assert set(group) == planners
        best, mean = group["best"]["pick_m"], group["random"]["pick_m"]
        assert 0 <= best <= mean
        for name in ("vt", "v", "oracle", "wrist only"):
            assert group[name]["pick_m"] >= best and group[name]["image_pick_m"] >= best  # picks among the same
            rho = group[name]["spearman_privileged"]
            assert rho != rho or -1.0 <= rho <= 1.0  # nan where a cost is constant
        assert group["oracle"]["spearman_oracle"] == 1.0
        for name in ("vt", "v"):
            assert -1.0 <= group[name]["spearman_oracle"] <= 1.0
            if wrist_weight == 0:  # the planner's whole cost is its image term
                assert group[name]["pick_m"] == group[name]["image_pick_m"]
            else:  # a wrist term this heavy decides alone: every planner picks the wrist term's candidate
                assert group[name]["pick_m"] == group["wrist only"]["pick_m"]
    near = [g["random"]["pick_m"] for (_, _, kind), g in groups.items() if kind == "near"]
    far = [g["random"]["pick_m"] for (_, _, kind), g in groups.items() if kind == "draw"]
    assert np.mean(near) < np.mean(far)  # candidates around the subgoal end nearer it
    assert "Spearman vs oracle latent" in out.with_suffix(".md").read_text()
    picks = report["picks_by_wrist_weight"]["draw"]  # the kept costs weighed afresh give the same picks
    draws = [g for (_, _, kind), g in groups.items() if kind == "draw"]
    assert picks["vt"]["0"] == pytest.approx(np.mean([g["vt"]["image_pick_m"] for g in draws]))
    assert picks["wrist only"]["any"] == pytest.approx(np.mean([g["wrist only"]["pick_m"] for g in draws]))
    assert picks["best"]["any"] == pytest.approx(np.mean([g["best"]["pick_m"] for g in draws]))
    assert picks["vt"]["10"] >= picks["best"]["any"]
    by_kind = {k: [np.mean(c["wrist"]) for c in report["candidates"] if c["kind"] == k] for k in ("draw", "refined")}
    assert np.mean(by_kind["refined"]) < np.mean(by_kind["draw"])  # CEM's refits on the wrist term lower it
    moved = report["object_picks_by_wrist_weight"]["draw"]  # the objects' share of the same picks
    for name in ("vt", "v", "oracle"):
        assert 0 <= moved[name]["1"] <= picks[name]["1"] and moved[name]["1"] >= moved["best"]["any"]


def test_eval_ranking_saves_the_candidates_true_outcomes_and_train_wm_learns_from_them(runs, tmp_path):
    from vtwm.checkpoint import load_checkpoint
    from vtwm.plan_outcomes import PlanOutcomes

    out, saved = tmp_path / "ranking.json", tmp_path / "outcomes"
    argv = ["eval-ranking", "--task", "push", "--checkpoint", str(runs["vt"]), str(runs["v"]), "--out", str(out)]
    small = ["--trials", "2", "--seed", "30000", "--population", "6", "--horizon", "2", "--refine", "2"]
    assert cli_main([*argv, *small, "--save-outcomes", str(saved)]) == 0
    report = json.loads(out.read_text())
    plans = PlanOutcomes.load([saved / "push.pt"])
    assert len(plans) == len(report["candidates"]) and plans.actions.shape[1:3] == (6, 2)
    assert plans.identity == load_checkpoint(runs["vt"])["encoder_identity"] and plans.tactile is not None
    assert sorted(set(plans.seeds.tolist())) == [30000, 30001]
    for k, row in enumerate(report["candidates"]):  # each last frame is the one the oracle's cost was of
        cost = (plans.final[k] - plans.goal[k]).flatten(1).norm(dim=1)
        np.testing.assert_allclose(cost.numpy(), row["image"]["oracle"], rtol=1e-4, atol=1e-4)
    run = tmp_path / "vt-plans"
    train = ["train-wm", "--dataset", str(runs["data"]), "--out", str(run), "--steps", "3", "--batch-size", "2"]
    assert cli_main([*train, "--plan-outcomes", str(saved / "push.pt"), "--plan-candidates", "3"]) == 0
    rows = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert all(np.isfinite(r["plan_vision"]) and np.isfinite(r["plan_rank"]) for r in rows)
    assert json.loads((run / "config.json").read_text())["meta"]["plan_outcomes"] == [
        str((saved / "push.pt").resolve())
    ]


def test_eval_rollouts_scores_both_models_on_held_out_episodes(runs, tmp_path):
    out = tmp_path / "rollouts.json"
    rrd = tmp_path / "rollouts.rrd"
    argv = ["eval-rollouts", "--checkpoint", str(runs["vt"]), str(runs["v"]), "--out", str(out), "--horizon", "4"]
    assert cli_main([*argv, "--save", str(rrd)]) == 0
    report = json.loads(out.read_text())
    assert {"object_permanence", "causal_compliance", "t_test"} <= set(report)
    train_cfg = json.loads((runs["vt"].parent / "config.json").read_text())["train"]
    assert len(report["episodes"]) == max(1, round(train_cfg["val_fraction"] * 3))  # the validation episodes
    for metric in ("object_permanence", "causal_compliance"):
        for name in ("vt", "v"):
            s = report[metric][name]
            assert s["n"] == len(report["samples"][name][metric])
            assert all(np.isfinite(report["samples"][name][metric]))
        assert report["object_permanence"]["vt"]["n"] + report["causal_compliance"]["vt"]["n"] > 0
        assert report["t_test"][metric]["n"] == report[metric]["vt"]["n"]  # paired: the same samples
    assert np.isfinite(report["probe_error_px"])
    assert "Paired t-test" in out.with_suffix(".md").read_text() and out.with_suffix(".png").is_file()
    rows = _rows(rrd)
    assert rows["/rollout/vt/predicted"] == rows["/rollout/vt/real"] == rows["/rollout/v/predicted"] > 0


class _CentroidTracker(torch.nn.Module):
    """Stand-in CoTracker contract: (video (B, T, 3, H, W), queries (B, N, 3)) -> (tracks (B, T, N, 2),
    visibility); it moves every query with the video's brightness centroid."""

    def forward(self, video: torch.Tensor, queries: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        w = video.mean(2)  # (B, T, H, W)
        ys = torch.arange(w.shape[2], dtype=torch.float32)
        xs = torch.arange(w.shape[3], dtype=torch.float32)
        total = w.sum((2, 3)) + 1e-6
        cx = (w.sum(2) * xs).sum(-1) / total  # (B, T)
        cy = (w.sum(3) * ys).sum(-1) / total
        shift = torch.stack([cx - cx[:, :1], cy - cy[:, :1]], dim=-1)  # (B, T, 2)
        tracks = queries[:, None, :, 1:] + shift[:, :, None, :]
        return tracks, torch.ones(tracks.shape[:3])


def _save_tracker(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    torch.jit.script(_CentroidTracker()).save(str(folder / "cotracker.jit"))
    return folder


def test_cotracker_adapter_follows_points_with_a_stand_in(tmp_path):
    from vtwm.errors import WeightsNotFound
    from vtwm.tracking import CoTracker

    tracker = CoTracker(_save_tracker(tmp_path / "ct"))
    frames = np.zeros((4, 32, 48, 3), np.uint8)
    for t in range(4):
        frames[t, 10:14, 5 + 3 * t : 9 + 3 * t] = 255  # a blob moving 3 px right per frame
    tracks = tracker.track(frames, np.array([[7.0, 12.0], [20.0, 5.0]]))
    assert tracks.shape == (4, 2, 2)
    np.testing.assert_allclose(tracks[:, 0, 0], [7, 10, 13, 16], atol=1e-3)
    np.testing.assert_allclose(tracks[:, 1, 1], 5.0, atol=1e-3)
    with pytest.raises(WeightsNotFound, match=r"cotracker\.jit"):
        CoTracker(tmp_path)


def test_eval_rollouts_with_the_cotracker_path(runs, tmp_path):
    out = tmp_path / "ct.json"
    tracker = _save_tracker(tmp_path / "ct")
    argv = ["eval-rollouts", "--checkpoint", str(runs["vt"]), "--out", str(out), "--horizon", "4"]
    assert cli_main([*argv, "--tracker", f"cotracker:{tracker}"]) == 0
    report = json.loads(out.read_text())
    assert report["tracker"].startswith("cotracker:")
    assert all(np.isfinite(report["samples"]["vt"]["object_permanence"] + report["samples"]["vt"]["causal_compliance"]))
    assert cli_main([*argv, "--tracker", "eyeball"]) == 2


def test_goal_images_from_a_dataset_are_its_successful_last_frames(runs):
    from vtdata.dataset import VtDataset, schema
    from vtdata.errors import VtdataError
    from vtdata.eval.plan import dataset_goals

    infos = VtDataset(runs["data"]).episodes()
    wins = [i.index for i in infos if i.success]
    if not wins:
        with pytest.raises(VtdataError, match="no successful episode"):
            dataset_goals(runs["data"], "push")
    else:
        goals = dataset_goals(runs["data"], "push")
        assert len(goals) == len(wins)
        _ep = VtDataset(runs["data"]).episode(wins[0])
        table, videos = _ep.columns, _ep.videos
        np.testing.assert_array_equal(goals[0][0], videos[schema.SCENE_KEY][len(table["frame_index"]) - 1])
    with pytest.raises(VtdataError, match="recorded for task 'push', not 'wipe_cloth'"):
        dataset_goals(runs["data"], "wipe_cloth")


def test_a_multi_task_plan_report_has_a_row_per_task_and_model():
    from vtdata.eval.report import plan_markdown, plan_plot, plan_report, tasks_plan_report

    def model(successes: int, tactile: bool) -> dict:
        rows = [{"success": k < successes} for k in range(4)]
        return {"use_tactile": tactile, "successes": successes, "success_rate": successes / 4, "per_trial": rows,
                "plan_time_s": 2.0, "plan_time_per_plan_s": 1.0}  # fmt: skip

    reports = {t: plan_report(t, 4, False, {"vt": model(k + 1, True), "v": model(k, False)})
               for k, t in enumerate(("push", "wipe_cloth"))}  # fmt: skip
    report = tasks_plan_report(reports)
    assert report["task"] == ["push", "wipe_cloth"] and report["trials"] == 4
    assert report["success_rate"] == {"push": {"vt": 0.25, "v": 0.0}, "wipe_cloth": {"vt": 0.5, "v": 0.25}}
    assert report["ci95"]["wipe_cloth"]["vt"] == list(wilson_interval(2, 4))
    md = plan_markdown(report)
    assert "| wipe_cloth | v | world model, vision only | 1/4 |" in md and md.count("\n| ") == 5  # header + 4 rows
    labels, values, *_ = plan_plot(report)
    assert labels == ["push/vt", "push/v", "wipe_cloth/vt", "wipe_cloth/v"] and values == [0.25, 0.0, 0.5, 0.25]
    assert plan_plot(reports["push"])[0] == ["vt", "v"]  # one task: bars named by model only


def test_the_plan_report_says_where_each_planner_stops():
    from vtdata.eval.report import plan_markdown, plan_report

    def goal(phase: str, reached: bool, cm: float) -> dict:
        return {"phase": phase, "reached": reached, "calls": 1, "final_cost": 1.0, "final_distance_m": cm / 100}

    def model(rows: list[list[dict]]) -> dict:
        trials = [{"seed": k, "success": all(g["reached"] for g in r), "subgoals": r} for k, r in enumerate(rows)]
        wins = sum(t["success"] for t in trials)
        return {"use_tactile": True, "successes": wins, "success_rate": wins / len(trials), "per_trial": trials,
                "plan_time_s": 2.0, "plan_time_per_plan_s": 1.0}  # fmt: skip

    oracle = model(
        [[goal("grasp+30", True, 1), goal("lift", True, 2)], [goal("grasp+30", True, 3), goal("lift", False, 9)]]
    )
    floor = model(
        [[goal("grasp+30", False, 8), goal("lift", False, 20)], [goal("grasp+30", False, 6), goal("lift", False, 16)]]
    )
    md = plan_markdown(plan_report("stack_cubes", 2, False, {"oracle": oracle, "copy-last": floor}))
    assert "Where the planners stop, stack_cubes:" in md
    assert "| grasp | 2/2 (2.0 cm) | 0/2 (7.0 cm) |" in md and "| lift | 1/2 (5.5 cm) | 0/2 (18.0 cm) |" in md


@pytest.mark.slow
def test_one_world_model_trained_on_two_tasks_is_evaluated_per_task_and_on_a_held_out_one(tmp_path, capsys):
    root = tmp_path
    data = {t: root / t for t in ("push", "press_button")}
    for k, (task, path) in enumerate(data.items()):
        record(RecordConfig(task=task, episodes=3, out=path, seed=k, failure_rate=0.0, max_seconds=3.0), progress=False)
    assert cli_main(["train-encoder", *map(str, data.values()), "--steps", "20"]) == 0
    scene = [(p / "encoders" / "scene.pt").read_bytes() for p in data.values()]
    assert scene[0] == scene[1]  # one encoder for both, saved into each
    for path in data.values():
        assert cli_main(["encode", str(path)]) == 0
    for name, extra in (("vt", []), ("v", ["--no-tactile"])):
        argv = ["train-wm", "--dataset", *map(str, data.values()), "--out", str(root / name), "--steps", "6"]
        assert cli_main([*argv, "--batch-size", "2", "--val-fraction", "0.34", *extra]) == 0
    ckpt = torch.load(root / "vt" / "ckpt.pt", weights_only=True)
    assert ckpt["meta"]["datasets"] == [str(p.resolve()) for p in data.values()]

    out = root / "plan.json"
    small = ["--trials", "1", "--attempts", "1", "--population", "6", "--iterations", "1", "--horizon", "2"]
    argv = ["eval-plan", "--task", "push", "press_button", "rack_plate", "--checkpoint", str(root / "vt" / "ckpt.pt")]
    assert cli_main([*argv, "--out", str(out), *small]) == 0
    report = json.loads(out.read_text())
    assert report["task"] == ["push", "press_button", "rack_plate"] and set(report["success_rate"]) == set(
        report["task"]
    )
    per_task = report["per_task"]
    assert [per_task[t]["models"]["vt"]["trained_on_task"] for t in report["task"]] == [True, True, False]
    assert per_task["press_button"]["models"]["vt"]["dataset"] == str(data["press_button"].resolve())
    assert "| rack_plate | vt | world model, touch |" in out.with_suffix(".md").read_text()
    # --action-scale task: CEM's spread from the planned task's data alone, not from both tasks'
    from vtdata.learning.cache import load_caches
    from vtwm.cem import ActionScale

    def spread(scale: dict) -> np.ndarray:  # per plan dimension (the hand is constant in these demos)
        return np.array([*scale["translation"], *scale["rotation"]])

    def scale_of(*roots: Path) -> np.ndarray:
        chunks = np.concatenate(load_caches(list(roots), use_tactile=False).actions)
        return spread(ActionScale.from_chunks(chunks).to_dict())

    shared = spread(per_task["push"]["models"]["vt"]["action_scale"])
    assert shared == pytest.approx(scale_of(*data.values()))
    own = root / "own.json"
    assert cli_main([*argv[:3], "--checkpoint", str(root / "vt" / "ckpt.pt"), "--out", str(own), *small,
                     "--action-scale", "task"]) == 0  # fmt: skip
    scale = spread(json.loads(own.read_text())["models"]["vt"]["action_scale"])
    assert scale == pytest.approx(scale_of(data["push"])) and scale != pytest.approx(shared)
    capsys.readouterr()
    held = [*argv[:2], "rack_plate", "--checkpoint", str(root / "vt" / "ckpt.pt"), "--out", str(own), *small]
    assert cli_main([*held, "--action-scale", "task"]) == 2  # no rack_plate data to take it from
    assert "--action-scale task needs a dataset of task 'rack_plate'" in capsys.readouterr().err

    out = root / "rollouts.json"
    argv = ["eval-rollouts", "--checkpoint", str(root / "vt" / "ckpt.pt"), str(root / "v" / "ckpt.pt")]
    assert cli_main([*argv, "--out", str(out), "--horizon", "3", "--context", "1"]) == 0
    report = json.loads(out.read_text())
    assert report["task"] == ["push", "press_button"] and set(report["t_test"]) == {"push", "press_button"}
    for task, one in report["per_task"].items():
        assert one["task"] == task and one["dataset"] == str(data[task].resolve())
        assert len(one["episodes"]) == 1  # each dataset's held-out episode, scored with its own objects
        assert sum(one[m]["vt"]["n"] for m in ("object_permanence", "causal_compliance")) > 0

    assert cli_main(["train-encoder", str(data["press_button"]), "--steps", "5"]) == 0  # now they differ
    assert cli_main(["encode", str(data["press_button"])]) == 0
    capsys.readouterr()
    argv = ["train-wm", "--dataset", *map(str, data.values()), "--out", str(root / "mixed"), "--steps", "1"]
    assert cli_main(argv) == 2
    assert "different encoders" in capsys.readouterr().err


@pytest.mark.slow
def test_the_paper_protocol_starts_above_the_button_and_the_oracle_presses_it(tmp_path):
    """press_button under the paper protocol: the trial starts where the demonstrator hovers above the cap,
    and CEM with the simulator itself as the model (privileged cost) reaches the pressed state."""
    data = tmp_path / "press"
    record(RecordConfig(task="press_button", episodes=2, out=data, seed=1, failure_rate=0.0), progress=False)
    assert cli_main(["train-encoder", str(data), "--steps", "20"]) == 0
    assert cli_main(["encode", str(data)]) == 0
    out = tmp_path / "oracle.json"
    argv = ["eval-plan", "--task", "press_button", "--checkpoint", "oracle", "--dataset", str(data), "--out", str(out)]
    small = ["--trials", "1", "--population", "24", "--iterations", "4", "--horizon", "6", "--cost", "privileged"]
    assert cli_main([*argv, *small]) == 0
    (trial,) = json.loads(out.read_text())["models"]["oracle"]["per_trial"]
    assert trial["start"] == "press" and [s["phase"] for s in trial["subgoals"]] == ["press"]
    assert trial["subgoals"][0]["final_distance_m"] < 0.05
    assert trial["success"]  # the cap clicked


def test_start_and_subgoals_replace_the_tasks_planning_episode():
    from teleop.env import SimEnv
    from teleop.errors import TeleopError
    from vtdata.errors import VtdataError
    from vtdata.eval.plan import PlanEvalConfig, setup_trial

    env = SimEnv("stack_cubes")
    try:
        declared = setup_trial(env, PlanEvalConfig(task="stack_cubes"), 10000)
        assert declared.start.step == 0 and [m.phase for m in declared.subgoals] == ["lift", "retreat"]
        cfg = PlanEvalConfig(task="stack_cubes", start="lift", subgoals=("align", "done"))
        demo = setup_trial(env, cfg, 10000)
        assert demo.start.phase == "lift" and demo.start.step > 0  # the cube in grasp
        assert [m.phase for m in demo.subgoals] == ["align", "done"]
        assert demo.subgoals[0].step > demo.start.step
        assert env.task.planning.subgoals == ("lift", "retreat")  # the task's own is left as it was
        with pytest.raises(TeleopError, match=r"never went through phase.*its phases: .*approach"):
            setup_trial(env, PlanEvalConfig(task="stack_cubes", subgoals=("fly",)), 10000)
    finally:
        env.close()
    with pytest.raises(VtdataError, match="use --protocol paper"):
        PlanEvalConfig(task="stack_cubes", protocol="final", start="lift")
