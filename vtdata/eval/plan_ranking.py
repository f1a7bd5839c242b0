"""Can a world model choose between a planner's candidates? Its imagined cost ranked against the true outcome.

A planner can only succeed if the cost it computes in imagination orders candidate plans as their real
outcomes would. :func:`rank_plans` measures that directly, without running trials: per trial seed and
subgoal, from the demonstrator's state as that subgoal's planning begins (the trial's start for the
first, the previous subgoal's state after), CEM's first draw of candidates is made exactly as the
planner makes it (its initial mean, hand, spread at that subgoal, clip and noise) and each candidate is

- run in the true simulator: the oracle's latent cost (its real last frame through the same scene
  encoder) and the privileged distance of where it ended to the subgoal state (wrist plus every
  object) [m];
- scored by the wrist term (the commanded end pose against the goal frame's, what ``--wrist-weight``
  adds; the same for every planner);
- imagined by each model, from the one-frame context a trial's CEM call starts from: its latent cost.

Per model: the Spearman correlation of its imagined cost with the oracle's latent cost (does it imagine
what happens?) and with the privileged distance (does it rank what gets there?), and the privileged
distance of the candidate it would pick, by its image term alone and by the planner's whole cost (image
term plus ``wrist_weight`` times the wrist term). Beside them: the oracle's, the wrist term's alone (what
copy-last, whose image term is the same for every candidate, picks), a random candidate's (the mean) and
the best candidate's. With ``near_goal`` the same from the subgoal's own state with ``near_goal`` times
the spread, where a planner's last calls decide.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from teleop.demos.milestones import Milestone
from teleop.env import SimEnv, SimState
from teleop.names import PALM_SITE
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError
from vtdata.eval.encoders import spearman
from vtdata.eval.observe import LiveEncoder, checkpoint_dataset, checkpoint_datasets
from vtdata.eval.plan import PlanEvalConfig, make_planner, setup_trial, subgoal_spread
from vtdata.eval.planners import (
    Goal,
    Observation,
    OraclePlanner,
    Planner,
    hand_moves,
    object_positions,
    state_distance,
)
from vtdata.eval.report import markdown_table, model_names
from vtdata.eval.trials import action_scale
from vtwm.cem import PLAN_DIM, cem, draw, initial_distribution
from vtwm.wrist_cost import with_wrist_term

logger = logging.getLogger(__name__)

# candidates from where the subgoal's planning begins; the same after CEM's refits on the wrist term alone;
# around the subgoal itself
KINDS = ("draw", "refined", "near")
REFERENCES = ("oracle", "wrist only", "random", "best")
WEIGHTS = (0.0, 0.3, 1.0, 3.0, 10.0)  # wrist weights the picks are also reported at (from the kept costs)


@dataclasses.dataclass
class _Model:
    name: str
    planner: Planner
    encoder: LiveEncoder


def rank_plans(
    checkpoints: list[str], cfg: PlanEvalConfig, dataset: list[Path] | None = None, near_goal: float = 0.0,
    progress: bool = True, refine: int = 0, save_outcomes: Path | None = None,
) -> dict:  # fmt: skip
    """Rank CEM's candidates in each checkpoint's imagination against the true simulator (see the module).

    Args:
        checkpoints: World-model checkpoints (``RUN/ckpt.pt``), trained on one dataset of ``cfg.task``'s
            scene encoder (their imagined costs are compared with the oracle's through it).
        cfg: The evaluation settings (protocol, subgoals, CEM, spreads, action scale, wrist term):
            ``cfg.trials`` seeds from ``cfg.seed``.
        dataset: The training datasets (default: those the checkpoints name).
        near_goal: Factor on the spread of candidates drawn at each subgoal's own state (0: none).
        refine: Also rank (kind ``refined``) candidates drawn, from where ``draw``'s are, after this many
            CEM iterations on the wrist term alone (0: none): plans the wrist term already likes, among
            which the image term decides in a planner's later iterations.
        save_outcomes: Also write every ranked candidate's true outcome here (:class:`vtwm.plan_outcomes.
            PlanOutcomes`: the one-frame context, its action chunks, the last frame's latent, the goal's),
            to train a model on (``train-wm --plan-outcomes``); from seeds apart from the trials'.

    Returns:
        ``summary`` (per kind of candidates and per planner: mean Spearman against the oracle's latent
        cost and the privileged distance, mean picked distance [m]) and ``rows`` (per seed, subgoal,
        kind and planner).
    """
    from vtwm.checkpoint import load_model

    if not checkpoints:
        raise VtdataError("rank_plans needs at least one world-model checkpoint (RUN/ckpt.pt)")
    if near_goal < 0:
        raise VtdataError(f"near_goal must be >= 0 (0: no candidates around the subgoal), got {near_goal}")
    if refine < 0:
        raise VtdataError(f"refine must be >= 0 CEM iterations (0: no refined candidates), got {refine}")
    models: list[_Model] = []
    roots, root = [], None
    names = model_names(checkpoints)
    image_cfg = dataclasses.replace(cfg, cost="latent", wrist_weight=0.0)
    loaded = []
    for name, spec in zip(names, checkpoints, strict=True):
        model, ckpt = load_model(Path(spec))
        here = checkpoint_dataset(Path(spec), ckpt, dataset, cfg.task)
        if root is not None and here != root:
            raise VtdataError(
                f"every checkpoint must plan through one dataset's encoders: {names[0]} uses {root}, {name} {here}"
            )
        root, roots = here, checkpoint_datasets(Path(spec), ckpt, dataset)
        loaded.append((name, model, LiveEncoder(here, ckpt)))
        identity = str(ckpt["encoder_identity"])
    assert root is not None
    if VtDataset(root).task != cfg.task:
        raise VtdataError(
            f"the checkpoints' dataset {root} was recorded for {VtDataset(root).task!r}, not {cfg.task!r}"
        )
    scale = action_scale(roots, root, cfg)
    for name, model, encoder in loaded:
        models.append(_Model(name, make_planner(name, image_cfg, root, scale, model, encoder), encoder))
    oracle = make_planner("oracle", image_cfg, root, scale)
    assert isinstance(oracle, OraclePlanner)
    tactile = any(m.encoder.use_tactile for m in models)
    env = SimEnv(cfg.task, VtDataset(root).env_config(render_tactile=tactile))
    palm = oracle.env.model.site(PALM_SITE).id
    unit = math.radians(cfg.wrist_angle_unit)
    rows: list[dict] = []
    candidates: list[dict] = []  # per seed, subgoal and kind: every candidate's costs, to weigh them afresh
    outcomes: list[dict[str, torch.Tensor]] = []  # per seed, subgoal and kind (with save_outcomes)

    def score(
        state: SimState, milestone: Milestone, spread: float, seed: int, kind: str, index: int, trial: int,
        refits: int = 0,
    ) -> None:  # fmt: skip
        frame = env.restore(state)
        assert frame is not None and milestone.frame.scene is not None
        goal = Goal.of_frame(models[0].encoder.encode_scene(milestone.frame.scene), milestone.frame)
        c = dataclasses.replace(cfg.cem.widened(spread), seed=seed)
        hand = goal.hand if c.hand_init == "goal" else float(frame.hand_state)
        start = (frame.wrist_pos.astype(np.float64), frame.wrist_quat.astype(np.float64))
        assert goal.wrist_quat is not None
        wrist = with_wrist_term(
            lambda x: torch.zeros(len(x)), scale, 1.0, start, (goal.wrist_pos, goal.wrist_quat), unit
        )
        mean, std = initial_distribution(c, PLAN_DIM, c.initial_mean(PLAN_DIM, hand))
        if refits:  # where CEM on the wrist term alone would draw after ``refits`` iterations
            found = cem(wrist, PLAN_DIM, dataclasses.replace(c, iterations=refits), mean)
            assert found.mean is not None and found.std is not None
            mean, std = found.mean, found.std
        plans = draw(mean, std, c, torch.Generator().manual_seed(seed))  # (P, H, 7)
        with torch.no_grad():
            true_cost = oracle.batched_cost(Observation(torch.zeros(0), None, torch.zeros(0), env.snapshot()), goal)
            real = true_cost(plans).numpy()  # (P,)
        if save_outcomes is not None:
            assert oracle.finals is not None
            outcomes.append({"actions": scale.to_chunks(plans), "final": oracle.finals, "goal": goal.latent,
                             "seed": torch.tensor(cfg.seed + trial)})  # fmt: skip
        ended, moved = [], []
        for p in range(len(plans)):  # the batch keeps every candidate's end state
            oracle.batch.load(p)
            wrist_now = oracle.env.data.site_xpos[palm]
            env_state = oracle.env.task.environment_state(oracle.env.data)
            ended.append(state_distance(wrist_now, env_state, goal))
            moved.append(float(np.linalg.norm(object_positions(env_state) - goal.objects, axis=1).sum()))
        privileged = np.asarray(ended)
        wrist_term = wrist(plans).numpy()
        base = {
            "trial": trial,
            "seed": cfg.seed + trial,
            "draw_seed": seed,
            "subgoal": index,
            "phase": milestone.phase,
            "kind": kind,
        }
        costs = {"oracle": real}
        for m in models:
            m.encoder.reset()
            vision, touch = m.encoder.encode(frame)
            if save_outcomes is not None:
                outcomes[-1].setdefault("vision", vision)
                if touch is not None:
                    outcomes[-1].setdefault("tactile", touch)
            obs = Observation(vision[None], None if touch is None else touch[None], torch.zeros(0, scale.chunk, 8))
            with torch.no_grad():
                costs[m.name] = m.planner.batched_cost(obs, goal)(plans).numpy()
        candidates.append({**base, "privileged": privileged.tolist(), "objects": moved, "wrist": wrist_term.tolist(),
                           "image": {k: v.tolist() for k, v in costs.items()}})  # fmt: skip
        for name, image in costs.items():
            whole = image + cfg.wrist_weight * wrist_term
            rows.append({**base, "planner": name,
                         "spearman_oracle": spearman(image, real) if name != "oracle" else 1.0,
                         "spearman_privileged": spearman(image, privileged),
                         "pick_m": float(privileged[int(np.argmin(whole))]),
                         "image_pick_m": float(privileged[int(np.argmin(image))])})  # fmt: skip
        wrist_pick = float(privileged[int(np.argmin(wrist_term))])
        for name, pick, rho in (
            ("wrist only", wrist_pick, spearman(wrist_term, privileged)),
            ("random", float(privileged.mean()), float("nan")),
            ("best", float(privileged.min()), float("nan")),
        ):
            rows.append({**base, "planner": name, "spearman_oracle": float("nan"), "spearman_privileged": rho,
                         "pick_m": pick, "image_pick_m": pick})  # fmt: skip

    try:
        for trial in tqdm(range(cfg.trials), desc=f"eval-ranking {cfg.task}", disable=not progress):
            seed = cfg.seed + trial
            demo = setup_trial(env, cfg, seed)
            befores = [demo.start, *demo.subgoals[:-1]]
            moves = hand_moves([float(m.frame.hand_state) for m in demo.subgoals], float(demo.start.frame.hand_state))
            for k, (before, milestone) in enumerate(zip(befores, demo.subgoals, strict=True)):
                spread = subgoal_spread(cfg, k, moves[k])
                score(before.state, milestone, spread, seed * 1000 + k, "draw", k, trial)
                if refine > 0:
                    score(before.state, milestone, spread, seed * 1000 + 250 + k, "refined", k, trial, refine)
                if near_goal > 0:
                    score(milestone.state, milestone, near_goal * spread, seed * 1000 + 500 + k, "near", k, trial)
    finally:
        env.close()
        oracle.close()
    if save_outcomes is not None:
        write_outcomes(outcomes, identity, save_outcomes)
    return {"task": cfg.task, "checkpoints": dict(zip(names, checkpoints, strict=True)), "dataset": str(root),
            "trials": cfg.trials, "seed": cfg.seed, "near_goal": near_goal, "refine": refine,
            "wrist_weight": cfg.wrist_weight,
            "population": cfg.cem.population, "summary": summarize(rows, [*names, *REFERENCES]),
            "picks_by_wrist_weight": picks_by_weight(candidates),
            "object_picks_by_wrist_weight": picks_by_weight(candidates, key="objects"), "rows": rows,
            "candidates": candidates}  # fmt: skip


def write_outcomes(records: list[dict[str, torch.Tensor]], identity: str, path: Path) -> None:
    """The ranked candidates' outcomes as one :class:`~vtwm.plan_outcomes.PlanOutcomes` file (tactile
    latents only where every record has them)."""
    from vtwm.plan_outcomes import PlanOutcomes

    def stack(key: str) -> torch.Tensor:
        return torch.stack([r[key] for r in records])

    touch = stack("tactile") if records and all("tactile" in r for r in records) else None
    PlanOutcomes(stack("vision"), touch, stack("actions"), stack("final"), stack("goal"), stack("seed"),
                 identity).save(path)  # fmt: skip
    logger.info("planner outcomes of %d start states written to %s", len(records), path)


def picks_by_weight(candidates: list[dict], weights: tuple[float, ...] = WEIGHTS, key: str = "privileged") -> dict:
    """Per kind of candidates, planner and wrist weight ``w`` (as text): the mean distance [m] (``key``:
    ``privileged``, wrist plus objects; ``objects``, the objects' alone) of the candidate that ``image + w *
    wrist`` picks, over the seeds and subgoals in ``candidates`` (see :func:`rank_plans`), beside the wrist
    term's own pick (``wrist only``) and the best candidate's: the wrist weight at which a model's image
    term helps, or hurts, without running a trial."""
    out: dict[str, dict] = {}
    for kind in KINDS:
        mine = [c for c in candidates if c["kind"] == kind]
        if not mine:
            continue
        table: dict[str, dict[str, float]] = {}
        for name in mine[0]["image"]:
            table[name] = {}
            for w in weights:
                picks = []
                for c in mine:
                    whole = np.asarray(c["image"][name]) + w * np.asarray(c["wrist"])
                    picks.append(c[key][int(np.argmin(whole))])
                table[name][f"{w:g}"] = float(np.mean(picks))
        table["wrist only"] = {"any": float(np.mean([c[key][int(np.argmin(c["wrist"]))] for c in mine]))}
        table["best"] = {"any": float(np.mean([min(c[key]) for c in mine]))}
        out[kind] = table
    return out


def summarize(rows: list[dict], planners: list[str]) -> dict:
    """Per kind of candidates and planner: the means over rows (Spearman where defined) and how many."""
    out: dict[str, dict] = {}
    for kind in KINDS:
        for name in planners:
            mine = [r for r in rows if r["kind"] == kind and r["planner"] == name]
            if not mine:
                continue

            def mean(key: str, mine: list[dict] = mine) -> float:
                values = [r[key] for r in mine if np.isfinite(r[key])]
                return float(np.mean(values)) if values else float("nan")

            out.setdefault(kind, {})[name] = {
                "spearman_oracle": mean("spearman_oracle"),
                "spearman_privileged": mean("spearman_privileged"),
                "pick_m": mean("pick_m"),
                "image_pick_m": mean("image_pick_m"),
                "rows": len(mine),
            }
    return out


def ranking_markdown(reports: list[dict]) -> str:
    """One table over tasks: per task, kind of candidates and planner, the summary's means."""

    def f(x: float, scale: float = 1.0, digits: int = 2) -> str:
        return "—" if not np.isfinite(x) else f"{x * scale:.{digits}f}"

    lines = []
    for report in reports:
        for kind, planners in report["summary"].items():
            for name, s in planners.items():
                lines.append([report["task"], kind, name, f(s["spearman_oracle"]), f(s["spearman_privileged"]),
                              f(s["image_pick_m"], 100, 1), f(s["pick_m"], 100, 1), str(s["rows"])])  # fmt: skip
    weight = reports[0]["wrist_weight"] if reports else 0.0
    by_weight = []
    for report in reports:
        objects = report.get("object_picks_by_wrist_weight", {})
        for kind, table in report.get("picks_by_wrist_weight", {}).items():
            moved = objects.get(kind, {})

            def both(name: str, w: str, table: dict = table, moved: dict = moved) -> str:
                alone = f(moved[name][w], 100, 1) if name in moved else "—"
                return f"{f(table[name][w], 100, 1)} / {alone}"

            refs = f"wrist only {both('wrist only', 'any')}, best {both('best', 'any')}"
            for name, picks in table.items():
                if name not in ("wrist only", "best"):
                    by_weight.append([report["task"], kind, name, *(both(name, w) for w in picks), refs])
    header = ["task", "candidates", "planner", "Spearman vs oracle latent", "Spearman vs privileged", "pick, image term [cm]",
              f"pick, image + wrist x{weight:g} [cm]", "n"]  # fmt: skip
    text = markdown_table(header, lines)
    if by_weight:
        weights = next(iter(next(iter(reports[0]["picks_by_wrist_weight"].values())).values()))
        text += (
            "\nPicked candidate's distance to the subgoal, wrist plus objects / objects alone [cm], by the "
            "wrist weight of the cost:\n\n"
        )
        text += markdown_table(["task", "candidates", "planner", *(f"w = {w}" for w in weights), "references [cm]"],
                               by_weight)  # fmt: skip
    return text
