"""The recorder's write sessions read only the last row of the episodes table: the same answers as
LeRobot's full table for what a session asks, the full table for anything else, and a dataset LeRobot
reads as if its own resume had written it."""

from __future__ import annotations

import numpy as np
from lerobot.datasets.io_utils import load_episodes
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from teleop.env import EnvConfig, SimEnv
from vtdata.collect.record import frame_record, recording_spec
from vtdata.dataset import write_session
from vtdata.dataset.reader import VtDataset
from vtdata.dataset.recorder import Recorder
from vtdata.dataset.write_session import LatestEpisodes


def test_a_write_session_reads_the_last_row_and_the_dataset_grows_as_with_lerobots_resume(tmp_path):
    env = SimEnv("push", EnvConfig(camera_height=32, camera_width=48))
    root = tmp_path / "ds"
    frame = env.reset(0)
    with Recorder(root, recording_spec(env)) as recorder:
        for e in range(4):  # episodes 1.. open their session through write_session.resume
            for _ in range(2 + e):
                recorder.add_frame(frame_record(frame, [0, 0, 0, 1, 0, 0, 0, 0], env.task.instruction, "test"))
            recorder.save_episode(seed=e, mode="success", success=False)
    env.close()
    full = load_episodes(root)
    latest = LatestEpisodes(root, 4)
    assert len(latest) == 4 and latest._full is None  # nothing but the last row read
    for index in (-1, 3):
        assert {k: latest[index][k] for k in full[-1]} == dict(full[-1])
    assert latest[1]["episode_index"] == 1 and latest._full is not None  # any other row: LeRobot's table
    assert [ep["length"] for ep in LatestEpisodes(root, 4)] == [2, 3, 4, 5]
    dataset = LeRobotDataset("vtdata/t", root=root, video_backend="pyav")
    assert dataset.num_episodes == 4 and dataset.num_frames == 14
    assert [int(i) for i in dataset.hf_dataset["index"]] == list(range(14))
    np.testing.assert_array_equal(dataset[13]["episode_index"].numpy(), 3)
    assert [r.seed for r in VtDataset(root).episodes()] == [0, 1, 2, 3]
    session = write_session.resume(LeRobotDataset, "vtdata/t", root)
    assert session.meta.total_episodes == 4 and session.meta.episodes[-1]["dataset_to_index"] == 14
    session.finalize()
