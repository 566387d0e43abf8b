"""Verified queries (solver where the ensemble is unsure) and the Clopper-Pearson bound."""

import math

import numpy as np
import pytest
from scipy.special import expit, logit
from scipy.stats import binomtest

from solvers.ode.system import ODESystem
from surrogate import StabilitySurrogate, clopper_pearson_upper
from surrogate.verify import as_margin, covers_everything, resolve_verifier, unsure, verification_margin, verified_labels

R2 = 0.5


def disc(z):
    return (np.asarray(z) ** 2).sum(-1) < R2


@pytest.fixture(scope="module")
def model():
    system = ODESystem(lambda t, x: -x, 2, [0, 0], [-1, -1], [1, 1])
    z = np.random.default_rng(0).uniform(-1, 1, (600, 2))
    return StabilitySurrogate(system, hidden=(16, 16), n_members=3, epochs=30, seed=0).fit(z, disc(z))


# ---------------------------------------------------------------------- Clopper-Pearson
@pytest.mark.parametrize("n", [1, 10, 1000, 20000])
def test_zero_events_is_the_closed_form(n):
    assert clopper_pearson_upper(0, n) == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-10)


def test_known_values_and_scipy_binomtest():
    assert clopper_pearson_upper(0, 1000) == pytest.approx(0.0029914, abs=1e-6)  # the rule of three
    assert clopper_pearson_upper(10, 10) == 1.0
    # the one-sided 95 % bound is the upper end of the two-sided exact 90 % interval
    for k, n in [(1, 20), (3, 500), (12, 1000), (50, 50_000)]:
        hi = binomtest(k, n).proportion_ci(confidence_level=0.90, method="exact").high
        assert clopper_pearson_upper(k, n) == pytest.approx(hi, rel=1e-9)
    assert clopper_pearson_upper(5, 100, 0.99) > clopper_pearson_upper(5, 100, 0.95) > 5 / 100


def test_bound_covers_the_rate_in_95_percent_of_draws():
    rng = np.random.default_rng(1)
    rate, n = 0.004, 2000
    k = rng.binomial(n, rate, size=400)
    covered = np.mean([clopper_pearson_upper(int(kk), n) >= rate for kk in k])
    assert covered >= 0.95


@pytest.mark.parametrize("k, n, conf, match", [(-1, 10, 0.95, "k must"), (11, 10, 0.95, "k must"),
                                                (0, 0, 0.95, "n must"), (1, 10, 1.0, "confidence")])
def test_bound_refuses_bad_input(k, n, conf, match):
    with pytest.raises(ValueError, match=match):
        clopper_pearson_upper(k, n, conf)


# ---------------------------------------------------------------------- the margin
def _wrong_answered(p, y, thr, m):
    return int((((p >= thr) != y) & ~unsure(p, thr, m)).sum())


def test_margin_leaves_at_most_the_allowed_errors_and_is_the_narrowest():
    rng = np.random.default_rng(2)
    y = rng.random(300) < 0.5
    p = np.clip(np.where(y, 0.7, 0.3) + 0.2 * rng.standard_normal(300), 0, 1)
    for thr in (0.5, 0.8):
        for max_error in (0.0, 0.001, 0.01):
            allowed = math.floor(max_error * len(y))
            below, above = verification_margin(p, y, thr, max_error)
            assert _wrong_answered(p, y, thr, (below, above)) <= allowed
            inside = unsure(p, thr, (below, above)).sum()
            # narrowest: every (below', above') pair over the errors' own distances that meets the
            # target verifies at least as many of the points
            low = np.sort(thr - p[(p < thr) & y])
            high = np.sort(p[(p >= thr) & ~y] - thr)
            for b in [0.0, *np.nextafter(low, np.inf)]:
                for a in [0.0, *np.nextafter(high, np.inf)]:
                    if _wrong_answered(p, y, thr, (b, a)) <= allowed:
                        assert unsure(p, thr, (b, a)).sum() >= inside
            for side in (0, 1):  # and each side is needed: a little less leaves one error too many
                m = [below, above]
                if m[side] > 0:
                    m[side] = np.nextafter(m[side], 0) - 1e-12
                    assert _wrong_answered(p, y, thr, m) > allowed or unsure(p, thr, m).sum() < inside


