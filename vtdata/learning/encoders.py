"""The encoders a dataset is seen through: training the offline autoencoders on its frames, and
building any encoder from its spec (``ae``, ``cosmos:SOURCE``, ``sparsh:SOURCE``)."""

from __future__ import annotations

import logging
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError
from vtwm.encoders.base import FrameDecoder, FrameEncoder

logger = logging.getLogger(__name__)

OBJECTIVES = ("pixels", "objects", "metric")
METRIC_LOSSES = ("linear", "log", "rank")  # as vtwm.encoders.conv_ae.METRIC_LOSSES (not imported: torch)
BASE_LR = 2e-3  # the autoencoders' learning rate (vtwm.encoders.train_autoencoder's default)
PAIR_GAP = 5  # frames between the two tactile images Sparsh reads (0.17 s at 30 Hz)
VISION_SPECS = "ae, cosmos:FOLDER_OR_HUB_ID"
TACTILE_SPECS = "ae, sparsh:FOLDER_OR_HUB_ID"


@dataclass
class EncoderTrainConfig:
    """What ``vtdata train-encoder`` does.

    Attributes:
        datasets: Dataset folder(s); several (one per task) train one pair saved into each.
        steps: Optimizer steps per autoencoder.
        every: Use every N-th frame of each episode.
        seed: Seed of the initialization and the batches.
        scene_hw: Scene frames are resized to this (height, width) [px].
        tactile_hw: Tactile frames are resized to this (height, width) [px].
        objective: pixels (every pixel's reconstruction error counts the same) or objects (pixels near the
            task objects and the hand, projected from the recorded poses, weigh object_weight times more, so
            small objects are not given up for the background).
            metric: objects, and the scene latents' pairwise L2 distances trained to follow the
            distances of the recorded object and wrist positions (privileged state, used only to train;
            the encoder still sees pixels only), so a latent cost ranks states by where the objects are.
        object_weight: Extra weight at the objects' and the hand's centres with objectives objects, metric.
        metric_weight: Weight of the distance-matching loss with objective metric.
        metric_loss: linear (distances scaled to a mean of 1 compared: far pairs dominate) or log (their
            logarithms compared: near pairs count as much) or rank (linear, and which of two frames is
            nearer a third ordered as their states are: how CEM ranks candidates against a goal).
        metric_neighbours: With objective metric, build each batch of random frames and this many of
            each one's nearest states (recorded or candidate, within its task; 0: random frames only,
            nearly all pairs tens of cm apart), so the loss sees the few-cm pairs a planner's last CEM
            iterations choose between.
        candidates: Also train the scene encoder on the states a planner's candidates reach: from every
            candidate_stride-th recorded frame, this many random plans drawn as CEM draws them run in
            the simulator, their end frames (and, for objectives objects and metric, their object and
            wrist positions) added to the recorded ones (0: recorded frames only).
        candidate_stride: Recorded frames between the start states of those plans.
        candidate_spreads: Multiples of CEM's initial spread those plans are drawn with, ``candidates``
            plans each (below 1: the narrower spreads of CEM's later iterations, ending near one another).
        planner_states: After training, refine the scene encoder on the states a planner is fooled by
            (hard negatives, :func:`vtdata.learning.planner_states.planner_frames`): from every
            planner_stride-th recorded frame, CEM with the true simulator plans through the scene
            encoder's own latent cost towards the recorded state planner_ahead s later, and this many
            of its lowest-cost candidates' end frames are added with their object and wrist positions;
            the scene encoder then trains planner_steps more steps on everything (0: no refinement).
            Needs objective metric.
        planner_stride: Recorded frames between those start states.
        planner_ahead: Time from a start state to its goal [s] (the study's subgoals are 1 s apart).
        planner_steps: Optimizer steps of each refinement, at a quarter of the first training's rate.
        planner_rounds: Refinements, each mining the states the encoder refined so far is fooled by.
            The searches keep each finished start state in ``DIR/encoders/planner_states/`` until the
            encoders are saved, so an interrupted refinement resumes its search.
        refine: Do not train from scratch: start from the encoders already saved in the (first)
            dataset and only refine the scene encoder (the tactile one is kept as it is).
    """

    datasets: list[Path] = field(default_factory=list)
    steps: int = 1500
    every: int = 3
    seed: int = 0
    scene_hw: tuple[int, int] = (64, 96)
    tactile_hw: tuple[int, int] = (48, 64)
    objective: str = field(default="pixels", metadata={"choices": OBJECTIVES})
    object_weight: float = 20.0
    metric_weight: float = 1.0
    metric_loss: str = field(default="linear", metadata={"choices": METRIC_LOSSES})
    metric_neighbours: int = 0
    candidates: int = 0
    candidate_stride: int = 30
    candidate_spreads: tuple[float, ...] = (1.0,)
    planner_states: int = 0
    planner_stride: int = 60
    planner_ahead: float = 1.0
    planner_steps: int = 500
    planner_rounds: int = 1
    refine: bool = False

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise VtdataError(f"Unknown --objective {self.objective!r}. Valid: {', '.join(OBJECTIVES)}")
        if self.object_weight < 0:
            raise VtdataError(f"--object-weight must be >= 0, got {self.object_weight}")
        if not self.metric_weight >= 0:  # also nan
            raise VtdataError(f"--metric-weight must be >= 0, got {self.metric_weight}")
        if self.metric_loss not in METRIC_LOSSES:
            raise VtdataError(f"Unknown --metric-loss {self.metric_loss!r}. Valid: {', '.join(METRIC_LOSSES)}")
        if not self.datasets:
            raise VtdataError("train-encoder needs at least one dataset")
        if self.metric_neighbours < 0 or (self.metric_neighbours and self.objective != "metric"):
            raise VtdataError(
                f"--metric-neighbours must be >= 0, and > 0 only with --objective metric; got {self.metric_neighbours}"
                f" with --objective {self.objective}"
            )
        self.candidate_spreads = tuple(float(v) for v in self.candidate_spreads)
        if not self.candidate_spreads or not all(v > 0 for v in self.candidate_spreads):
            raise VtdataError(f"--candidate-spreads must be numbers > 0, got {list(self.candidate_spreads)}")
        if self.candidates < 0 or self.candidate_stride < 1:
            raise VtdataError(
                f"--candidates must be >= 0 and --candidate-stride >= 1, got {self.candidates} and {self.candidate_stride}"
            )
        if self.planner_states < 0 or (self.planner_states and self.objective != "metric"):
            raise VtdataError(
                f"--planner-states must be >= 0, and > 0 only with --objective metric (the refinement trains the "
                f"latent distances on the states' true positions); got {self.planner_states} with --objective "
                f"{self.objective}"
            )
        if min(self.planner_stride, self.planner_steps, self.planner_rounds) < 1 or not self.planner_ahead > 0:
            raise VtdataError(
                f"--planner-stride, --planner-steps and --planner-rounds must be >= 1 and --planner-ahead > 0 [s], got "
                f"{self.planner_stride}, {self.planner_steps}, {self.planner_rounds}, {self.planner_ahead}"
            )
        if self.refine and not self.planner_states:
            raise VtdataError("--refine only runs the planner-state refinement: give --planner-states N (> 0)")
        if self.steps < 1 or self.every < 1:
            raise VtdataError(f"--steps and --every must be >= 1, got {self.steps} and {self.every}")
        self.datasets = [Path(d) for d in self.datasets]
        check_frame_sizes(self.scene_hw, self.tactile_hw)


