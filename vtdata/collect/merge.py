"""The merge of ``--workers`` / ``--ray`` shards into OUT, by LeRobot's ``aggregate_datasets``.

The finished episodes of the shards are merged after OUT's own, in shard order: the dataset then holds
the same episodes, in the same order, as ``--workers 1`` would have written, in the same files (one data
and one video file per episode and stream: ``concatenate_videos=False``, ``concatenate_data=False``).

The merge never leaves OUT half-written: the merged dataset is built beside it (``OUT.merging``) and
checked, then ``OUT -> OUT.old``, ``OUT.merging -> OUT``, the shards and ``OUT.old`` are deleted.
:func:`settle_merge` completes or undoes a merge that was killed, from which of those folders exist;
``--resume`` runs it and merges whatever a killed recording left in its shards before recording more.
"""

from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Callable
from pathlib import Path

from vtdata.dataset.lock import FolderLock
from vtdata.dataset.reader import RAW_DIR, VtDataset, is_dataset, raw_log_path
from vtdata.dataset.recorder import repair
from vtdata.errors import VtdataError

logger = logging.getLogger(__name__)

LEROBOT_ENTRIES = ("meta", "data", "videos")  # what aggregate_datasets writes
STAGING = "staging"  # under OUT.shards: the sources as the merge reads them (see stage_episode_metadata)
STALE_ENTRIES = ("latents",)  # caches of the episodes before the merge: rebuilt by `vtdata encode`


def shards_root(out: Path) -> Path:
    return out.with_name(out.name + ".shards")


def _merging(out: Path) -> Path:
    return out.with_name(out.name + ".merging")


def _old(out: Path) -> Path:
    return out.with_name(out.name + ".old")


def pending(out: Path) -> bool:
    """Whether a parallel recording into ``out`` left shards or an unfinished merge."""
    return any(p.exists() for p in (shards_root(out), _merging(out), _old(out)))


def settle_merge(out: Path) -> None:
    """Finish or undo a merge into ``out`` that was killed (the caller holds ``out``'s lock)."""
    old, merging = _old(out), _merging(out)
    if old.exists() and not out.exists():  # killed between the two renames
        if merging.exists():
            logger.info("completing the merge into %s that was interrupted", out)
            merging.rename(out)  # it was checked before the first rename
        else:
            old.rename(out)
    if old.exists():  # swapped: the shards' episodes are in out
        shutil.rmtree(shards_root(out), ignore_errors=True)
        shutil.rmtree(old)
    elif merging.exists():  # never swapped: the shards still hold their episodes
        shutil.rmtree(merging)


def finish_pending(out: Path, exist: str) -> None:
    """Before recording into ``out``: what an interrupted parallel recording left is merged
    (``resume``), removed (``overwrite``) or refused (``error``, naming the way on)."""
    if not pending(out):
        return
    if exist == "error":
        raise VtdataError(
            f"{shards_root(out)} holds episodes of a parallel recording into {out} that was interrupted: "
            "pass --resume to merge them and go on, or --overwrite to start over"
        )
    lock = FolderLock(out)
    shards_lock = FolderLock(shards_root(out), "shards")  # a parallel recording into out still running
    try:
        if exist == "overwrite":
            for path in (shards_root(out), _merging(out), _old(out)):
                shutil.rmtree(path, ignore_errors=True)
            return
        settle_merge(out)
        merged = merge_shards(out)
        if merged:
            logger.warning("merged %d finished episode(s) of an interrupted parallel recording into %s", merged, out)
    finally:
        shards_lock.release()
        lock.release()


def _shard_sources(out: Path, clean: frozenset[str] = frozenset()) -> list[Path]:
    """The shards holding finished episodes, each settled and repaired unless its worker reported a
    clean end (``clean``: shard names), locked while read."""
    sources = []
    for shard in sorted(p for p in shards_root(out).glob("shard-*") if p.is_dir()):
        lock = FolderLock(shard)  # a worker of a killed recording that still runs is named here
        try:
            if is_dataset(shard):
                if shard.name not in clean:
                    repair(shard)  # an interrupted save settled, its leftovers removed
                if VtDataset(shard).total_episodes > 0:
                    sources.append(shard)
        finally:
            lock.release()
    return sources