def test_each_side_follows_its_own_errors():
    # false unstables far below the threshold, false stables just above it
    p = np.array([0.10, 0.45, 0.55, 0.62, 0.70, 0.95])
    y = np.array([True, False, True, False, True, True])
    below, above = verification_margin(p, y, threshold=0.6, max_error=0.0)
    assert below == pytest.approx(0.5) and above == pytest.approx(0.02)
    assert list(unsure(p, 0.6, (below, above))) == [True, True, True, True, False, False]
    # a symmetric margin reaching the false unstable at 0.10 would also verify 0.70 and 0.95
    assert unsure(p, 0.6, max(below, above)).sum() == 6
    sb, sa = verification_margin(p, y, 0.6, 0.0, slack=0.5)  # each edge 0.5 further in log-odds
    assert 0.6 - sb == pytest.approx(expit(logit(0.1) - 0.5)) and 0.6 + sa == pytest.approx(expit(logit(0.62) + 0.5))
    # one allowed error: the far false unstable is left, which verifies the fewest points
    assert verification_margin(p, y, 0.6, 1 / 6)[0] == pytest.approx(0.05)
    assert verification_margin(np.array([0.9, 0.1]), np.array([True, False])) == (0.0, 0.0)
    # no error to verify: the slack alone, around the threshold
    assert verification_margin(np.array([0.9, 0.1]), np.array([True, False]), slack=1.0) == pytest.approx(
        (0.5 - expit(-1.0), expit(1.0) - 0.5))
    for bad in (-0.1, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="slack must be a finite number >= 0"):
            verification_margin(p, y, 0.5, 0.001, slack=bad)


def test_the_slack_of_a_sharp_ensemble_stays_short_of_the_sides_ends():
    # a sharp ensemble: its errors sit at 1e-4 and 0.9999, every other point at 1e-6 or 1 - 1e-6
    rng = np.random.default_rng(4)
    y = rng.random(4000) < 0.5
    p = np.where(y, 1 - 1e-6, 1e-6)
    p[:2], y[:2] = 0.9999, False  # two false stables
    p[2:4], y[2:4] = 1e-4, True  # two false unstables
    below, above = verification_margin(p, y, 0.9, 0.0, slack=3.0)
    assert 0.9 + above == pytest.approx(expit(logit(0.9999) + 3.0)) and 0.9 + above < 1 - 1e-6
    assert 0.9 - below == pytest.approx(expit(logit(1e-4) - 3.0)) and 0.9 - below > 1e-6
    assert unsure(p, 0.9, (below, above)).sum() == 4  # the errors alone, not the whole of either side
    # an edge at 0 or 1 cannot move in log-odds: a false stable at p = 1 verifies the whole upper side
    p[0] = 1.0
    below, above = verification_margin(p, y, 0.9, 0.0, slack=3.0)
    assert unsure(np.array([1.0]), 0.9, (below, above))[0] and 0.9 + above < 1 + 1e-9


def test_a_margin_over_the_whole_of_0_1_says_that_the_solver_answers_everything():
    """Sure held-out errors at both ends leave the margin no edge inside (0, 1): a warning names them; a margin with
    an edge inside gives none."""
    import warnings

    rng = np.random.default_rng(5)
    y = rng.random(1000) < 0.5
    p = np.where(y, 1 - 1e-6, 1e-6)
    p[0], y[0] = 1.0, False  # a false stable at P = 1
    p[1], y[1] = 0.0, True  # a false unstable at P = 0
    with pytest.warns(UserWarning, match=r"covers every P in \(0, 1\) at threshold 0.5: 2 of 1000 held-out answers "
                                         r"are wrong and at most 0 may stay so; the surest of them \(a stable point at "
                                         r"P = 0, an unstable one at P = 1\)"):
        below, above = verification_margin(p, y, 0.5, 0.0005, slack=3.0)
    assert unsure(np.array([1e-9, 0.5, 1 - 1e-9]), 0.5, (below, above)).all()
    assert covers_everything(0.5, (below, above)) and covers_everything(1.0, (0.0, 0.0)) is False
    assert covers_everything(0.5, 0.5) and not covers_everything(0.5, (0.5, 0.49))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p[1] = 0.3  # the false unstable less sure: the lower edge lies inside (0, 1)
        below, above = verification_margin(p, y, 0.5, 0.0005, slack=3.0)
        assert 0.0 < 0.5 - below
        assert verification_margin(p, y, 0.5, 0.002, slack=3.0) == verification_margin(p[2:], y[2:], 0.5, 0.0, slack=3.0)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), True, "0.1", (0.1, 0.2, 0.3), (0.1, -1.0), ()])
