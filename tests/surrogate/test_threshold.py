"""Conservative threshold: the false-stable rate on the validation data stays within target."""

import math

import numpy as np
import pytest
import torch

from functools import partial

from surrogate.threshold import ThresholdResult, as_labels
from surrogate.threshold import conservative_threshold as _ct

# the Neyman-Pearson cut itself; the 0.5 floor is tested on its own below
conservative_threshold = partial(_ct, floor=0.0)


def _data(n=2000, seed=0):
    rng = np.random.default_rng(seed)
    y = rng.random(n) < 0.4
    # noisy scores: stable points tend to high p, unstable to low p, with overlap
    p = np.clip(np.where(y, 0.7, 0.3) + 0.25 * rng.standard_normal(n), 0, 1)
    return p, y


@pytest.mark.parametrize("target", [0.0, 0.001, 0.01, 0.05, 0.2])
def test_false_stable_rate_within_target_and_threshold_smallest(target):
    p, y = _data()
    r = conservative_threshold(p, y, max_false_stable=target)
    assert isinstance(r, ThresholdResult)
    called = p >= r.threshold
    fs = np.sum(called & ~y) / np.sum(~y)
    assert fs <= target
    assert r.false_stable_rate == pytest.approx(fs)
    assert r.false_unstable_rate == pytest.approx(np.sum(~called & y) / np.sum(y))
    # smallest: lowering the cut to the largest unstable score below it breaks the target
    below = p[~y][p[~y] < r.threshold]
    if below.size:
        t2 = below.max()
        assert np.sum((p >= t2) & ~y) / np.sum(~y) > target


def test_counts_and_dict():
    p, y = _data(500, seed=3)
    r = conservative_threshold(p, y, 0.02)
    assert r.n_stable + r.n_unstable == 500
    assert r.n_stable == int(y.sum())
    assert r.counts == {
        "n_stable": r.n_stable,
        "n_unstable": r.n_unstable,
        "n_false_stable": r.n_false_stable,
        "n_false_unstable": r.n_false_unstable,
    }
    d = r.to_dict()
    assert d["threshold"] == r.threshold and d["max_false_stable"] == 0.02
    assert ThresholdResult(**d) == r


def test_target_one_calls_everything_stable_and_zero_is_strict():
    p, y = _data(300, seed=1)
    assert conservative_threshold(p, y, 1.0).threshold == 0.0
    r0 = conservative_threshold(p, y, 0.0)
    assert r0.n_false_stable == 0
    assert r0.threshold > p[~y].max()


def test_ties_and_probability_one():
    p = np.array([1.0, 1.0, 0.5, 0.5, 0.2])
    y = np.array([1, 0, 1, 0, 0])
    r = conservative_threshold(p, y, 0.0)
    assert r.threshold > 1.0 and r.n_false_stable == 0 and r.false_unstable_rate == 1.0
    r = conservative_threshold(p, y, 1 / 3)  # one false stable allowed among 3 unstable
    assert r.n_false_stable == 1 and r.threshold > 0.5


def test_accepts_torch_and_bool_and_int_labels():
    p, y = _data(200)
    a = conservative_threshold(p, y, 0.05)
    b = conservative_threshold(torch.as_tensor(p), torch.as_tensor(y.astype(np.int64)), 0.05)
    c = conservative_threshold(list(p), y.astype(float), 0.05)
    assert a == b == c


def test_empty_input_refused():
    with pytest.raises(ValueError, match="empty"):
        conservative_threshold([], [], 0.01)


def test_no_unstable_point_refused_with_reason():
    with pytest.raises(ValueError, match="no unstable point.*undefined"):
        conservative_threshold([0.9, 0.8], [1, 1], 0.01)


def test_no_stable_point_gives_nan_false_unstable_rate():
    r = conservative_threshold([0.1, 0.7, 0.4], [0, 0, 0], 0.0)
    assert r.n_false_stable == 0 and math.isnan(r.false_unstable_rate)


@pytest.mark.parametrize(
    "p, y, target, match",
    [
        ([0.2, 1.5], [0, 1], 0.01, r"\[0, 1\]"),
        ([0.2, float("nan")], [0, 1], 0.01, "finite"),
        ([0.2, 0.3], [0, 2], 0.01, "0/1 or bool"),
        ([0.2, 0.3], [0, 1, 1], 0.01, "3 entries"),
        ([0.2, 0.3], [0, 1], 1.5, "max_false_stable"),
        ([[0.2, 0.3]], [0, 1], 0.01, "one-dimensional"),
    ],
)
def test_bad_input(p, y, target, match):
    with pytest.raises(ValueError, match=match):
        conservative_threshold(p, y, target)


def test_as_labels():
    assert as_labels([True, False]).tolist() == [True, False]
    assert as_labels(np.array([[1], [0]])).tolist() == [True, False]
    with pytest.raises(ValueError, match="y\\[1\\] = 0.5"):
        as_labels([1, 0.5])
    with pytest.raises(ValueError, match="bool or 0/1"):
        as_labels(["a", "b"])