def check_frame_sizes(scene_hw: tuple[int, int], tactile_hw: tuple[int, int] = (48, 64)) -> None:
    """Raise, before any frame is read, when the autoencoders cannot take these sizes [px]."""
    from vtwm.encoders import ConvAEConfig
    from vtwm.errors import VtwmError

    for flag, hw in (("--scene-hw", scene_hw), ("--tactile-hw", tactile_hw)):
        if len(hw) != 2 or min(hw) < 1:
            raise VtdataError(f"{flag} takes a height and a width > 0 [px], got {' '.join(map(str, hw))}")
        try:
            ConvAEConfig(input_hw=(int(hw[0]), int(hw[1])))
        except VtwmError as e:
            raise VtdataError(f"{flag} {' '.join(map(str, hw))}: {e} (such as 64 96 or 96 160)") from None


def train_encoders(config: EncoderTrainConfig) -> dict[str, list[Path]]:
    """Train a scene and a tactile autoencoder on every ``every``-th frame of the dataset(s).

    With several datasets (the tasks of one multi-task model), one pair is trained on the frames of
    all and saved into each dataset's encoders folder, so their latent caches share one identity.
    Returns each encoder's saved files.
    """
    from vtwm.encoders import ConvAEConfig, ConvAutoencoder, resize_frames, train_autoencoder

    datasets = [VtDataset(r) for r in config.datasets]
    models: dict[str, ConvAutoencoder] = {}
    if config.refine:  # checked before any frame is read
        models = {name: ConvAutoencoder.load(datasets[0].encoder_path(name)) for name in ("scene", "tactile")}
        if tuple(models["scene"].config.input_hw) != tuple(config.scene_hw):
            raise VtdataError(
                f"--refine: the saved scene encoder sees {models['scene'].config.input_hw}, not --scene-hw "
                f"{' '.join(map(str, config.scene_hw))}; pass its size"
            )
    scene: list[np.ndarray] = []
    tactile: list[np.ndarray] = []
    weights: list[np.ndarray] = []
    states: list[np.ndarray] = []
    groups: list[int] = []  # the dataset of each scene frame: the metric loss compares states within one

    def add_states(points: np.ndarray, ds: VtDataset, k: int) -> None:  # (T, O + 1, 3) of the frames just added
        groups.extend([k] * len(points))
        if config.objective in ("objects", "metric"):
            weights.extend(point_weights(ds, points, config.scene_hw, config.object_weight).astype(np.float16))
        if config.objective == "metric":
            states.extend(points.reshape(len(points), -1))

    for k, ds in enumerate(datasets):
        # --refine keeps the tactile encoder, so its frames are not read
        cameras = [schema.SCENE_KEY, *(() if config.refine else (schema.tactile_key(f) for f in ds.fingers))]
        for e in tqdm(range(ds.total_episodes), desc=f"read frames of {ds.root.name}", leave=False):
            episode = ds.episode(e, cameras)
            videos = episode.videos
            # kept at the models' input sizes (the memory of 4-6x fewer pixels): resized now as they would be
            scene += list(resize_frames(videos[schema.SCENE_KEY][:: config.every], config.scene_hw))
            for key in cameras[1:]:
                tactile += list(resize_frames(videos[key][:: config.every], config.tactile_hw))
            add_states(recorded_points(episode.columns)[:: config.every], ds, k)
        if config.candidates:
            from vtdata.learning.candidates import candidate_frames

            ends, points = candidate_frames(
                ds, config.candidates, config.candidate_stride, seed=config.seed, spreads=config.candidate_spreads
            )
            scene += list(resize_frames(ends, config.scene_hw))
            add_states(points, ds, k)
    if not scene:
        raise VtdataError(f"{', '.join(str(r) for r in config.datasets)}: no frames to train the encoders on")
    state = _padded(states) if states else None
    group = np.asarray(groups) if state is not None and len(datasets) > 1 else None  # tasks apart

    def fit(ae: ConvAutoencoder, frames: list[np.ndarray], steps: int, scene: bool, lr: float = BASE_LR) -> None:
        """Train ``ae`` on ``frames``; the scene encoder with the loss weights and the states as they are now."""
        history = train_autoencoder(
            ae, np.stack(frames), steps, lr=lr, seed=config.seed, weights=np.stack(weights) if scene and weights else None,
            states=state if scene else None, metric_weight=config.metric_weight, metric_loss=config.metric_loss,
            groups=group if scene else None, neighbours=config.metric_neighbours if scene and state is not None else 0,
        )  # fmt: skip
        logger.info("%s autoencoder: loss %.4f -> %.4f on %d frames", ae.name, history[0], history[-1], len(frames))

    if not config.refine:
        for name, frames, hw in (("scene", scene, config.scene_hw), ("tactile", tactile, config.tactile_hw)):
            models[name] = ConvAutoencoder(ConvAEConfig(input_hw=hw), name)
            fit(models[name], frames, config.steps, name == "scene")
    for _ in range(config.planner_rounds if config.planner_states else 0):
        from vtdata.learning.planner_states import planner_frames

        models["scene"].eval()
        for k, ds in enumerate(datasets):
            ends, points, _, _ = planner_frames(
                ds, models["scene"], config.planner_states, config.planner_stride, config.planner_ahead,
                seed=config.seed, cache=_planner_cache(ds),
            )  # fmt: skip
            scene += list(resize_frames(ends, config.scene_hw))
            add_states(points, ds, k)
        state = _padded(states)
        group = np.asarray(groups) if len(datasets) > 1 else None
        fit(models["scene"], scene, config.planner_steps, True, lr=BASE_LR / 4)
    paths: dict[str, list[Path]] = {}
    for name, ae in models.items():
        paths[name] = [ds.encoder_path(name) for ds in datasets]
        paths[name][0].parent.mkdir(exist_ok=True)
        ae.save(paths[name][0])
        for path in paths[name][1:]:
            path.parent.mkdir(exist_ok=True)
            shutil.copyfile(paths[name][0], path)
    for ds in datasets:  # the searches' results only served to resume them
        shutil.rmtree(_planner_cache(ds), ignore_errors=True)
    return paths


