"""vtdata's sequential encoder writes what LeRobot's threaded streaming encoder writes."""

import av
import numpy as np
import pytest
from lerobot.datasets.video_utils import StreamingVideoEncoder

from vtdata.dataset.encoding import SequentialVideoEncoder
from vtdata.dataset.recorder import video_encoder


def _frames(n=40, shape=(48, 64)):
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (*shape, 3), dtype=np.uint8)
    return [np.roll(base, 2 * i, axis=1) for i in range(n)]


def _small_recorder(root, **options):
    """A recorder of 32 x 48 scene and 24 x 32 tactile frames, one environment value."""
    from teleop.env_config import EnvConfig
    from vtdata.dataset import RecordingInfo, RecordingSpec, schema
    from vtdata.dataset.recorder import Recorder

    features = schema.build_features((32, 48), (24, 32), ["box.x"])
    info = RecordingInfo("test", "test", ("box",), schema.FINGERS, env=EnvConfig())
    return Recorder(root, RecordingSpec(info, features), **options)


def _small_frame(rng, state=None):
    """One frame for :func:`_small_recorder`: random images, the given state (zeros by default)."""
    from vtdata.dataset import schema

    frame = {
        schema.SCENE_KEY: rng.integers(0, 255, (32, 48, 3), dtype=np.uint8),
        schema.STATE_KEY: np.zeros(31, np.float32) if state is None else state,
        schema.FORCE_KEY: np.zeros(12, np.float32),
        schema.ENV_KEY: np.zeros(1, np.float32),
        schema.ACTION_KEY: np.zeros(8, np.float32),
        schema.SUCCESS_KEY: np.array([False]),
        schema.PHASE_KEY: "approach",
        "task": "test",
    }
    for finger in schema.FINGERS:
        frame[schema.tactile_key(finger)] = rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)
    return frame


def _run(encoder, keys, frames, tmp_path):
    encoder.start_episode(video_keys=keys, temp_dir=tmp_path)
    for frame in frames:
        for key in keys:
            encoder.feed_frame(key, frame)
    return encoder.finish_episode()


def test_same_videos_and_statistics_as_lerobots_streaming_encoder(tmp_path):
    keys = ["observation.images.a", "observation.images.b"]
    frames = _frames()
    cfg = video_encoder("h264")
    ours = _run(SequentialVideoEncoder(30, cfg), keys, frames, tmp_path)
    theirs = _run(StreamingVideoEncoder(fps=30, rgb_encoder=cfg, queue_maxsize=1000), keys, frames, tmp_path)
    for key in keys:
        (path_a, stats_a), (path_b, stats_b) = ours[key], theirs[key]
        decoded_a = [f.to_ndarray(format="rgb24") for f in av.open(str(path_a)).decode(video=0)]
        decoded_b = [f.to_ndarray(format="rgb24") for f in av.open(str(path_b)).decode(video=0)]
        assert len(decoded_a) == len(decoded_b) == len(frames)
        assert np.abs(decoded_a[7].astype(int) - decoded_b[7]).mean() < 1.0
        assert set(stats_a) == set(stats_b)
        for name in ("mean", "std", "min", "max"):
            assert np.shape(stats_a[name]) == np.shape(stats_b[name])
            np.testing.assert_array_equal(stats_a[name], stats_b[name], err_msg=name)


def test_cancel_removes_temporaries(tmp_path):
    encoder = SequentialVideoEncoder(30, video_encoder("h264"))
    encoder.start_episode(video_keys=["observation.images.a"], temp_dir=tmp_path)
    encoder.feed_frame("observation.images.a", _frames(2)[0])
    encoder.cancel_episode()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "options",
    [
        {},  # defaults: buffered episode, sequential encoder
        {"sequential_encoding": False},  # LeRobot's thread-per-camera streaming encoder
        {"streaming": False},  # PNG frames encoded at save_episode
        {"buffer_episodes": False},  # frames handed to LeRobot as they arrive
    ],
)
def test_every_recorder_mode_writes_a_loadable_dataset(tmp_path, options):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from vtdata.dataset import VtDataset, schema

    rec = _small_recorder(tmp_path / "ds", **options)
    rng = np.random.default_rng(0)
    for episode in range(2):
        for _ in range(12):
            rec.add_frame(_small_frame(rng))
        rec.save_episode(seed=7 + episode, mode=("success", "hover")[episode], success=episode == 0)
    ds = LeRobotDataset("vtdata/ds", root=tmp_path / "ds", video_backend="pyav")
    assert ds.num_episodes == 2 and ds.num_frames == 24
    records = VtDataset(tmp_path / "ds").episodes()  # the per-episode columns, also when fed frame by frame
    assert [(r.seed, r.mode, r.success, r.length) for r in records] == [
        (7, "success", True, 12),
        (8, "hover", False, 12),
    ]
    assert ds[23][schema.tactile_key("ring")].shape == (3, 24, 32)