def test_floor_keeps_the_majority_cut_when_it_already_meets_the_target():
    p, y = _data(seed=4)
    raw = _ct(p, y, 0.4, floor=0.0)
    assert raw.threshold < 0.5
    r = _ct(p, y, 0.4)
    assert r.threshold == 0.5
    assert r.false_stable_rate <= raw.false_stable_rate and r.false_stable_rate <= 0.4
    strict = _ct(p, y, 0.001)
    assert strict.threshold > 0.5 and strict.threshold == _ct(p, y, 0.001, floor=0.0).threshold
    with pytest.raises(ValueError, match="floor"):
        _ct(p, y, 0.01, floor=1.5)


def test_groups_hold_the_target_in_each_group():
    """With groups the false-stable target holds within each group, not only pooled."""
    rng = np.random.default_rng(4)
    # many easy 'uniform' points (unstable far below 0.5) and few hard 'band' points
    p_u, y_u = np.r_[rng.uniform(0.0, 0.3, 900), rng.uniform(0.8, 1.0, 100)], np.r_[np.zeros(900), np.ones(100)]
    p_b, y_b = np.r_[rng.uniform(0.3, 0.9, 100), rng.uniform(0.6, 1.0, 100)], np.r_[np.zeros(100), np.ones(100)]
    p, y = np.r_[p_u, p_b], np.r_[y_u, y_b].astype(bool)
    groups = np.repeat(["uniform", "band"], [1000, 200])
    pooled = conservative_threshold(p, y, 0.02)
    split = conservative_threshold(p, y, 0.02, groups=groups)
    band_fs = lambda thr: float(((p_b >= thr) & ~y_b.astype(bool)).sum() / 100)  # noqa: E731
    assert band_fs(pooled.threshold) > 0.02  # pooled, the band group misses the target
    assert band_fs(split.threshold) <= 0.02 and split.threshold > pooled.threshold
    assert split.threshold == conservative_threshold(p_b, y_b, 0.02).threshold  # the band group's own cut
    assert split.n_unstable == 1000 and split.false_stable_rate <= 0.02  # counts over all points
    with pytest.raises(ValueError, match="groups must have one entry per point"):
        conservative_threshold(p, y, 0.02, groups=groups[:-1])


# ---------------------------------------------------------------------- with a confidence level
def test_confidence_allows_the_umbrella_count_of_false_stables():
    from scipy.stats import binom

    p, y = _data(2000, seed=4)
    n_u = int((~y).sum())
    for target, conf in ((0.01, 0.95), (0.05, 0.9), (0.2, 0.99)):
        r = conservative_threshold(p, y, target, confidence=conf)
        k = r.n_false_stable
        assert binom.cdf(k, n_u, target) <= 1 - conf < binom.cdf(k + 1, n_u, target)
        assert r.confidence == conf and ThresholdResult(**r.to_dict()) == r
        # stricter than the plain validation rate
        assert r.threshold >= conservative_threshold(p, y, target).threshold


def test_confidence_holds_on_fresh_points_where_the_validation_rate_alone_does_not():
    # unstable scores uniform on [0, 1]: a cut t lets a share 1 - t of fresh unstable points through
    rng = np.random.default_rng(5)
    target, n_u, draws = 0.02, 600, 400
    over = {None: 0, 0.95: 0}
    for _ in range(draws):
        p = rng.random(n_u)
        for conf in over:
            t = conservative_threshold(p, np.zeros(n_u, bool), target, confidence=conf).threshold
            over[conf] += (1.0 - t) > target
    assert over[0.95] / draws <= 0.05 + 0.03  # 95 % of draws keep the fresh rate within target
    assert over[None] / draws > 0.3  # the rate on the validation points alone: about half do not


def test_confidence_with_too_few_unstable_points_warns_and_lets_none_through():
    p = np.array([0.1, 0.3, 0.6, 0.9, 0.95])
    y = np.array([False, False, False, True, True])
    with pytest.warns(UserWarning, match="that needs 299 or more"):
        r = conservative_threshold(p, y, 0.01, confidence=0.95)
    assert r.n_false_stable == 0 and r.threshold == np.nextafter(0.6, 1)


@pytest.mark.parametrize("bad", [0.0, 1.0, -0.5, True, "0.95", float("nan")])
def test_confidence_refuses_what_is_not_a_probability(bad):
    p, y = _data(200, seed=6)
    with pytest.raises(ValueError, match="confidence must be a number in"):
        conservative_threshold(p, y, 0.01, confidence=bad)


def test_a_result_saved_before_the_confidence_field_reads_back():
    p, y = _data(300, seed=7)
    d = conservative_threshold(p, y, 0.02).to_dict()
    del d["confidence"]
    assert ThresholdResult(**d).confidence is None