def _planner_cache(ds: VtDataset) -> Path:
    """Where the planner-state searches keep each finished start state until the encoders are saved."""
    return ds.encoder_path("scene").parent / "planner_states"


def _padded(states: list[np.ndarray]) -> np.ndarray:
    """``(N, K)``: each state vector zero-padded to the widest (tasks with fewer objects), which leaves
    the distances between states of one task as they were."""
    width = max(len(s) for s in states)
    return np.stack([np.pad(s, (0, width - len(s))) for s in states])


def recorded_points(columns: dict) -> np.ndarray:
    """Per frame, each task object's position, then the wrist's ``(T, O + 1, 3)`` [m] (recorded state)."""
    env = np.stack(list(columns[schema.ENV_KEY])).astype(np.float64)
    wrist = np.stack(list(columns[schema.STATE_KEY]))[:, None, :3].astype(np.float64)
    return np.concatenate([env.reshape(len(env), -1, 7)[..., :3], wrist], axis=1)


def point_weights(dataset: VtDataset, points: np.ndarray, hw: tuple[int, int], weight: float) -> np.ndarray:
    """Per frame, a loss weight map ``(T, h, w)``: 1 everywhere plus ``weight`` at each of the world
    points ``(T, P, 3)`` [m] (the task objects and the palm) as ``dataset``'s scene camera sees them,
    falling off as a Gaussian about 4 cm wide at the point."""
    from teleop.camera import project
    from teleop.scene import SCENE_FOVY

    cfg = dataset.env_config()
    h, w = hw
    cam_pos, cam_target = np.asarray(cfg.camera_pos), np.asarray(cfg.camera_target)
    px = project(points, cam_pos, cam_target, SCENE_FOVY, h, w)  # (T, P, 2) at the model's input size
    depth = np.linalg.norm(points - cam_pos, axis=-1)  # (T, P) [m]
    focal = 0.5 * h / np.tan(np.deg2rad(SCENE_FOVY) / 2)
    sigma = np.maximum(focal * 0.04 / depth, 1.0)  # [px]
    rows, cols = np.mgrid[0:h, 0:w]
    du = cols[None, None] - px[..., 0, None, None]
    dv = rows[None, None] - px[..., 1, None, None]
    blobs = np.exp(-(du**2 + dv**2) / (2 * sigma[..., None, None] ** 2)).sum(1)  # (T, h, w)
    return (1.0 + weight * blobs).astype(np.float32)


