"""The study command end to end on a toy scale, and that it resumes instead of redoing finished stages."""

from __future__ import annotations

import dataclasses
import json

import pytest

from vtdata.cli import main as cli_main


@pytest.mark.slow
def test_a_tiny_study_runs_every_stage_and_resumes(tmp_path, capsys):
    out = tmp_path / "study"
    argv = [
        "study", "--out", str(out), "--tasks", "press_button", "--episodes", "2", "--held-out", "push",
        "--held-out-episodes", "1", "--encoder-steps", "10", "--objective", "objects", "--wm-steps", "6",
        "--continue-steps", "3", "--batch-size", "2", "--val-fraction", "0.5", "--trials", "1",
        "--population", "6", "--iterations", "1", "--horizon", "2", "--threads", "1",
        "--encoder-candidates", "2", "--ranking-seeds", "1", "--scene-hw", "32", "48", "--plan-ranking-trials", "1",
    ]  # fmt: skip
    assert cli_main(argv) == 0
    # CEM's sizes and the training's steps, not the paper's, name the runs and the planning results
    sizes = "-population-6-iterations-1-horizon-2-wm-6-continue-3"
    assert sorted(p.name for p in (out / "runs").iterdir() if p.is_dir()) == [
        "v-wm-6",
        "v-wm-6+push-continue-3",
        "vt-wm-6",
        "vt-wm-6+push-continue-3",
    ]
    assert (out / "reports" / "rollouts-wm-6.json").is_file()
    report = (out / "reports" / f"report{sizes}.md").read_text()
    for section in ("## Data", "Does the latent cost rank states", "Imagination against copy-last",
                    "Planning on the training tasks", "Planning on the held-out push",
                    "Can the models choose between CEM's candidates"):  # fmt: skip
        assert section in report
    imagined = report.split("## Imagination against copy-last")[1].split("\n## ")[0]
    touch = {
        cells[1]: cells[-2] for line in imagined.splitlines() if (cells := line.split("|"))[1:2] and "-wm-6" in cells[1]
    }
    assert float(touch[" vt-wm-6 "]) >= 0 and touch[" v-wm-6 "] == " - "  # touch sensitivity: only VT-WM feels
    choices = json.loads((out / "reports" / f"plan_ranking{sizes}" / "press_button.json").read_text())
    assert set(choices["checkpoints"]) == {"vt-wm-6", "v-wm-6"} and choices["trials"] == 1
    assert {"vt-wm-6", "v-wm-6", "oracle", "wrist only"} <= set(choices["summary"]["draw"])
    settings = next(line for line in report.splitlines() if line.startswith("Settings: "))
    assert "episodes=2" in settings and not any(f"{k}=" in settings for k in ("planners", "workers", "threads"))
    ranking = json.loads((out / "reports" / "ranking.json").read_text())
    assert len(ranking["press_button"]["candidates"]["per_seed"]) == 1  # the oracle's candidates ranked, seed 10000
    assert len(ranking["press_button"]["near_goal"]["per_seed"]) == 1  # and those around the subgoal
    assert "not measured" not in report
    plan = json.loads((out / "reports" / f"plan{sizes}.json").read_text())
    assert set(plan["models"]) == {"oracle", "vt", "v", "copy-last"}
    assert plan["models"]["oracle"]["per_trial"][0]["start"] == "press"
    held = json.loads((out / "reports" / f"held_out{sizes}.json").read_text())
    assert held["models"]["vt"]["trained_on_task"]  # training continued with the held-out demonstrations
    assert not list((out / "reports").rglob("*.trials.jsonl"))  # each task's trial log gone once its report is written
    stages = json.loads((out / "stages.json").read_text())
    assert set(stages) >= {
        "record",
        "encoders",
        "encode",
        "train-wm-6",
        "rollouts-wm-6",
        f"plan_ranking{sizes}",
        f"plan{sizes}",
        f"held_out{sizes}",
        f"report{sizes}",
    }
    # a second run finds everything done: only the report is rewritten
    assert cli_main(argv) == 0
    assert json.loads((out / "stages.json").read_text())["record"] == stages["record"]
    # training continued longer on the held-out task: its own runs and results, the default's kept
    before = (out / "runs" / "vt-wm-6+push-continue-3" / "ckpt.pt").read_bytes()
    longer = [*argv, "--continue-steps", "5", "--planners", "vt", "copy-last", "--stages", "held_out", "report"]
    assert cli_main(longer) == 0
    from vtwm.checkpoint import load_checkpoint

    assert load_checkpoint(out / "runs" / "vt-wm-6+push-continue-5" / "ckpt.pt")["step"] == 5
    assert (out / "runs" / "vt-wm-6+push-continue-3" / "ckpt.pt").read_bytes() == before
    longer_plans = out / "reports" / "plan-population-6-iterations-1-horizon-2-wm-6-continue-5" / "push"
    assert sorted(p.name for p in longer_plans.iterdir()) == ["copy-last.json", "vt.json"]
    assert "vt-wm-6+push-continue-5" in json.loads((longer_plans / "vt.json").read_text())["checkpoint"]


