"""The calibration's promises on a fresh band of a system whose boundary is known in closed form.

x' = -x (1 - |x|^2): the open unit disc settles, the rest escapes, so every label is exact without a
simulation.  The threshold (at most ``max_false_stable`` of unstable points called stable, with 95 %
confidence) and the verification margin (at most ``max_error`` of verified answers wrong) are set on one
band around the boundary (``sampling.evaluation.band_test_set``) and checked on another, drawn afresh.
"""

import numpy as np
import pytest

from sampling.evaluation import band_test_set
from solvers import ODESystem
from surrogate import StabilitySurrogate


def _exact(z):
    return np.linalg.norm(np.asarray(z), axis=1) < 1.0


@pytest.fixture(scope="module")
def disc():
    s = ODESystem(lambda t, x: -x * (1.0 - (x * x).sum(-1, keepdim=True)), 2, [0.0, 0.0], [-1.5, -1.5], [1.5, 1.5],
                  name="disc")
    rng = np.random.default_rng(0)
    z = np.vstack([rng.uniform(s.lower, s.upper, (1000, 2)), band_test_set(_exact, s.lower, s.upper, 1000, rng).z])
    model = StabilitySurrogate(s, hidden=(32, 32), n_members=4, epochs=80, seed=0, out_of_domain="ignore")
    return s, model.fit(z, _exact(z))


def test_the_threshold_and_the_margin_keep_their_promises_on_a_fresh_band(disc):
    s, model = disc
    target, max_error = 0.005, 0.002
    val = band_test_set(_exact, s.lower, s.upper, 3000, np.random.default_rng(1))
    model.calibrate(val.z, val.y, max_false_stable=target, confidence=0.95)
    model.calibrate_verification(val.z, val.y, max_error=max_error)
    fresh = band_test_set(_exact, s.lower, s.upper, 20000, np.random.default_rng(2))
    assert not np.isin(fresh.z, val.z).all(1).any()  # other points
    unstable = ~fresh.y

    def false_stable(pred):
        return (pred & unstable).sum() / unstable.sum()

    assert false_stable(model.predict(fresh.z, threshold=0.5)) > target  # the plain cut would break it here
    assert false_stable(model.predict(fresh.z)) <= target
    labels, sent = model.predict(fresh.z, verify=_exact, return_verified=True)
    assert (labels != fresh.y).mean() <= max_error and sent.mean() < 0.6
