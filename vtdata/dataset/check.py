"""What a dataset holds (``vtdata info``) and whether all of it is sound (``vtdata info --check``)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError


def quick_problem(root: Path) -> str | None:
    """What keeps LeRobot from loading the dataset, found without decoding anything (None: nothing)."""
    from vtdata.dataset import journal

    if journal.pending(root):
        return f"an episode save was interrupted (its journal is still there): run `vtdata repair {root}`"
    try:
        _ = VtDataset(root).lerobot_meta
    except VtdataError as exc:
        return f"{exc}; `vtdata repair {root}` may fix it"
    return None


def summarize(root: Path) -> dict[str, Any]:
    """Episodes, frames, fps, task, outcomes per demonstrator mode and features of a dataset (and, under
    ``problem``, what would keep LeRobot from loading it)."""
    ds = VtDataset(root)
    problem = quick_problem(root)
    episodes = ds.episodes()
    modes = Counter(e.mode for e in episodes)
    return {
        "path": str(root),
        "codebase_version": ds.info.get("codebase_version"),
        "robot_type": ds.robot_type,
        "layout": 1 if ds.legacy else 2,
        "episodes": ds.total_episodes,
        "frames": ds.total_frames,
        "fps": ds.fps,
        "task": ds.task,
        "tasks": sorted({e.task for e in episodes}),
        "instruction": ds.instruction,
        "source": ds.recording.source,
        "contact": ds.recording.contact,
        "success_rate": (sum(e.success for e in episodes) / len(episodes)) if episodes else None,
        "modes": dict(modes),
        "successes_per_mode": {m: sum(e.success for e in episodes if e.mode == m) for m in modes},
        "features": {k: {"dtype": v["dtype"], "shape": list(v["shape"])} for k, v in ds.features.items()},
        "problem": problem,
    }


def check_dataset(root: Path) -> list[str]:
    """Every problem found, one line each (empty: LeRobot loads the dataset, every episode's rows and
    video frames are there and decode, the counts agree and vtdata's metadata is complete)."""
    problems: list[str] = []
    try:
        ds = VtDataset(root)
        _ = ds.spec
    except VtdataError as exc:
        return [str(exc)]
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        LeRobotDataset(ds.repo_id, root=ds.root, video_backend="pyav")
    except Exception as exc:  # whatever LeRobot raises
        problems.append(f"LeRobot cannot load {root}: {type(exc).__name__}: {str(exc).splitlines()[0][:300]}")
    try:
        records = ds.episodes()
    except VtdataError as exc:
        return [*problems, str(exc)]
    if len(records) != ds.total_episodes:
        problems.append(f"meta/info.json counts {ds.total_episodes} episodes, the data hold {len(records)}")
    if sum(r.length for r in records) != ds.total_frames:
        problems.append(
            f"meta/info.json counts {ds.total_frames} frames, the data hold {sum(r.length for r in records)}"
        )
    if [r.index for r in records] != list(range(len(records))):
        problems.append("episode indices are not 0..N-1 in order")
    missing = [f for f in ds.fingers if f not in ds.backgrounds and ds.recording.source == "sim"]
    if missing:
        problems.append(f"no tactile background for {', '.join(missing)}")
    for record in records:
        if record.index >= ds.total_episodes:
            continue
        try:
            episode = ds.episode(record.index)
        except VtdataError as exc:
            problems.append(f"episode {record.index}: {exc}")
            continue
        for key, frames in episode.videos.items():
            want = tuple(ds.features[key]["shape"])
            if frames.shape[1:] != want:
                problems.append(f"episode {record.index}: {key} frames are {frames.shape[1:]}, features say {want}")
        if schema.STATE_KEY in episode.columns and len(episode.columns[schema.STATE_KEY]) != record.length:
            problems.append(
                f"episode {record.index}: {len(episode.columns[schema.STATE_KEY])} rows, {record.length} expected"
            )
    return problems