def merge_shards(out: Path, clean: frozenset[str] = frozenset()) -> int:
    """Merge the finished episodes of ``out``'s shards after its own (the caller holds ``out``'s lock);
    returns how many were merged. The shards are deleted once their episodes are in ``out``. ``clean``:
    the shards whose workers ended cleanly (not repaired first)."""
    from lerobot.datasets.aggregate import aggregate_datasets

    sources = _shard_sources(out, clean) if shards_root(out).exists() else []
    if not sources:
        shutil.rmtree(shards_root(out), ignore_errors=True)
        return 0
    before = VtDataset(out).total_episodes if is_dataset(out) else 0  # out's own episodes
    own = before > 0
    counts = [VtDataset(s).total_episodes for s in sources]
    roots = ([out] if own else []) + sources
    merging = _merging(out)
    shutil.rmtree(merging, ignore_errors=True)
    staging = shards_root(out) / STAGING
    shutil.rmtree(staging, ignore_errors=True)
    # Each source file is copied, not appended: the files stay one per episode, as one process writes them.
    # LeRobot's packing re-muxes the growing destination video for every file appended to it, which is
    # quadratic in the episodes (64 push episodes: 59 s of a 192 s recording). The same holds for the
    # episodes' metadata, which LeRobot always packs: each source is read from a staged copy that holds
    # it in one file (64 episodes: 5.5 s of a 10.3 s merge).
    staged = [stage_episode_metadata(root, staging / f"{k:03d}-{root.name}") for k, root in enumerate(roots)]
    aggregate_datasets(
        repo_ids=[f"vtdata/{r.name}" for r in roots],
        aggr_repo_id=f"vtdata/{out.name}",
        roots=staged,
        aggr_root=merging,
        concatenate_videos=False,
        concatenate_data=False,
    )
    shutil.rmtree(staging, ignore_errors=True)
    fix_episode_file_indices(merging)
    _carry_files(out if own else None, sources, merging)
    merged = sum(counts)
    problems = _check_merged(merging, before + merged, range(before, before + merged), _boundaries(before, counts))
    if problems:
        shutil.rmtree(merging)
        raise VtdataError(f"merging {shards_root(out)} into {out} gave an unsound dataset: {problems[0]}")
    out.mkdir(parents=True, exist_ok=True)
    out.rename(_old(out))
    merging.rename(out)
    shutil.rmtree(shards_root(out))
    shutil.rmtree(_old(out))
    return merged