def test_the_plan_stage_passes_the_named_planning_options(tmp_path, monkeypatch):
    """--hand-init, --hand-constant, --subgoal-every, --phase-subgoals, --object-tolerance, --place-tolerance, --grasp-spread, --release-spread, --redemo-distance, --action-scale, --touch-cost, --mpc, --init-std, --bound, --noise-beta, --wrist-weight, --wrist-angle-unit, --horizon, --population and --iterations reach every evaluation the study runs, each in its own folder; bad values are refused."""
    import vtdata.eval.plan_config
    import vtdata.eval.trials
    import vtwm.cem
    from vtdata.errors import VtdataError
    from vtdata.eval.planners import OBJECT_REACHED
    from vtdata.eval.study import Study
    from vtdata.eval.study_config import ACTION_SCALES, HAND_INITS, StudyConfig, option_parts

    assert StudyConfig().object_tolerance == OBJECT_REACHED  # the study's defaults are eval-plan's
    shared = ("first_spread", "grasp_spread", "release_spread", "object_tolerance", "place_tolerance", "redemo_distance", "wrist_weight", "wrist_angle_unit",
              "final_success", "subgoal_every", "phase_subgoals", "mpc", "action_scale")  # fmt: skip
    plan_defaults = vtdata.eval.plan_config.PlanEvalConfig()
    assert all(getattr(StudyConfig(), name) == getattr(plan_defaults, name) for name in shared)
    assert HAND_INITS == vtwm.cem.HAND_INITS and ACTION_SCALES == vtdata.eval.plan_config.ACTION_SCALES
    paper, study_defaults = vtwm.cem.CEMConfig(), StudyConfig()  # the study's CEM defaults are the paper's
    for name in (
        "population",
        "iterations",
        "horizon",
        "hand_init",
        "hand_constant",
        "init_std",
        "bound",
        "noise_beta",
    ):
        assert getattr(study_defaults, name) == getattr(paper, name), name
    seen = []
    monkeypatch.setattr(vtdata.eval.trials, "evaluate_plans", lambda spec, cfg, *a, **k: seen.append(cfg) or {})
    study = Study(StudyConfig(out=tmp_path, hand_init="hold", hand_constant=True, subgoal_every=1.0, action_scale="task"),
                  progress=False)  # fmt: skip
    assert study._plan("push", "copy-last")
    c = seen[0]
    assert (c.cem.hand_init, c.cem.hand_constant, c.subgoal_every, c.protocol) == ("hold", True, 1.0, "paper")
    assert c.action_scale == "task"
    assert not study._plan("push", "copy-last")  # its report is there: skipped
    assert (tmp_path / "reports" / "plan-hand-hold-constant-every-1s-scale-task" / "push" / "copy-last.json").is_file()
    paper = Study(StudyConfig(out=tmp_path), progress=False)  # the same folder, the paper's options
    assert paper._plan("push", "copy-last")  # not taken for the other options' evaluation
    assert (seen[1].cem.hand_init, seen[1].cem.hand_constant, seen[1].subgoal_every) == ("zero", False, 0.0)
    assert seen[1].action_scale == "shared"
    assert (tmp_path / "reports" / "plan" / "push" / "copy-last.json").is_file()
    # --touch-cost: the planners that feel plan with latent+touch, the others with the latent cost, in their own folder
    felt = Study(StudyConfig(out=tmp_path, touch_cost=True), progress=False)
    for planner in ("copy-last", "v", "vt", "oracle"):
        assert felt._plan("push", planner)
    assert [c.cost for c in seen[2:]] == ["latent", "latent", "latent+touch", "latent+touch"]
    assert (tmp_path / "reports" / "plan-touch-cost" / "push" / "vt.json").is_file()
    # --mpc: every planner replans after each executed step, in its own folder
    assert all(not c.mpc for c in seen)
    receding = Study(StudyConfig(out=tmp_path, action_scale="task", mpc=True), progress=False)
    assert receding._plan("push", "vt") and seen[-1].mpc and seen[-1].action_scale == "task"
    assert (tmp_path / "reports" / "plan-scale-task-mpc" / "push" / "vt.json").is_file()
    # --init-std, --bound: CEM's spread and clip, in their own folder
    assert all((c.cem.init_std, c.cem.bound) == (1.0, 2.0) for c in seen)
    wide = Study(StudyConfig(out=tmp_path, action_scale="task", init_std=2.0, bound=4.0), progress=False)
    assert wide._plan("push", "oracle") and (seen[-1].cem.init_std, seen[-1].cem.bound) == (2.0, 4.0)
    assert (tmp_path / "reports" / "plan-scale-task-std-2-bound-4" / "push" / "oracle.json").is_file()
    smooth = Study(StudyConfig(out=tmp_path, noise_beta=2.0), progress=False)
    assert smooth._plan("push", "vt") and seen[-1].cem.noise_beta == 2.0
    assert (tmp_path / "reports" / "plan-noise-2" / "push" / "vt.json").is_file()
    # --wrist-weight: every planner's cost counts the commanded wrist pose, in its own folder
    assert all(c.wrist_weight == 0.0 for c in seen)
    wrist = Study(StudyConfig(out=tmp_path, action_scale="task", wrist_weight=1.0), progress=False)
    assert wrist._plan("push", "copy-last") and seen[-1].wrist_weight == 1.0
    assert (tmp_path / "reports" / "plan-scale-task-wrist-1" / "push" / "copy-last.json").is_file()
    # --phase-subgoals: a subgoal at each of the demonstrator's phase ends, in its own folder
    assert not any(c.phase_subgoals for c in seen)
    phased = Study(StudyConfig(out=tmp_path, subgoal_every=1.0, phase_subgoals=True), progress=False)
    assert phased._plan("stack_cubes", "oracle") and seen[-1].phase_subgoals and seen[-1].subgoal_every == 1.0
    assert (tmp_path / "reports" / "plan-every-1s-phases" / "stack_cubes" / "oracle.json").is_file()
    # --object-tolerance: how close every object must be for a subgoal to count as reached, in its own folder
    assert all(c.object_tolerance == OBJECT_REACHED for c in seen)
    tight = Study(StudyConfig(out=tmp_path, phase_subgoals=True, object_tolerance=0.01), progress=False)
    assert tight._plan("stack_cubes", "oracle") and seen[-1].object_tolerance == 0.01
    assert (tmp_path / "reports" / "plan-phases-objects-0.01m" / "stack_cubes" / "oracle.json").is_file()
    assert all(c.place_tolerance is None for c in seen)  # --place-tolerance: at the placements alone
    placing = Study(StudyConfig(out=tmp_path, phase_subgoals=True, place_tolerance=0.01), progress=False)
    assert placing._plan("stack_cubes", "oracle") and seen[-1].place_tolerance == 0.01
    assert seen[-1].object_tolerance == OBJECT_REACHED
    assert (tmp_path / "reports" / "plan-phases-place-0.01m" / "stack_cubes" / "oracle.json").is_file()
    assert all(c.redemo_distance is None for c in seen)  # --redemo-distance: the demonstrator again, from a lost cube
    again = Study(StudyConfig(out=tmp_path, phase_subgoals=True, redemo_distance=0.03), progress=False)
    assert again._plan("stack_cubes", "oracle") and seen[-1].redemo_distance == 0.03
    assert (tmp_path / "reports" / "plan-phases-redemo-0.03m" / "stack_cubes" / "oracle.json").is_file()
    assert option_parts(tmp_path / "plan-phases-redemo-0.03m") == {"phases", "redemo-0.03m"}
    assert all(not c.final_success for c in seen)  # --final-success: the last subgoal needs the task done
    done = Study(StudyConfig(out=tmp_path, final_success=True, wrist_weight=3.0), progress=False)
    assert done._plan("press_button", "oracle") and seen[-1].final_success
    assert (tmp_path / "reports" / "plan-final-success-wrist-3" / "press_button" / "oracle.json").is_file()
    assert option_parts(tmp_path / "plan-final-success-wrist-3") == {"final-success", "wrist-3"}
    # --grasp-spread, --release-spread, --wrist-angle-unit: the spreads where the hand closes and opens and
    # the wrist term's angle, in their own folder
    assert all((c.grasp_spread, c.release_spread, c.wrist_angle_unit) == (1.0, 1.0, 30.0) for c in seen)
    releasing = Study(StudyConfig(out=tmp_path, release_spread=0.5), progress=False)
    assert releasing._plan("rack_plate", "oracle") and seen[-1].release_spread == 0.5
    assert (tmp_path / "reports" / "plan-release-0.5" / "rack_plate" / "oracle.json").is_file()
    grasping = Study(
        StudyConfig(out=tmp_path, wrist_weight=3.0, wrist_angle_unit=10.0, grasp_spread=0.5), progress=False
    )
    assert grasping._plan("stack_cubes", "oracle") and (seen[-1].grasp_spread, seen[-1].wrist_angle_unit) == (0.5, 10.0)
    assert (tmp_path / "reports" / "plan-grasp-0.5-wrist-3-angle-10" / "stack_cubes" / "oracle.json").is_file()
    assert option_parts(tmp_path / "plan-grasp-0.5-wrist-3-angle-10") == {"grasp-0.5", "wrist-3", "angle-10"}
    # --horizon, --population, --iterations: CEM's sizes, in their own folder (a finished H = 12 evaluation
    # is not taken for an H = 3 one)
    assert all((c.cem.horizon, c.cem.population, c.cem.iterations) == (12, 36, 10) for c in seen)
    short = Study(StudyConfig(out=tmp_path, noise_beta=2.0, horizon=3), progress=False)
    assert short._plan("push", "vt") and seen[-1].cem.horizon == 3
    assert (tmp_path / "reports" / "plan-noise-2-horizon-3" / "push" / "vt.json").is_file()
    sized = Study(StudyConfig(out=tmp_path, population=72, iterations=20), progress=False)
    assert sized._plan("push", "vt") and (seen[-1].cem.population, seen[-1].cem.iterations) == (72, 20)
    assert (tmp_path / "reports" / "plan-population-72-iterations-20" / "push" / "vt.json").is_file()
    with pytest.raises(VtdataError, match="horizon"):
        StudyConfig(horizon=0)
    with pytest.raises(VtdataError, match=r"min_std 0\.05, init_std 0\.01"):
        StudyConfig(init_std=0.01)
    with pytest.raises(VtdataError, match="bound -1"):
        StudyConfig(bound=-1.0)
    with pytest.raises(VtdataError, match="Valid: zero, hold"):
        StudyConfig(hand_init="open")
    with pytest.raises(VtdataError, match="--subgoal-every must be >= 0"):
        StudyConfig(subgoal_every=-1.0)
    with pytest.raises(VtdataError, match="--wrist-weight must be >= 0"):
        StudyConfig(wrist_weight=-1.0)
    with pytest.raises(VtdataError, match=r"--object-tolerance must be > 0 \[m\] \(the default: 0.02\)"):
        StudyConfig(object_tolerance=0.0)
    with pytest.raises(VtdataError, match=r"--place-tolerance must be > 0 \[m\]"):
        StudyConfig(place_tolerance=-0.01)
    with pytest.raises(VtdataError, match=r"--redemo-distance must be > 0 \[m\]"):
        StudyConfig(redemo_distance=0.0)
    with pytest.raises(VtdataError, match=r"Unknown action_scale 'push'\. Available: shared, task"):
        StudyConfig(action_scale="push")


