"""``vtdata train-wm``: a world model trained on one or more datasets' latent caches, in a run folder.

A run folder is either new or resumed, never mixed: a folder that already holds files is refused
without ``resume``, and ``resume`` refuses settings that differ from the run's (naming each).
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError
from vtdata.learning.cache import cache_specs, load_caches
from vtdata.learning.encoders import tactile_encoders
from vtwm.diagnostics import imagination_report
from vtwm.model import PRESETS, ConfigError, WMConfig, check_token_norm, preset
from vtwm.train import TrainConfig, Trainer

logger = logging.getLogger(__name__)

CHECKPOINT = "ckpt.pt"
IMAGINATION = "imagination.json"  # copy-last baseline and action sensitivity of the trained model
# settings a resumed run may change: how long it runs and how often it reports
RESUMABLE = ("steps", "eval_every", "save_every")


@dataclass
class TrainWMConfig:
    """What ``vtdata train-wm`` trains, from what, into where.

    Attributes:
        dataset: Dataset folder(s); several (one per task, encoded by one `train-encoder` run) train one multi-task model.
        out: Run folder (ckpt.pt, log.jsonl, config.json).
        preset: Model preset: tiny or paper.
        tactile: Train on touch; --no-tactile trains the vision-only baseline (V-WM).
        finetune_tactile: Fine-tune the tactile encoder with the predictor, as the paper does with Sparsh (needs `vtdata encode DATASET --tactile-frames`).
        resume: Continue the run in out exactly where its checkpoint stopped.
        init_from: Start a new run from this checkpoint's weights (and input statistics) instead of a random
            initialization, with a fresh optimizer and schedule: training continued on more data (a held-out
            task's demonstrations added). The datasets must be encoded by the same encoders.
        plan_outcomes: Planner-outcome files (`vtdata eval-ranking --save-outcomes`, of the same encoders) to
            train on too: the imagined last frames and goal costs of CEM's candidates against the simulator's.
        token_norm: Streams standardized per token (vision, tactile): each token's own mean removed and
            scaled by its channel's spread about it, so a fingertip's contact weighs in the input rather
            than the pattern of the sensor at rest (per channel by default).
    """

    dataset: list[Path] = field(default_factory=list)
    out: Path = Path("runs/wm")
    preset: str = field(default="tiny", metadata={"choices": tuple(PRESETS)})
    tactile: bool = True
    finetune_tactile: bool = False
    resume: bool = False
    init_from: Path | None = None
    plan_outcomes: list[Path] = field(default_factory=list)
    token_norm: list[str] = field(default_factory=list, metadata={"choices": ("vision", "tactile")})

    def __post_init__(self) -> None:
        try:
            check_token_norm(self.token_norm, self.tactile, "--token-norm")
        except ConfigError as error:
            felt = not self.tactile and "tactile" in self.token_norm
            raise VtdataError(str(error) + (" (the vision-only model has no touch)" if felt else "")) from None
        if not self.dataset:
            raise VtdataError("train-wm needs at least one --dataset")
        self.plan_outcomes = [Path(p) for p in self.plan_outcomes]
        missing = [str(p) for p in self.plan_outcomes if not p.is_file()]
        if missing:
            raise VtdataError(f"--plan-outcomes: no such file(s): {', '.join(missing)}")
        self.dataset = [Path(d) for d in self.dataset]
        self.out = Path(self.out)
        resolved = [d.resolve() for d in self.dataset]
        if len(set(resolved)) < len(resolved):
            raise VtdataError(f"--dataset names a folder twice: {' '.join(map(str, self.dataset))}")
        if self.finetune_tactile and not self.tactile:
            raise VtdataError(
                "--finetune-tactile and --no-tactile exclude each other: the vision-only model has no touch"
            )
        if self.init_from is not None and self.resume:
            raise VtdataError("--init-from starts a new run; --resume continues one: give one of them")
        if self.preset not in PRESETS:
            raise VtdataError(f"Unknown --preset {self.preset!r}. Available presets: {', '.join(sorted(PRESETS))}")


def check_run_folder(cfg: TrainWMConfig) -> Path:
    """The checkpoint path, once the run folder is known to be new (or, resuming, to hold a run)."""
    out = cfg.out
    if out.exists() and not out.is_dir():
        raise VtdataError(f"--out {out} is a file; a run folder is a directory")
    ckpt = out / CHECKPOINT
    if cfg.resume:
        if not ckpt.is_file():
            raise VtdataError(f"--resume: no checkpoint at {ckpt}")
        return ckpt
    if ckpt.exists():
        raise VtdataError(f"{ckpt} exists; pass --resume to continue it, or choose another --out")
    if out.is_dir() and any(out.iterdir()):
        raise VtdataError(
            f"{out} already holds files but no checkpoint; a run folder must be new: choose another --out"
        )
    return ckpt


def resume_differences(run: Path, model: dict[str, Any], train: dict[str, Any], meta: dict[str, Any]) -> list[str]:
    """How the settings asked for differ from the run's own (its ``config.json``)."""
    path = run / "config.json"
    try:
        saved = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise VtdataError(f"{path} is unreadable ({exc}); the run cannot be resumed") from None
    problems = []
    defaults = {"model": asdict(WMConfig()), "train": asdict(TrainConfig())}
    for part, now in (("model", model), ("train", train)):
        then = saved.get(part, {})
        for key in sorted(set(then) | set(now)):
            if part == "train" and key in RESUMABLE:
                continue
            if key not in then and _plain(now.get(key)) == _plain(defaults[part].get(key)):
                continue  # a setting newer than the run, at its default: what the run trained with
            if _plain(then.get(key)) != _plain(now.get(key)):
                problems.append(f"{part}.{key}: run has {_plain(then.get(key))!r}, asked for {_plain(now.get(key))!r}")
    if [str(Path(d).resolve()) for d in saved.get("meta", {}).get("datasets", [])] != meta["datasets"]:
        problems.append(f"datasets: run has {saved.get('meta', {}).get('datasets')}, asked for {meta['datasets']}")
    return problems


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def train_world_model(cfg: TrainWMConfig, train: TrainConfig, progress: bool = True) -> dict[str, Any]:
    """Train (or resume) the run; returns ``{"step", "loss", "checkpoint", "trained"}`` (``trained``:
    steps taken by this call; 0 when the run had already reached ``train.steps``).

    One process at a time writes a run folder: a second gets one line naming the holder
    (:class:`vtdata.dataset.lock.FolderLock`, the datasets' lock)."""
    from vtdata.dataset.lock import FolderLock

    with FolderLock(cfg.out, "run folder"):
        return _train(cfg, train, progress)


def _train(cfg: TrainWMConfig, train: TrainConfig, progress: bool) -> dict[str, Any]:
    ckpt = check_run_folder(cfg)
    datasets = [d.resolve() for d in cfg.dataset]
    data = load_caches(datasets, use_tactile=cfg.tactile, tactile_frames=cfg.finetune_tactile)
    encoders = None
    if cfg.finetune_tactile:
        specs = {str(d): cache_specs(d)["tactile"] for d in datasets}
        if len(set(specs.values())) > 1:
            raise VtdataError(f"the datasets' tactile encoders differ: {specs}")
        encoders, _ = tactile_encoders(VtDataset(datasets[0]), specs[str(datasets[0])])
    shapes = {"vision_tokens": data.vision[0].shape[1], "vision_dim": data.vision[0].shape[2]}
    if data.tactile:
        shapes.update(tactile_tokens=data.tactile[0].shape[1], tactile_dim=data.tactile[0].shape[2])
    model_cfg = preset(cfg.preset, use_tactile=cfg.tactile, token_norm=tuple(cfg.token_norm), **shapes)
    train = TrainConfig(**{**asdict(train), "finetune_tactile": cfg.finetune_tactile})
    meta: dict[str, Any] = {"datasets": [str(d) for d in datasets]}  # eval-plan / -rollouts find the data here
    plans = None
    if cfg.plan_outcomes:
        from vtwm.plan_outcomes import PlanOutcomes, PlanOutcomesError

        try:
            plans = PlanOutcomes.load(cfg.plan_outcomes)
        except PlanOutcomesError as error:
            raise VtdataError(str(error)) from None
        meta["plan_outcomes"] = [str(p.resolve()) for p in cfg.plan_outcomes]
    if cfg.resume:
        problems = resume_differences(cfg.out, asdict(model_cfg), asdict(train), meta)
        if problems:
            raise VtdataError(f"Cannot resume {cfg.out} with other settings: " + "; ".join(problems))
    trainer = Trainer(data, model_cfg, train, cfg.out, tactile_encoders=encoders, meta=meta, plans=plans)
    if cfg.resume:
        trainer.load(ckpt)
    elif cfg.init_from is not None:
        trainer.initialize_from(Path(cfg.init_from))
    rows = trainer.fit(progress=progress)
    held_out = trainer.val_eps or trainer.train_eps
    imagination = imagination_report(trainer.model, data, held_out, seed=train.seed)
    imagination["split"] = "validation" if trainer.val_eps else "training (no episode held out)"
    (cfg.out / IMAGINATION).write_text(json.dumps(imagination, indent=2))
    return {
        "step": trainer.step,
        "loss": rows[-1]["loss"] if rows else None,
        "checkpoint": ckpt,
        "trained": len(rows),
        "imagination": imagination,
    }
