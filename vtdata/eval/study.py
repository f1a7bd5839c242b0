"""``vtdata study``: the CPU-scale planning study, one command, resumable stage by stage.

Stages, each skipped when its output is already there (so a study can span sessions and survive a
kill between stages; a stage cut short redoes only its unfinished part):

1. ``record``: scripted demonstrations (with failures) of each training task;
2. ``encoders``: one pair of offline encoders on all of them; ``encode``: each dataset's latent cache;
3. ``ranking``: whether the scene encoder's latent distance ranks states by object distance;
4. ``train``: a tiny VT-WM and a tiny V-WM on all training tasks (``imagination.json`` beside each);
5. ``rollouts``: ``eval-rollouts`` of both; ``plan_ranking``: CEM's first candidates ranked in their
   imagination against the simulator under the planning options (``eval-ranking``, one file per task);
6. ``plan``: ``eval-plan`` under the paper's protocol on every training task, for the oracle, both
   models and the copy-last floor (one file per task and planner);
7. ``held_out``: the held-out task recorded, training continued from both models with it added, and
   ``eval-plan`` on it;
8. ``report``: ``report.md`` / ``report.json`` with every table and interval.
"""

from __future__ import annotations

import json
import logging
import shutil
from dataclasses import fields
from pathlib import Path

from teleop.env_config import EnvConfig
from vtdata.errors import VtdataError
from vtdata.eval.stage_times import StageClock, StageTimes
from vtdata.eval.study_config import OPTION_STAGES, STAGES, StudyConfig

logger = logging.getLogger(__name__)

NEAR_GOAL = 0.25  # the ranking stage's candidates around the subgoal: this share of CEM's initial spread
REFINE = 5  # the plan_ranking stage's refined candidates: after this many CEM iterations on the wrist term
CLOCK_EVERY = 30.0  # [s]: how often a running stage adds its time to stages.json
FEELING = ("oracle", "vt")  # the planners that can score touch (--touch-cost)
COST_ORDER = ["copy-last", "random", "v", "vt", "oracle"]