def test_the_encoders_stage_passes_the_planner_state_refinement(tmp_path, monkeypatch):
    """--encoder-planner-states reaches train-encoder's --planner-states (0 by default); it needs the metric objective."""
    import vtdata.dataset.reader
    import vtdata.learning.encoders
    from vtdata.errors import VtdataError
    from vtdata.eval.study import Study
    from vtdata.eval.study_config import StudyConfig

    class Untrained:  # a dataset without encoders
        def __init__(self, root):
            self.root = root

        def encoder_path(self, name):
            return self.root / "encoders" / f"{name}.pt"

    seen = []
    monkeypatch.setattr(vtdata.dataset.reader, "VtDataset", Untrained)
    monkeypatch.setattr(vtdata.learning.encoders, "train_encoders", seen.append)
    assert Study(StudyConfig(out=tmp_path, tasks=["push"]), progress=False).stage_encoders()
    assert Study(StudyConfig(out=tmp_path, tasks=["push"], encoder_planner_states=8), progress=False).stage_encoders()
    assert [c.planner_states for c in seen] == [0, 8] and seen[1].objective == "metric"
    assert seen[1].datasets == [tmp_path / "data" / "push"]
    with pytest.raises(VtdataError, match="needs --objective metric"):
        StudyConfig(encoder_planner_states=8, objective="objects")
    with pytest.raises(VtdataError, match="must be >= 0"):
        StudyConfig(encoder_planner_states=-1)


