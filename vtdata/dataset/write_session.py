"""Opening a LeRobot write session on an existing dataset without reading its whole episodes table.

``LeRobotDataset.resume`` loads ``meta/episodes/`` through Hugging Face ``datasets`` (a parquet-to-arrow
conversion of every episodes file). The recorder opens one write session per episode (so a crash leaves
every finished episode loadable), and each resumed session writes its episode into new files, so that load
grew with the dataset: about 3 s per episode at 16 episodes here, quadratic over a recording. A write
session only asks the table for its length and its last row (where the last episode's frames, videos and
metadata rows went); :class:`LatestEpisodes` answers those from that one row, read with pyarrow, and
loads the full table (LeRobot's ``load_episodes``) for anything else.
"""

from __future__ import annotations

import logging
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from lerobot.datasets import lerobot_dataset
from lerobot.datasets.dataset_metadata import CODEBASE_VERSION, LeRobotDatasetMetadata
from lerobot.datasets.io_utils import load_episodes, load_info, load_stats, load_tasks
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.utils import check_version_compatibility

logger = logging.getLogger(__name__)


class LatestEpisodes:
    """The episodes table as a write session uses it: ``len()`` and the last row; anything else loads
    LeRobot's full table and is answered by it.

    Args:
        root: Dataset folder.
        total: Episodes in the dataset (``meta/info.json``).
    """

    def __init__(self, root: Path, total: int) -> None:
        import pyarrow.parquet as pq

        self._root, self._total = Path(root), int(total)
        self._full: Any = None
        files = sorted((self._root / "meta" / "episodes").rglob("*.parquet"))
        rows = pq.read_table(files[-1]).to_pylist() if files else []
        last = max(rows, key=lambda r: r["episode_index"]) if rows else None
        if last is None or last["episode_index"] != self._total - 1:  # not the layout expected: read it all
            logger.debug("%s: last episodes file does not end the table; loading it whole", root)
            self._full = load_episodes(self._root)
        self._last = last

    def _table(self) -> Any:
        if self._full is None:
            self._full = load_episodes(self._root)
        return self._full

    def __len__(self) -> int:
        return self._total

    def __getitem__(self, index: Any) -> Any:
        if self._full is None and isinstance(index, int) and index in (-1, self._total - 1):
            return self._last
        return self._table()[index]

    def __iter__(self) -> Any:
        return iter(self._table())

    def __getattr__(self, name: str) -> Any:  # filter, select, column access, ...: LeRobot's own table
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._table(), name)


class WriteSessionMetadata(LeRobotDatasetMetadata):
    """LeRobot's metadata with :class:`LatestEpisodes` for the episodes table."""

    def _load_metadata(self) -> None:
        self.info = load_info(self.root)
        check_version_compatibility(self.repo_id, self._version, CODEBASE_VERSION)
        self.tasks = load_tasks(self.root) if self.total_tasks > 0 else None
        self.episodes = LatestEpisodes(self.root, self.total_episodes) if self.total_episodes > 0 else None
        self.stats = load_stats(self.root)


@contextmanager
def _metadata_class(cls: type) -> Any:
    original = lerobot_dataset.LeRobotDatasetMetadata
    lerobot_dataset.LeRobotDatasetMetadata = cls  # what LeRobotDataset.resume instantiates
    try:
        yield
    finally:
        lerobot_dataset.LeRobotDatasetMetadata = original


def resume(dataset_class: type[LeRobotDataset], repo_id: str, root: Path, **kwargs: Any) -> LeRobotDataset:
    """``dataset_class.resume(repo_id, root=root, **kwargs)`` (a LeRobotDataset class) with
    :class:`WriteSessionMetadata`."""
    with _metadata_class(WriteSessionMetadata):
        return dataset_class.resume(repo_id, root=root, **kwargs)
