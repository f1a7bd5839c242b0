"""Evaluation metrics checked by hand: Frechet distance, McNemar, Wilson intervals, the paired t-test,
the linear probe, and how rollout segments tile episodes."""

from __future__ import annotations

import numpy as np
import pytest

from vtdata.eval.report import wilson_interval
from vtwm.errors import VtwmError
from vtwm.metrics import LinearProbe, frechet, normalized_frechet, paired_t_test, path_length


def test_frechet_distance_matches_hand_computed_cases():
    a = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert frechet(a, a) == 0.0
    assert frechet(a, a + np.array([0.0, 1.0])) == pytest.approx(1.0)  # parallel, one apart
    assert frechet(a, a[::-1]) == pytest.approx(2.0)  # reversed: both walkers start at opposite ends
    # a detour: the leash must reach the far point (1, 3) from the straight line
    b = np.array([[0.0, 0.0], [1.0, 3.0], [2.0, 0.0]])
    assert frechet(a, b) == pytest.approx(3.0)
    # discrete: resampling the same segment costs half a vertex gap (dense point 0.5 is 0.5 from both 0 and 1)
    dense = np.stack([np.linspace(0, 2, 9), np.zeros(9)], axis=1)
    assert frechet(a, dense) == pytest.approx(0.5)
    assert path_length(b) == pytest.approx(2 * np.sqrt(10))
    # relative to the start, normalized by the real length (2), with a floor for still objects
    assert normalized_frechet(a + 5.0, a + np.array([0.0, 1.0]), floor=1.0) == pytest.approx(0.0)
    assert normalized_frechet(a, b, floor=1.0) == pytest.approx(1.5)
    still = np.zeros((3, 2))
    assert normalized_frechet(still, np.array([[0.0, 0], [0, 4], [0, 4]]), floor=10.0) == pytest.approx(0.4)
    with pytest.raises(VtwmError, match="non-empty"):
        frechet(a, np.zeros((0, 2)))


def test_mcnemar_counts_discordant_pairs_and_gives_the_exact_p():
    from vtdata.eval.report import mcnemar

    a = [True] * 8 + [False] * 12
    b = [True] * 2 + [False] * 18
    t = mcnemar(a, b)
    assert (t["both"], t["only_a"], t["only_b"], t["neither"]) == (2, 6, 0, 12)
    assert t["p"] == pytest.approx(2 / 2**6)  # all 6 discordant pairs one way
    assert mcnemar(a, a)["p"] == 1.0


def test_wilson_interval_and_paired_t_test():
    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-3) and hi == pytest.approx(0.7634, abs=1e-3)
    assert wilson_interval(0, 5)[0] == 0.0 and 0 < wilson_interval(0, 5)[1] < 0.5
    assert wilson_interval(5, 5)[1] == 1.0
    rng = np.random.default_rng(0)
    a = rng.normal(0, 1, 30)
    res = paired_t_test(a, a + 0.5 + rng.normal(0, 0.1, 30))
    assert res["p"] < 1e-6 and res["mean_difference"] == pytest.approx(-0.5, abs=0.1)
    assert paired_t_test(a, a + rng.normal(0, 0.1, 30))["p"] > 0.01


def test_linear_probe_recovers_a_linear_readout():
    rng = np.random.default_rng(1)
    x = rng.normal(0, 1, (200, 6, 4))
    w = rng.normal(0, 1, (24, 3))
    y = x.reshape(200, -1) @ w + 7.0
    probe = LinearProbe(alpha=1e-6).fit(x[:150], y[:150])
    np.testing.assert_allclose(probe.predict(x[150:]), y[150:], atol=1e-3)
    wide = LinearProbe(alpha=1e-6).fit(x[:10], y[:10])  # more features than samples: the dual form
    np.testing.assert_allclose(wide.predict(x[:10]), y[:10], atol=1e-3)


def test_segments_tile_each_episode_and_cover_its_end():
    from vtdata.eval.rollouts import RolloutEvalConfig, segments
    from vtwm.data import LatentEpisodes

    data = LatentEpisodes([np.zeros((n, 1, 1), np.float32) for n in (20, 14, 5)], [np.zeros((1, 5, 8))] * 3)
    cfg = RolloutEvalConfig(context=2, horizon=4)  # segments of 6 steps
    assert segments(data, [0, 1, 2], cfg) == [(0, 0), (0, 4), (0, 8), (0, 12), (0, 14), (1, 0), (1, 4), (1, 8)]