def test_a_running_stage_counts_its_time_before_it_ends(tmp_path, monkeypatch):
    """A stage cut short (a session's end kills the study) keeps the time it ran, a resumed one adds up, a skipped one counts nothing."""
    import time

    import vtdata.eval.study as study_mod
    from vtdata.eval.study import Study
    from vtdata.eval.study_config import StudyConfig

    monkeypatch.setattr(study_mod, "CLOCK_EVERY", 0.05)
    study = Study(StudyConfig(out=tmp_path), progress=False)
    seen = {}

    def long_stage() -> bool:
        time.sleep(0.3)
        seen.update(study.times.read())  # while it runs
        raise KeyboardInterrupt

    monkeypatch.setattr(study, "stage_record", long_stage, raising=False)
    monkeypatch.setattr(study, "stage_encoders", lambda: False, raising=False)
    with pytest.raises(KeyboardInterrupt):
        study.run(("record",))
    assert 0.1 < seen["record"] <= 0.3
    first = study.times.read()["record"]
    assert first >= 0.3  # the interrupted stage's whole time
    with pytest.raises(KeyboardInterrupt):
        study.run(("encoders", "record"))
    timings = study.times.read()
    assert timings["record"] >= first + 0.3  # resumed: added
    assert "encoders" not in timings  # skipped: nothing counted
    # a run of other planning options in the same folder keeps its own planning times, and shares the rest
    other = Study(StudyConfig(out=tmp_path, hand_init="goal"), progress=False)
    monkeypatch.setattr(other, "stage_plan", lambda: time.sleep(0.1) or True, raising=False)
    monkeypatch.setattr(other, "stage_record", lambda: time.sleep(0.1) or True, raising=False)
    other.run(("record", "plan"))
    saved = json.loads(study.timings_path.read_text())
    assert set(saved) == {"record", "plan-hand-goal"}
    assert set(other.timings()) == {"record", "plan"} and "plan" not in study.timings()
    assert other.timings()["record"] == study.timings()["record"] >= timings["record"] + 0.1


