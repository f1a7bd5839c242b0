"""The dataset layer: the one place that knows a vtdata dataset on disk.

- :mod:`~vtdata.dataset.schema`: feature keys, shapes, the frame builder.
- :mod:`~vtdata.dataset.spec`: :class:`RecordingSpec` / :class:`RecordingInfo`, the typed recording
  description and where it lives (LeRobot's features, MCAP metadata).
- :mod:`~vtdata.dataset.reader`: :class:`VtDataset`, the reader every command goes through.
- :mod:`~vtdata.dataset.recorder`: crash-safe writes through LeRobot; :mod:`~vtdata.dataset.encoding`.
- :mod:`~vtdata.dataset.legacy`: datasets of earlier releases, and ``vtdata upgrade``.
"""

from vtdata.dataset.reader import Episode, EpisodeRecord, VtDataset, dataset_for_task, is_dataset
from vtdata.dataset.spec import RecordingInfo, RecordingSpec

__all__ = ["Episode", "EpisodeRecord", "RecordingInfo", "RecordingSpec", "VtDataset", "dataset_for_task", "is_dataset"]