def share_encoders(source: Path, target: Path) -> list[Path]:
    """Copy ``source``'s trained offline encoders into ``target`` (a dataset recorded later, to be seen
    through the same encoders: a held-out task); returns the files copied (none when already there)."""
    src, dst = VtDataset(source), VtDataset(target)
    copied = []
    for name in ("scene", "tactile"):
        if not src.encoder_path(name).is_file():
            raise VtdataError(f"{source} has no trained {name} encoder; run `vtdata train-encoder {source}` first")
        if not dst.encoder_path(name).is_file():
            dst.encoder_path(name).parent.mkdir(exist_ok=True)
            shutil.copyfile(src.encoder_path(name), dst.encoder_path(name))
            copied.append(dst.encoder_path(name))
    return copied


def scene_encoder(dataset: VtDataset, spec: str) -> FrameEncoder:
    """``ae`` (the dataset's trained autoencoder) or ``cosmos:SOURCE`` (folder or hub id)."""
    from vtwm.encoders import ConvAutoencoder

    if spec == "ae":
        return ConvAutoencoder.load(dataset.encoder_path("scene"))
    if spec.startswith("cosmos:"):
        from vtwm.encoders.cosmos import CosmosTokenizer

        return CosmosTokenizer(spec.removeprefix("cosmos:"))
    raise VtdataError(f"Unknown vision encoder {spec!r}. Valid: {VISION_SPECS}")


