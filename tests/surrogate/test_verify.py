"""Verified queries (solver where the ensemble is unsure) and the Clopper-Pearson bound."""

import math

import numpy as np
import pytest
from scipy.stats import binomtest

from solvers.system import ODESystem
from surrogate import StabilitySurrogate, clopper_pearson_upper
from surrogate.verify import resolve_verifier, unsure, verification_margin, verified_labels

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
def test_margin_leaves_at_most_the_allowed_errors():
    rng = np.random.default_rng(2)
    y = rng.random(4000) < 0.5
    p = np.clip(np.where(y, 0.7, 0.3) + 0.2 * rng.standard_normal(4000), 0, 1)
    for thr in (0.5, 0.8):
        for max_error in (0.0, 0.001, 0.01):
            m = verification_margin(p, y, thr, max_error)
            answered = ~unsure(p, thr, m)
            wrong = ((p >= thr) != y) & answered
            assert wrong.sum() <= math.floor(max_error * len(y))
            if m > 0:  # smallest: a slightly smaller margin leaves one error too many
                less = ~unsure(p, thr, np.nextafter(m, 0) - 1e-12)
                assert (((p >= thr) != y) & less).sum() > math.floor(max_error * len(y))
    assert verification_margin(np.array([0.9, 0.1]), np.array([True, False])) == 0.0
    base = verification_margin(p, y, 0.5, 0.001)
    assert verification_margin(p, y, 0.5, 0.001, slack=0.05) == pytest.approx(base + 0.05)
    assert verification_margin(np.array([0.9, 0.1]), np.array([True, False]), slack=0.1) == 0.0
    with pytest.raises(ValueError, match="slack"):
        verification_margin(p, y, 0.5, 0.001, slack=-0.1)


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
    assert m > 0 and np.array_equal(labels, disc(zv))  # no error left on the calibration points
    model.save(tmp_path / "m.pt")
    back = StabilitySurrogate.load(tmp_path / "m.pt", label_fn=disc)
    assert back.verify_margin_ == m
    np.testing.assert_array_equal(back.predict(zv, verify=True), labels)
    with pytest.raises(ValueError, match="verify=True needs the label_fn"):
        StabilitySurrogate.load(tmp_path / "m.pt").predict(zv, verify=True)
    with pytest.raises(ValueError, match="label_fn must be callable"):
        StabilitySurrogate.load(tmp_path / "m.pt", label_fn=3)


def test_verify_refuses_bad_arguments(model):
    with pytest.raises(ValueError, match="labelling callable"):
        resolve_verifier("yes")
    zt = np.random.default_rng(5).uniform(-1, 1, (200, 2))
    fresh = StabilitySurrogate(model.system, hidden=(4,), n_members=2, epochs=1).fit(zt, disc(zt))
    assert fresh.verify_margin_ is None  # no margin until calibrate_verification
    with pytest.raises(ValueError, match="needs a margin"):
        fresh.predict(zt, verify=disc)
    with pytest.raises(ValueError, match="needs a margin"):
        fresh.predict(zt, verify=disc, margin=-1.0)