def test_skipping_the_image_embedding_pass_leaves_the_episode_table_as_it_was():
    import json

    import datasets
    from lerobot.datasets.feature_utils import get_hf_features_from_features
    from lerobot.datasets.io_utils import embed_images

    from vtdata.dataset import schema
    from vtdata.dataset.encoding import embedding_only_images

    features = schema.build_features((32, 48), (24, 32), ["box.x"])
    features = {**features, "index": {"dtype": "int64", "shape": (1,), "names": None}}
    hf_features = get_hf_features_from_features(features)
    assert not any(isinstance(f, datasets.Image) for f in hf_features.values())  # every camera is a video
    rng = np.random.default_rng(0)
    rows = {}
    for key, feature in hf_features.items():
        if isinstance(feature, datasets.Value):
            rows[key] = [("grasp" if feature.dtype == "string" else rng.integers(0, 2)) for _ in range(6)]
        else:
            rows[key] = [rng.normal(size=feature.length).astype(np.float32) for _ in range(6)]
    dataset = datasets.Dataset.from_dict(rows, features=hf_features, split="train")
    embedded = embed_images(dataset).with_format("arrow")[:]
    from lerobot.datasets import dataset_writer

    with embedding_only_images():
        skipped = dataset_writer.embed_images(dataset).with_format("arrow")[:]
    assert dataset_writer.embed_images is embed_images  # restored
    assert skipped.equals(embedded)
    # the features stored in the Parquet schema are the same; datasets.map only adds its cache key
    ours, theirs = (json.loads(t.schema.metadata[b"huggingface"]) for t in (skipped, embedded))
    assert theirs.pop("fingerprint") and ours == theirs


def test_unhashed_tables_write_the_same_table_and_restore_the_hash():
    import datasets
    from datasets import arrow_dataset

    from vtdata.dataset.encoding import unhashed_tables

    rows = {"a": [1, 2, 3], "b": [[0.5, 1.5], [2.5, 3.5], [4.5, 5.5]], "phase": ["x", "y", "z"]}
    hashed = datasets.Dataset.from_dict(rows, split="train")
    with unhashed_tables():
        first = datasets.Dataset.from_dict(rows, split="train")
        second = datasets.Dataset.from_dict(rows, split="train")
    assert arrow_dataset.generate_fingerprint.__name__ == "generate_fingerprint"  # restored
    assert datasets.Dataset.from_dict(rows, split="train")._fingerprint == hashed._fingerprint  # hashed again
    assert first._fingerprint != second._fingerprint != hashed._fingerprint  # random, not from the rows
    tables = [d.with_format("arrow")[:] for d in (hashed, first)]
    assert tables[0].equals(tables[1]) and tables[0].schema.metadata == tables[1].schema.metadata


def test_a_saved_episode_table_is_the_same_unhashed(tmp_path):
    """The Parquet an episode is saved to, through LeRobot's own writer with and without hashing."""
    import contextlib

    import pyarrow.parquet as pq
    from datasets import arrow_dataset

    from vtdata.dataset import encoding as enc

    tables, hashes, calls = [], {}, [0]
    hashed = arrow_dataset.generate_fingerprint

    def counting(dataset):
        calls[0] += 1
        return hashed(dataset)

    for name, hook in (("hashed", contextlib.nullcontext), ("unhashed", enc.unhashed_tables)):
        original = enc.unhashed_tables
        enc.unhashed_tables = hook
        try:
            rec = _small_recorder(tmp_path / name)
            rng = np.random.default_rng(0)
            for _ in range(6):
                rec.add_frame(_small_frame(rng, state=rng.normal(size=31).astype(np.float32)))
            arrow_dataset.generate_fingerprint = counting
            rec.save_episode(seed=7, mode="success", success=True)
            rec.close()
        finally:
            arrow_dataset.generate_fingerprint = hashed
            enc.unhashed_tables = original
        tables.append(pq.read_table(next((tmp_path / name / "data").rglob("*.parquet"))))
        hashes[name], calls[0] = calls[0], 0
    assert hashes["hashed"] > 0 and hashes["unhashed"] == 0  # the episode table hashed only without the block
    assert tables[0].equals(tables[1]) and tables[0].schema.metadata == tables[1].schema.metadata
