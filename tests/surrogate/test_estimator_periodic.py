"""StabilitySurrogate(periodic=...): a label periodic in a coordinate gives a model periodic in it."""

import math

import numpy as np
import pytest

from surrogate import StabilitySurrogate

TWO_PI = 2 * math.pi
BOX = dict(lower=[-math.pi, -2.0], upper=[math.pi, 2.0])


def stripes(z):
    """A set periodic in z[0] (period 2 pi) that crosses the box's edges in z[0]."""
    z = np.asarray(z)
    return np.cos(z[:, 0] - 0.4 * z[:, 1] + 0.5) > 0.2


@pytest.fixture(scope="module")
def data():
    z = np.random.default_rng(0).uniform(BOX["lower"], BOX["upper"], (1500, 2))
    return z, stripes(z)


@pytest.fixture(scope="module")
def periodic_model(data):
    return StabilitySurrogate(**BOX, periodic={0: TWO_PI}, hidden=(16, 16), n_members=2, epochs=20,
                              out_of_domain="ignore").fit(*data)


def test_a_periodic_coordinate_makes_the_model_periodic_in_it(periodic_model, data):
    z = data[0][:200]
    p = periodic_model.stable_proba(z)
    for m in (-1, 1, 3):
        shifted = z + [m * TWO_PI, 0.0]
        assert np.abs(periodic_model.stable_proba(shifted) - p).max() < 1e-5
    w = np.linspace(-2, 2, 41)  # the two edges of the box are the same phase
    left = periodic_model.stable_proba(np.c_[np.full_like(w, -math.pi), w])
    right = periodic_model.stable_proba(np.c_[np.full_like(w, math.pi), w])
    assert np.abs(left - right).max() < 1e-5


def test_without_periodic_the_edges_are_not_tied(data):
    plain = StabilitySurrogate(**BOX, hidden=(16, 16), n_members=2, epochs=20, out_of_domain="ignore").fit(*data)
    z = data[0][:200]
    assert np.abs(plain.stable_proba(z + [TWO_PI, 0.0]) - plain.stable_proba(z)).max() > 0.1
    assert plain.periodic_ == {} and plain.members_.n_in == 2


def test_the_periodic_model_learns_the_stripes(periodic_model):
    z = np.random.default_rng(1).uniform(BOX["lower"], BOX["upper"], (2000, 2))
    assert (periodic_model.predict(z) == stripes(z)).mean() > 0.9
    assert periodic_model.members_.n_in == 3  # sine in the angle's column, cosine appended


def test_periodic_survives_save_and_load(periodic_model, tmp_path):
    path = periodic_model.save(tmp_path / "m.pt")
    back = StabilitySurrogate.load(path, out_of_domain="ignore")
    assert back.periodic_ == {0: TWO_PI}
    z = np.random.default_rng(2).uniform(BOX["lower"], BOX["upper"], (300, 2))
    np.testing.assert_array_equal(back.stable_proba(z), periodic_model.stable_proba(z))
    assert "periodic coordinates [0]" in back.metadata_["architecture"]["input_scaling"]


@pytest.mark.parametrize("periodic, message", [
    ({2: TWO_PI}, r"periodic: 2 is not a coordinate index in 0\.\.1"),
    ({-1: TWO_PI}, r"periodic: -1 is not a coordinate index in 0\.\.1"),
    ({"x": TWO_PI}, r"periodic: 'x' is not a coordinate index in 0\.\.1"),
    ({0: 0.0}, r"periodic: the period of coordinate 0 must be a positive number, got 0\.0"),
    ({0: float("inf")}, r"periodic: the period of coordinate 0 must be a positive number, got inf"),
    ({0: "2pi"}, r"periodic: the period of coordinate 0 must be a positive number, got '2pi'"),
    ([1, 2], r"periodic must map coordinate indices to periods, got \[1, 2\]"),
])
def test_bad_periodic_is_refused_by_name(periodic, message, data):
    with pytest.raises(ValueError, match=message):
        StabilitySurrogate(**BOX, periodic=periodic, epochs=1).fit(*data)