def test_the_report_pairs_each_options_evaluations_with_the_nearest_options_it_extends(tmp_path):
    """scale-task against the paper's, scale-task-touch-cost against scale-task, over the seeds both ran;
    a running trial log counts its finished trials; an option no folder below ran is shown unpaired."""
    from vtdata.eval.study_config import option_parts
    from vtdata.eval.study_report import options_comparison
    from vtdata.eval.trial_log import TrialLog

    def report(folder: str, task: str, planner: str, outcomes: list[bool]) -> None:
        path = tmp_path / folder / task / f"{planner}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        trials = [{"seed": 10000 + i, "success": ok} for i, ok in enumerate(outcomes)]
        path.write_text(json.dumps({"per_trial": trials}))

    assert option_parts(tmp_path / "plan") == frozenset()
    assert option_parts(tmp_path / "plan-hand-goal-constant-every-1s-scale-task-touch-cost-mpc-std-2-bound-4-noise-2") == {
        "hand-goal", "constant", "every-1s", "scale-task", "touch-cost", "mpc", "std-2", "bound-4", "noise-2"}  # fmt: skip
    assert option_parts(tmp_path / "plan-every-0.5s-scale-task-horizon-3") == {"every-0.5s", "scale-task", "horizon-3"}
    assert option_parts(tmp_path / "plan-population-72-iterations-20-horizon-6") == {
        "population-72", "iterations-20", "horizon-6"}  # fmt: skip
    assert option_parts(tmp_path / "plan-hand-constant") == {"hand-constant"}
    assert option_parts(tmp_path / "plan-scale-task-noise-2-wrist-0.5") == {"scale-task", "noise-2", "wrist-0.5"}
    assert option_parts(tmp_path / "plan-std-0.5-first-2-wrist-3") == {"std-0.5", "first-2", "wrist-3"}
    from vtdata.eval.study import Study as _Study
    from vtdata.eval.study_config import StudyConfig as _Config

    assert option_parts(_Study(_Config(out=tmp_path, release_spread=0.5, continue_steps=2000)).plans) == {
        "release-0.5", "continue-2000"}  # fmt: skip
    longer = _Study(_Config(out=tmp_path, release_spread=0.5, wm_steps=4000))
    assert option_parts(longer.plans) == {"release-0.5", "wm-4000"}
    assert longer.rollouts.name == "rollouts-wm-4000.json" and longer.timing_key("train") == "train-wm-4000"
    assert _Study(_Config(out=tmp_path)).timing_key("train") == "train"  # the default's runs keep their names
    rolled = _Study(_Config(out=tmp_path, wm_horizon=8, wm_steps=4000))
    assert (
        rolled.run_name("vt") == "vt-wm-4000-sampling-8" and rolled.rollouts.name == "rollouts-wm-4000-sampling-8.json"
    )
    assert option_parts(rolled.plans) == {"wm-4000", "sampling-8"}
    felt = _Study(_Config(out=tmp_path, wm_token_norm=["tactile", "vision"]))
    assert (
        felt.run_name("vt") == "vt-token-vision-tactile" and felt.rollouts.name == "rollouts-token-vision-tactile.json"
    )
    assert option_parts(felt.plans) == {"token-vision-tactile"}
    assert option_parts(_Study(_Config(out=tmp_path, wm_token_norm=["tactile"], wrist_weight=3)).plans) == {
        "token-tactile", "wrist-3"}  # fmt: skip
    from vtdata.errors import VtdataError

    with pytest.raises(VtdataError, match="--wm-token-norm touch: each of vision, tactile at most once"):
        _Config(out=tmp_path, wm_token_norm=["touch"])

    with pytest.raises(VtdataError, match=r"wm_horizon must be in 0\.\.8"):
        _Config(out=tmp_path, wm_horizon=9)
    # every folder name Study.options makes reads back as its own options, one part per option changed
    import itertools

    from vtdata.eval.study import Study
    from vtdata.eval.study_config import ACTION_SCALES, HAND_INITS, StudyConfig, option_parts

    seen = {}
    for hand, constant, every, scale, touch, mpc, spread, sizes in itertools.product(
        HAND_INITS,
        (False, True),
        (0.0, 1.0, 0.25, 1e-05),
        ACTION_SCALES,
        (False, True),
        (False, True),
        (
            (1.0, 2.0, 0.0, 1.0),
            (2.0, 2.0, 0.0, 2.0),
            (1.0, 4.0, 2.0, 1.0),
            (0.5, 1e-05, 0.5, 1.5),
            (2.5, 1e20, 1.0, 0.5),
        ),
        ((36, 10, 12), (72, 10, 12), (36, 20, 3), (12, 3, 1)),
    ):
        cfg = StudyConfig(out=tmp_path, hand_init=hand, hand_constant=constant, subgoal_every=every,
                          action_scale=scale, touch_cost=touch, mpc=mpc, init_std=spread[0], bound=spread[1],
                          noise_beta=spread[2], first_spread=spread[3], population=sizes[0], iterations=sizes[1], horizon=sizes[2])  # fmt: skip
        parts = option_parts(Study(cfg, progress=False).plans)
        changed = (hand != "zero") + constant + (every != 0) + (scale != "shared") + touch + mpc
        changed += (spread[0] != 1.0) + (spread[1] != 2.0) + (spread[2] != 0.0) + (spread[3] != 1.0)
        changed += (sizes[0] != 36) + (sizes[1] != 10) + (sizes[2] != 12)
        assert len(parts) == changed, (Study(cfg, progress=False).plans.name, parts)
        assert parts not in seen.values()
        seen[cfg.out, hand, constant, every, scale, touch, mpc, spread, sizes] = parts
    phased = StudyConfig(out=tmp_path, subgoal_every=1.0, phase_subgoals=True, wrist_weight=3.0)
    assert option_parts(Study(phased, progress=False).plans) == {"every-1s", "phases", "wrist-3"}
    tight = dataclasses.replace(phased, object_tolerance=0.01)
    assert option_parts(Study(tight, progress=False).plans) == {"every-1s", "phases", "objects-0.01m", "wrist-3"}
    both = dataclasses.replace(tight, place_tolerance=0.005)
    assert option_parts(Study(both, progress=False).plans) == {
        "every-1s",
        "phases",
        "objects-0.01m",
        "place-0.005m",
        "wrist-3",
    }
    # every planning option the study names a folder by, each changed alone: one part of its own
    assert Study(StudyConfig(out=tmp_path), progress=False).options == ""
    alone = {"hand_init": "goal", "hand_constant": True, "grasp_spread": 0.5, "release_spread": 0.5,
             "wrist_angle_unit": 10.0, "phase_subgoals": True, "place_tolerance": 0.01, "wm_steps": 4000}  # fmt: skip
    names = [Study(StudyConfig(out=tmp_path, **{k: v}), progress=False).options for k, v in alone.items()]
    assert names == ["-hand-goal", "-hand-constant", "-grasp-0.5", "-release-0.5", "-angle-10", "-phases",
                     "-place-0.01m", "-wm-4000"]  # fmt: skip
    assert options_comparison(tmp_path) == ("", [])
    report("plan", "push", "vt", [False] * 8)
    report("plan-scale-task", "push", "vt", [True] * 7 + [False])
    report("plan-scale-task-touch-cost", "push", "vt", [True, True, False, False, True, True, True, False])
    log = TrialLog(
        tmp_path / "plan-hand-goal-scale-task" / "rack_plate" / "oracle.trials.jsonl", {"checkpoint": "oracle"}
    )
    for i, ok in enumerate([True, False, True]):
        log.add(i, {"seed": 10000 + i, "success": ok}, {"planner": "oracle"})
    table, rows = options_comparison(tmp_path)
    by = {(r["options"], r["task"], r["planner"]): r for r in rows}
    assert set(by) == {("scale-task", "push", "vt"), ("scale-task-touch-cost", "push", "vt"),
                       ("hand-goal-scale-task", "rack_plate", "oracle")}  # fmt: skip
    task = by["scale-task", "push", "vt"]
    assert task["against"]["options"] == "paper" and (task["against"]["only_a"], task["against"]["only_b"]) == (0, 7)
    assert task["against"]["p"] == pytest.approx(2 / 2**7)
    touch = by["scale-task-touch-cost", "push", "vt"]
    assert touch["against"]["options"] == "scale-task" and touch["successes"] == 5
    assert (touch["against"]["only_a"], touch["against"]["only_b"]) == (2, 0)
    rack = by["hand-goal-scale-task", "rack_plate", "oracle"]
    assert (rack["successes"], rack["trials"], rack["finished"]) == (2, 3, False) and "against" not in rack
    assert "2/3 (0.67" in table and "running" in table and "not run" in table