def scene_decoder(dataset: VtDataset, spec: str, purpose: str) -> FrameDecoder:
    """The vision encoder ``spec``, which must have a decoder (for ``purpose``)."""
    encoder = scene_encoder(dataset, spec)
    if not isinstance(encoder, FrameDecoder):
        raise VtdataError(f"the vision encoder {spec} has no decoder; {purpose} needs decoded frames")
    return encoder


def tactile_encoder(dataset: VtDataset, spec: str, finger: str) -> tuple[FrameEncoder, bool]:
    """(encoder, takes frame pairs): ``ae`` or ``sparsh:SOURCE`` (with the sensor's recorded background)."""
    from vtwm.encoders import ConvAutoencoder

    if spec == "ae":
        return ConvAutoencoder.load(dataset.encoder_path("tactile")), False
    if spec.startswith("sparsh:"):
        from vtwm.encoders.sparsh import SparshEncoder

        return SparshEncoder(spec.removeprefix("sparsh:"), dataset.background(finger)), True
    raise VtdataError(f"Unknown tactile encoder {spec!r}. Valid: {TACTILE_SPECS}")


def tactile_encoders(
    dataset: VtDataset, spec: str, fingers: Sequence[str] | None = None
) -> tuple[list[FrameEncoder], bool]:
    """One tactile encoder per sensor (in the dataset's sensor order) sharing one module, and whether
    it reads frame pairs: what :class:`vtwm.encoders.finetune.TactileFinetuner` fine-tunes."""
    fingers = list(fingers if fingers is not None else dataset.fingers)
    if spec == "ae":
        encoder, pairs = tactile_encoder(dataset, spec, fingers[0])
        return [encoder] * len(fingers), pairs
    from vtwm.encoders.sparsh import SparshEncoder

    encoders = [tactile_encoder(dataset, spec, f)[0] for f in fingers]
    first = encoders[0]
    for enc in encoders[1:]:  # one set of weights, each with its own background
        if isinstance(enc, SparshEncoder) and isinstance(first, SparshEncoder):
            enc.model = first.model
    return encoders, True