def test_margin_refuses_what_is_not_one_or_two_numbers(bad):
    with pytest.raises(ValueError, match="margin must be a number >= 0 or a pair"):
        as_margin(bad)
    assert as_margin(0.2) == (0.2, 0.2) and as_margin([0.1, 0.3]) == (0.1, 0.3)


def test_verified_labels_call_the_labeller_only_where_unsure():
    p = np.array([0.05, 0.45, 0.55, 0.97])
    z = np.arange(8.0).reshape(4, 2)
    seen = []

    def label_fn(zz):
        seen.append(zz.copy())
        return np.array([True, False])

    labels, verified = verified_labels(p, z, 0.5, 0.1, label_fn)
    np.testing.assert_array_equal(verified, [False, True, True, False])
    np.testing.assert_array_equal(labels, [False, True, False, True])
    np.testing.assert_array_equal(seen[0], z[1:3])
    with pytest.raises(ValueError, match="returned 1 labels for 2 points"):
        verified_labels(p, z, 0.5, 0.1, lambda zz: np.array([True]))


def test_predict_verify_is_right_where_it_verifies(model):
    z = np.random.default_rng(3).uniform(-1, 1, (3000, 2))
    plain = model.predict(z)
    labels, verified = model.predict(z, verify=disc, margin=0.4, return_verified=True)
    assert 0 < verified.sum() < len(z)
    np.testing.assert_array_equal(labels[verified], disc(z[verified]))
    np.testing.assert_array_equal(labels[~verified], plain[~verified])
    assert (labels == disc(z)).mean() >= (plain == disc(z)).mean()
    # margin 0 verifies nothing; the plain call says so too
    same, none = model.predict(z, verify=disc, margin=0.0, return_verified=True)
    assert not none.any() and np.array_equal(same, plain)
    assert not model.predict(z, return_verified=True)[1].any()


def test_calibrated_margin_is_saved_and_verify_true_uses_the_loaders_label_fn(model, tmp_path):
    zv = np.random.default_rng(4).uniform(-1, 1, (2000, 2))
    m = model.calibrate_verification(zv, disc(zv), max_error=0.0)
    labels = model.predict(zv, verify=disc)
    assert max(m) > 0 and np.array_equal(labels, disc(zv))  # no error left on the calibration points
    model.save(tmp_path / "m.pt")
    back = StabilitySurrogate.load(tmp_path / "m.pt", label_fn=disc)
    assert back.verify_margin_ == m and isinstance(m, tuple) and len(m) == 2
    np.testing.assert_array_equal(back.predict(zv, verify=True), labels)
    with pytest.raises(ValueError, match="verify=True needs the label_fn"):
        StabilitySurrogate.load(tmp_path / "m.pt").predict(zv, verify=True)
    with pytest.raises(ValueError, match="label_fn must be callable"):
        StabilitySurrogate.load(tmp_path / "m.pt", label_fn=3)


def test_a_file_with_one_margin_number_reads_as_both_sides(model, tmp_path):
    import json

    import torch

    from surrogate import model_file as mf

    kept, model.verify_margin_ = model.verify_margin_, (0.2, 0.3)
    try:
        model.save(tmp_path / "m.pt")
    finally:
        model.verify_margin_ = kept
    blob = torch.load(tmp_path / "m.pt", weights_only=True)
    meta = json.loads(blob["metadata"])
    assert meta["verify_margin"] == [0.2, 0.3]
    meta["verify_margin"] = 0.25  # what files written before the two sides hold
    blob["metadata"] = json.dumps(meta, sort_keys=True)
    blob["checksum"] = mf.checksum(blob["tensors"], blob["metadata"], blob["history"])
    torch.save(blob, tmp_path / "old.pt")
    assert StabilitySurrogate.load(tmp_path / "old.pt").verify_margin_ == (0.25, 0.25)


def test_verify_refuses_bad_arguments(model):
    with pytest.raises(ValueError, match="labelling callable"):
        resolve_verifier("yes")
    zt = np.random.default_rng(5).uniform(-1, 1, (200, 2))
    fresh = StabilitySurrogate(model.system, hidden=(4,), n_members=2, epochs=1).fit(zt, disc(zt))
    assert fresh.verify_margin_ is None  # no margin until calibrate_verification
    with pytest.raises(ValueError, match="needs a margin"):
        fresh.predict(zt, verify=disc)
    with pytest.raises(ValueError, match="margin must be a number >= 0"):
        fresh.predict(zt, verify=disc, margin=-1.0)
    with pytest.raises(ValueError, match="margin must be a number >= 0"):
        fresh.predict(zt, verify=disc, margin=(0.1, 0.2, 0.3))