def test_every_recording_of_a_study_takes_the_settings_of_its_first(tmp_path, monkeypatch):
    """A study folder begun before a default changed (the hand drawn as meshes) records its held-out task
    and resumed tasks as it began, so one encoder sees one scene; a new folder takes today's defaults."""
    import vtdata.collect.record
    import vtdata.dataset.reader
    from teleop.env_config import EnvConfig
    from vtdata.eval.study import Study
    from vtdata.eval.study_config import StudyConfig

    began = EnvConfig(hand_visual="mesh")
    recorded = {"press_button"}

    class Dataset:
        def __init__(self, root):
            self.total_episodes = 40 if root.name in recorded else 0

        def env_config(self, **overrides):
            return dataclasses.replace(began, **overrides)

    seen = []
    monkeypatch.setattr(vtdata.dataset.reader, "is_dataset", lambda root: root.name in recorded)
    monkeypatch.setattr(vtdata.dataset.reader, "VtDataset", Dataset)
    monkeypatch.setattr(vtdata.collect.record, "record", lambda cfg, env=None, **k: seen.append((cfg.task, env)))
    study = Study(StudyConfig(out=tmp_path), progress=False)
    assert not study._record("press_button", 40)  # done
    assert study._record("rack_plate", 20)
    assert seen == [("rack_plate", began)] and seen[0][1].hand_visual == "mesh"
    recorded.clear()
    assert study._record("push", 40)
    assert seen[-1] == ("push", None)  # nothing recorded yet: the defaults