def stage_episode_metadata(root: Path, staged: Path) -> Path:
    """``root`` as LeRobot reads it, with its episodes' metadata in one file: ``root`` itself when it is
    already (that file's episode-file indices fixed in place, :func:`fix_episode_file_indices`), else a
    copy in ``staged`` (data, videos and the other metadata hard-linked; ``root`` is not changed).
    ``vtdata record`` writes one metadata file per episode, so that a kill loses nothing; LeRobot's
    aggregation appends each of them to its growing destination file, re-reading and rewriting it every
    time."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    episodes = Path("meta") / "episodes"
    files = sorted((root / episodes).glob("chunk-*/file-*.parquet"))
    if len(files) <= 1:
        fix_episode_file_indices(root)
        return root
    for entry in root.iterdir():
        if entry.name in LEROBOT_ENTRIES:
            shutil.copytree(entry, staged / entry.name, copy_function=_link, ignore=_skip_episodes(root))
    table = pa.concat_tables([pq.read_table(f) for f in files])
    for name in ("meta/episodes/chunk_index", "meta/episodes/file_index"):
        if name in table.column_names:
            field = table.schema.field(name)
            table = table.set_column(table.column_names.index(name), field, pa.array([0] * table.num_rows, field.type))
    target = staged / episodes / "chunk-000" / "file-000.parquet"
    target.parent.mkdir(parents=True)
    pq.write_table(table, target)
    return staged


def _skip_episodes(root: Path) -> Callable[[str, list[str]], list[str]]:
    meta = str(root / "meta")
    return lambda folder, names: ["episodes"] if folder == meta else []


def fix_episode_file_indices(root: Path) -> int:
    """Make each row's ``meta/episodes/{chunk,file}_index`` name the file it is in; returns the rows fixed.

    LeRobot 0.6.1's ``aggregate_datasets`` writes wrong ones for the sources after the first (all rows
    land in ``file-000``, some say ``file-001``); LeRobot's loader reads every file and does not notice,
    but a later aggregation of that dataset opens the named file and fails. Each file is replaced whole
    (written beside it, then renamed), so a kill leaves the old or the new one."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    fixed = 0
    for path in sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet")):
        chunk, file = int(path.parent.name.split("-")[1]), int(path.stem.split("-")[1])
        table = pq.read_table(path)
        names = ("meta/episodes/chunk_index", "meta/episodes/file_index")
        if any(n not in table.column_names for n in names):
            continue
        want = (chunk, file)
        wrong = sum(int(v != w) for n, w in zip(names, want, strict=True) for v in table.column(n).to_pylist())
        if not wrong:
            continue
        for name, value in zip(names, want, strict=True):
            i = table.column_names.index(name)
            column = pa.array([value] * table.num_rows, type=table.schema.field(name).type)
            table = table.set_column(i, table.schema.field(name), column)
        tmp = path.with_name(path.name + ".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, path)
        fixed += wrong
    return fixed


def _boundaries(before: int, counts: list[int]) -> list[int]:
    """The first and last episode of each source, after ``before`` episodes: where the merge's offsets change."""
    edges: set[int] = set()
    start = before
    for count in counts:
        edges.update((start, start + count - 1))
        start += count
    return sorted(edges)


def _check_merged(root: Path, episodes: int, merged: range, decode: list[int]) -> list[str]:
    """Whether LeRobot loads the merged dataset with ``episodes`` episodes (its load notices a missing
    file), vtdata reads a record for each, each ``merged`` episode's rows are contiguous and each stream
    spans as long as the episode, and the first and last frames of each ``decode`` episode (each source's
    first and last, where the merge's offsets change) decode as that episode's. The shards' frames were
    checked as they were saved; decoding every merged episode's took a third of the merge (0.11 s each)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    try:
        ds = LeRobotDataset(f"vtdata/{root.name}", root=root, video_backend="pyav")
        records = VtDataset(root).episodes()
    except Exception as exc:  # whatever LeRobot raises
        return [f"it does not load: {type(exc).__name__}: {str(exc).splitlines()[0][:300]}"]
    if ds.num_episodes != episodes or len(records) != episodes:
        return [f"{ds.num_episodes} episodes in LeRobot's metadata, {len(records)} records, {episodes} expected"]
    meta = ds.meta
    names = ["dataset_from_index", "dataset_to_index", "length"]
    names += [f"videos/{key}/{end}_timestamp" for key in meta.video_keys for end in ("from", "to")]
    column = {name: list(meta.episodes[name]) for name in names}  # read once: a column read copies it
    problems = []
    for e in merged:
        first, end, length = (int(column[k][e]) for k in names[:3])
        previous = int(column["dataset_to_index"][e - 1]) if e > 0 else 0
        if first != previous or end - first != length:
            problems.append(f"episode {e}: rows {first}-{end} for {length} frames after row {previous}")
        for key in meta.video_keys:
            span = column[f"videos/{key}/to_timestamp"][e] - column[f"videos/{key}/from_timestamp"][e]
            if abs(span * meta.fps - length) > 0.5:
                problems.append(f"episode {e}: {key} spans {span:.3f} s for {length} frames")
    for e in decode:
        start, end = (int(column[k][e]) for k in ("dataset_from_index", "dataset_to_index"))
        for index in (start, end - 1):
            try:
                item = ds[index]
            except Exception as exc:  # whatever the decoder raises
                problems.append(f"episode {e}, frame {index}: {type(exc).__name__}: {str(exc)[:200]}")
                continue
            if int(item["episode_index"]) != e:
                problems.append(f"frame {index} belongs to episode {int(item['episode_index'])}, not {e}")
    return problems


def _link(src: str | Path, dst: str | Path) -> None:
    Path(dst).parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst)
    except OSError:  # another file system
        shutil.copy2(src, dst)


def _carry_files(own: Path | None, sources: list[Path], merging: Path) -> None:
    """Raw logs renumbered to the merged episode indices, and ``own``'s other vtdata files."""
    offset = 0
    for root in [own] if own is not None else []:
        for entry in root.iterdir():
            if entry.name in LEROBOT_ENTRIES or entry.name == RAW_DIR:
                continue
            if entry.name in STALE_ENTRIES:
                logger.warning("%s describes the episodes before the merge: not carried over", entry)
                continue
            if entry.is_dir():
                shutil.copytree(entry, merging / entry.name, copy_function=_link)
            else:
                _link(entry, merging / entry.name)
    for root in ([own] if own is not None else []) + sources:
        count = VtDataset(root).total_episodes
        for i in range(count):
            log = raw_log_path(root, i)
            if log.is_file():
                _link(log, raw_log_path(merging, offset + i))
        offset += count