class Study:
    """Runs the stages of one study folder (see the module docstring)."""

    def __init__(self, config: StudyConfig, progress: bool = True) -> None:
        self.cfg, self.progress = config, progress
        self.out = config.out
        self.times = StageTimes(self.out / "stages.json")

    # --- paths ------------------------------------------------------------------------------------
    @property
    def timings_path(self) -> Path:
        """``stages.json``: each stage's wall time (see :mod:`vtdata.eval.stage_times`)."""
        return self.times.path

    def data(self, task: str) -> Path:
        return self.out / "data" / task

    def run_dir(self, name: str) -> Path:
        return self.out / "runs" / name

    def run_name(self, model: str, suffix: str = "") -> str:
        """The run folder's name of ``model`` (vt, v) trained by this study: ``vt``, ``vt-wm-4000`` (see
        :attr:`trained`), with the held-out training's ``suffix`` (``vt+rack_plate``)."""
        return f"{model}{self.trained}{suffix}"

    @property
    def reports(self) -> Path:
        return self.out / "reports"

    @property
    def options(self) -> str:
        """The planning options other than the paper's, as a name suffix (``-hand-hold-constant-every-1s``;
        "" under the paper's): the plan stages keep their evaluations in ``reports/plan<options>`` and the
        report is ``report<options>.md``, so one study folder compares protocols on the same data and
        models, and a finished evaluation is never taken for one of other settings."""
        c, parts = self.cfg, []
        defaults = {f.name: f.default for f in fields(StudyConfig)}

        def changed(name: str) -> bool:
            return getattr(c, name) != defaults[name]

        if changed("hand_init"):
            parts.append(f"hand-{c.hand_init}")
        if changed("hand_constant"):
            parts.append("constant" if parts else "hand-constant")
        if changed("subgoal_every"):
            parts.append(f"every-{c.subgoal_every:g}s")
        if changed("phase_subgoals"):
            parts.append("phases")
        if changed("action_scale"):
            parts.append(f"scale-{c.action_scale}")
        for name in ("touch_cost", "mpc"):
            if changed(name):
                parts.append(name.replace("_", "-"))
        for name, label in (("init_std", "std"), ("bound", "bound"), ("first_spread", "first"),
                            ("grasp_spread", "grasp"), ("release_spread", "release")):  # fmt: skip
            if changed(name):
                parts.append(f"{label}-{getattr(c, name):g}")
        if changed("object_tolerance"):
            parts.append(f"objects-{c.object_tolerance:g}m")
        if changed("place_tolerance"):
            parts.append(f"place-{c.place_tolerance:g}m")
        if changed("redemo_distance"):
            parts.append(f"redemo-{c.redemo_distance:g}m")
        if changed("final_success"):
            parts.append("final-success")
        for name, label in (("noise_beta", "noise"), ("wrist_weight", "wrist"), ("wrist_angle_unit", "angle")):
            if changed(name):
                parts.append(f"{label}-{getattr(c, name):g}")
        for name in ("population", "iterations", "horizon"):
            if changed(name):
                parts.append(f"{name}-{getattr(c, name)}")
        return "".join(f"-{p}" for p in parts) + self.trained + self.continued

    @property
    def trained(self) -> str:
        """``-wm-N`` when the world models train other steps than the default's (``runs/vt-wm-4000``: other
        runs, so a finished run is never resumed under another learning-rate schedule, and other results),
        ``-sampling-H`` when their sampling loss rolls out another horizon (``runs/vt-sampling-8``), and
        ``-token-tactile`` when they standardize streams per token (``--wm-token-norm``); "" for the default's."""
        steps, horizon, norm = self.cfg.wm_steps, self.cfg.wm_horizon, self.cfg.wm_token_norm
        return (
            (f"-wm-{steps}" if steps != StudyConfig.wm_steps else "")
            + (f"-sampling-{horizon}" if horizon != StudyConfig.wm_horizon else "")
            + ("-token-" + "-".join(norm) if norm else "")
        )

    @property
    def rollouts(self) -> Path:
        """The rollouts stage's report (``rollouts-wm-N.json`` for models of other steps, see :attr:`trained`)."""
        return self.reports / f"rollouts{self.trained}.json"

    @property
    def continued(self) -> str:
        """``-continue-N`` when the held-out training runs other steps than the default's (its runs and the
        results of planning with them are other ones), else ""."""
        steps = self.cfg.continue_steps
        return f"-continue-{steps}" if steps != StudyConfig.continue_steps else ""

    @property
    def plan_ranking(self) -> Path:
        """Where the plan_ranking stage keeps its reports, one per task (under the planning options, as
        :attr:`plans`)."""
        return self.reports / f"plan_ranking{self.options}"

    @property
    def plans(self) -> Path:
        """Where the plan stages keep their evaluations (see :attr:`options`)."""
        return self.reports / f"plan{self.options}"

    # --- stages -----------------------------------------------------------------------------------
    def run(self, stages: tuple[str, ...] = STAGES) -> Path:
        """Run ``stages`` in order (skipping what is done); returns the report's path."""
        self.out.mkdir(parents=True, exist_ok=True)
        for stage in stages:
            with StageClock(self.times, self.timing_key(stage), CLOCK_EVERY) as clock:
                clock.did = bool(getattr(self, f"stage_{stage}")())
        return self.reports / f"report{self.options}.md"

    def timing_key(self, stage: str) -> str:
        """The stage's name in ``stages.json``: the stages that plan (and the report) carry the planning
        options (``plan-hand-goal-constant``), so runs of other options in the same folder keep their own
        times; ``train`` and ``rollouts`` carry the training's steps where not the default's (``train-wm-4000``);
        the stages every option shares (record ... ranking) count once."""
        if stage in OPTION_STAGES:
            return f"{stage}{self.options}"
        return f"{stage}{self.trained}" if stage in ("train", "rollouts") else stage

    def timings(self) -> dict[str, float]:
        """This study's stage times [s] (its options' own planning stages), by stage name."""
        saved = self.times.read()
        return {s: saved[self.timing_key(s)] for s in STAGES if self.timing_key(s) in saved}

    def _record(self, task: str, episodes: int) -> bool:
        from vtdata.collect.record import RecordConfig, record
        from vtdata.dataset.reader import VtDataset, is_dataset

        root = self.data(task)
        have = VtDataset(root).total_episodes if is_dataset(root) else 0
        if have >= episodes:
            return False
        exist = "resume" if have else ("overwrite" if root.exists() else "error")
        cfg = RecordConfig(task=task, episodes=episodes - have, out=root, seed=self.cfg.seed, failure_rate=self.cfg.failure_rate, exist=exist, max_seconds=40.0, workers=self.cfg.workers)  # fmt: skip
        record(cfg, self._recorded_env(), progress=self.progress)
        return True

    def _recorded_env(self) -> EnvConfig | None:
        """The simulation settings of the study's first recording (None before it: the defaults), so
        every task of one study, the held-out one and resumed recordings too, shows the same scene even
        where a later release changed a default (e.g. ``hand_visual``)."""
        from vtdata.dataset.reader import VtDataset, is_dataset

        for task in [*self.cfg.tasks, self.cfg.held_out]:
            if is_dataset(self.data(task)):
                return VtDataset(self.data(task)).env_config(menagerie_root=None)
        return None

    def stage_record(self) -> bool:
        return any([self._record(t, self.cfg.episodes) for t in self.cfg.tasks])

    def stage_encoders(self) -> bool:
        from vtdata.dataset.reader import VtDataset
        from vtdata.learning.encoders import EncoderTrainConfig, train_encoders

        roots = [self.data(t) for t in self.cfg.tasks]
        if all(VtDataset(r).encoder_path("scene").is_file() for r in roots):
            return False
        cfg = EncoderTrainConfig(
            roots,
            steps=self.cfg.encoder_steps,
            scene_hw=tuple(self.cfg.scene_hw),  # type: ignore[arg-type]
            objective=self.cfg.objective,
            candidates=self.cfg.encoder_candidates,
            planner_states=self.cfg.encoder_planner_states,
        )
        train_encoders(cfg)
        return True

    def _encode(self, root: Path) -> bool:
        from vtdata.learning.cache import EncodeConfig, encode_dataset, find_cache

        try:
            find_cache(root)
            return False
        except VtdataError:
            encode_dataset(EncodeConfig(root))
            return True

    def stage_encode(self) -> bool:
        return any([self._encode(self.data(t)) for t in self.cfg.tasks])

    def stage_ranking(self) -> bool:
        from vtdata.eval.encoders import candidate_ranking, latent_ranking

        path = self.reports / "ranking.json"
        if path.is_file():
            return False
        self.reports.mkdir(parents=True, exist_ok=True)
        ranking = {t: latent_ranking(self.data(t)) for t in self.cfg.tasks}
        seeds = list(range(10000, 10000 + self.cfg.ranking_seeds))  # none: not measured
        if seeds:
            for task in self.cfg.tasks:
                candidates = candidate_ranking(
                    self.data(task), task, seeds, self.cfg.population, self.cfg.horizon, near_goal=NEAR_GOAL
                )
                ranking[task]["near_goal"] = candidates.pop("near_goal")  # the cost's precision where plans end
                ranking[task]["candidates"] = candidates
        path.write_text(json.dumps(ranking, indent=2, default=float))
        return True

    def _train(self, name: str, datasets: list[Path], tactile: bool, steps: int, init_from: Path | None = None) -> bool:
        from vtdata.learning.train import TrainWMConfig, train_world_model
        from vtwm.checkpoint import load_checkpoint
        from vtwm.train import TrainConfig

        out = self.run_dir(name)
        ckpt = out / "ckpt.pt"
        resume = ckpt.is_file()
        if resume and int(load_checkpoint(ckpt)["step"]) >= steps and (out / "imagination.json").is_file():
            return False
        if not resume and out.exists():
            shutil.rmtree(out)  # a run that never reached its first checkpoint
        train = TrainConfig(
            steps=steps,
            batch_size=self.cfg.batch_size,
            val_fraction=self.cfg.val_fraction,
            save_every=100,
            horizon=self.cfg.wm_horizon,
        )
        norm = [n for n in self.cfg.wm_token_norm if tactile or n == "vision"]  # V-WM has no touch to standardize
        cfg = TrainWMConfig(
            dataset=datasets, out=out, tactile=tactile, resume=resume, init_from=None if resume else init_from,
            token_norm=norm,
        )  # fmt: skip
        train_world_model(cfg, train, progress=self.progress)
        return True

    def stage_train(self) -> bool:
        roots = [self.data(t) for t in self.cfg.tasks]
        names = [n for n in ("vt", "v") if n in self.cfg.planners]
        did = [self._train(self.run_name(n), roots, n == "vt", self.cfg.wm_steps) for n in names]
        return any(did)

    def stage_rollouts(self) -> bool:
        from vtdata.eval.report import model_names
        from vtdata.eval.rollouts import RolloutEvalConfig, evaluate_rollouts

        path = self.rollouts
        done = set()  # the models a report from an earlier run of the stage (other planners) has
        if path.is_file():
            done = {m for r in json.loads(path.read_text()).get("per_task", {}).values() for m in r.get("models", {})}
        wanted = [n for n in ("vt", "v") if n in self.cfg.planners or self.run_name(n) in done]
        ckpts = [self.run_dir(self.run_name(n)) / "ckpt.pt" for n in wanted]
        names = model_names(ckpts)
        if not ckpts or set(names) <= done:
            return False
        report = evaluate_rollouts(ckpts, names, None, RolloutEvalConfig())
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(report, indent=2, default=float))
        return True

    def stage_plan_ranking(self) -> bool:
        import dataclasses

        from vtdata.eval.plan_ranking import rank_plans
        from vtdata.eval.report import model_names

        trials = self.cfg.plan_ranking_trials
        ckpts = [self.run_dir(self.run_name(n)) / "ckpt.pt" for n in ("vt", "v") if n in self.cfg.planners]
        ckpts = [c for c in ckpts if c.is_file()]
        if not trials or not ckpts:
            return False
        did = False
        for task in self.cfg.tasks:
            path = self.plan_ranking / f"{task}.json"
            if path.is_file() and set(model_names(ckpts)) <= set(json.loads(path.read_text())["checkpoints"]):
                continue
            cfg = dataclasses.replace(self.cfg.plan_eval_config(task), trials=trials)
            report = rank_plans([str(c) for c in ckpts], cfg, None, NEAR_GOAL, self.progress, REFINE)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(report, indent=2, default=float))
            did = True
        return did

    def _plan(self, task: str, planner: str, run_suffix: str = "") -> bool:
        from vtdata.eval.planners import REFERENCES
        from vtdata.eval.trial_log import plain
        from vtdata.eval.trials import evaluate_plans

        path = self.plans / task / f"{planner}.json"
        if path.is_file():
            return False
        cost = "latent+touch" if self.cfg.touch_cost and planner in FEELING else "latent"
        cfg = self.cfg.plan_eval_config(task, cost)
        roots = [self.data(t) for t in self.cfg.tasks] + ([self.data(task)] if task not in self.cfg.tasks else [])
        spec = planner if planner in REFERENCES else str(self.run_dir(self.run_name(planner, run_suffix)) / "ckpt.pt")
        log = path.with_suffix(".trials.jsonl")  # a study killed mid-task keeps its finished trials
        dataset = roots if planner in REFERENCES else None
        result = evaluate_plans(spec, cfg, dataset, self.progress, log=log)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=2, default=plain))
        log.unlink(missing_ok=True)
        return True

    def stage_plan(self) -> bool:
        # the quick planners first, the oracle (minutes per plan) last: an interrupted study keeps the most
        return any([self._plan(t, p) for p in sorted(self.cfg.planners, key=COST_ORDER.index) for t in self.cfg.tasks])

    def stage_held_out(self) -> bool:
        from vtdata.learning.encoders import share_encoders

        task = self.cfg.held_out
        did = self._record(task, self.cfg.held_out_episodes)
        share_encoders(self.data(self.cfg.tasks[0]), self.data(task))
        did = self._encode(self.data(task)) or did
        roots = [self.data(t) for t in [*self.cfg.tasks, task]]
        steps = self.cfg.continue_steps
        suffix = f"+{task}{self.continued}"  # runs/vt+rack_plate
        for name in ("vt", "v"):
            if name in self.cfg.planners:
                base = self.run_dir(self.run_name(name)) / "ckpt.pt"
                did = self._train(self.run_name(name, suffix), roots, name == "vt", steps, init_from=base) or did
        for planner in sorted(self.cfg.planners, key=COST_ORDER.index):
            did = self._plan(task, planner, suffix) or did
        return did

    def stage_report(self) -> bool:
        from vtdata.eval.study_report import write_study_report

        write_study_report(self)
        return True