def test_the_rollouts_stage_adds_a_model_trained_by_a_later_command(tmp_path, monkeypatch):
    """``--planners vt`` then ``--planners v``: the second run scores both models (the first's report does
    not count as done for a model it lacks); a third finds both and does nothing."""
    import vtdata.eval.rollouts
    from vtdata.eval.study import Study
    from vtdata.eval.study_config import StudyConfig

    calls = []

    def evaluate(ckpts, names, tracker, cfg):
        calls.append(list(names))
        return {"per_task": {"push": {"models": {n: {} for n in names}}}}

    monkeypatch.setattr(vtdata.eval.rollouts, "evaluate_rollouts", evaluate)
    first = Study(StudyConfig(out=tmp_path, planners=("vt", "copy-last"), wm_steps=4000), progress=False)
    assert first.stage_rollouts() and calls == [["vt-wm-4000"]]
    assert not first.stage_rollouts()  # done
    later = Study(StudyConfig(out=tmp_path, planners=("v",), wm_steps=4000), progress=False)
    assert later.stage_rollouts() and calls[-1] == ["vt-wm-4000", "v-wm-4000"]
    assert not later.stage_rollouts() and len(calls) == 2
    assert json.loads(later.rollouts.read_text())["per_task"]["push"]["models"].keys() == {"vt-wm-4000", "v-wm-4000"}


def test_the_train_stage_passes_the_token_norm_to_each_model_it_fits(tmp_path, monkeypatch):
    """--wm-token-norm tactile: VT-WM standardizes its touch per token, V-WM (no touch) trains as the default's."""
    import vtdata.learning.train as train
    from vtdata.eval.study import Study
    from vtdata.eval.study_config import StudyConfig

    seen = {}
    monkeypatch.setattr(train, "train_world_model", lambda cfg, t, progress: seen.__setitem__(cfg.out.name, cfg))
    study = Study(StudyConfig(out=tmp_path, wm_token_norm=["tactile"]), progress=False)
    assert study.stage_train()
    assert seen["vt-token-tactile"].token_norm == ["tactile"] and seen["vt-token-tactile"].tactile
    assert seen["v-token-tactile"].token_norm == [] and not seen["v-token-tactile"].tactile
