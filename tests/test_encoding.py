"""vtdata's sequential encoder writes what LeRobot's threaded streaming encoder writes."""

import av
import numpy as np
from lerobot.datasets.video_utils import StreamingVideoEncoder

from vtdata.encoding import SequentialVideoEncoder
from vtdata.recorder import video_encoder


def _frames(n=40, shape=(48, 64)):
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (*shape, 3), dtype=np.uint8)
    return [np.roll(base, 2 * i, axis=1) for i in range(n)]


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
            np.testing.assert_allclose(stats_a[name], stats_b[name], rtol=0.05, atol=2.0)


def test_cancel_removes_temporaries(tmp_path):
    encoder = SequentialVideoEncoder(30, video_encoder("h264"))
    encoder.start_episode(video_keys=["observation.images.a"], temp_dir=tmp_path)
    encoder.feed_frame("observation.images.a", _frames(2)[0])
    encoder.cancel_episode()
    assert list(tmp_path.iterdir()) == []
