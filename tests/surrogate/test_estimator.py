"""StabilitySurrogate: learning a known region, queries, bad input, calibration, save/load."""

import json
import os
import pickle
import warnings

import numpy as np
import pytest
import torch
from sklearn.base import clone
from sklearn.utils.validation import check_is_fitted

from solvers.ode.system import ODESystem
from surrogate import NotFittedError, OutOfDomainWarning, StabilitySurrogate, ThresholdResult

R2 = 0.5  # the stable set is the disc x^2 + y^2 < 0.5 in the box [-1, 1]^2
SMALL = dict(hidden=(8, 8), n_members=3, epochs=3)


def disc(z):
    z = np.asarray(z)
    return (z**2).sum(-1) < R2


def uniform(n, seed, dim=2):
    return np.random.default_rng(seed).uniform(-1, 1, (n, dim))


@pytest.fixture(scope="module")
def system():
    return ODESystem(lambda t, x: -x, 2, [0, 0], [-1, -1], [1, 1], names=["a", "b"], units=["rad", "rad/s"])


@pytest.fixture(scope="module")
def other_system():
    return ODESystem(lambda t, x: -2 * x, 2, [0, 0], [-1, -1], [1, 1])


@pytest.fixture(scope="module")
def model(system):
    z = uniform(2000, 0)
    return StabilitySurrogate(system, horizon=10.0, kind="forward", seed=0).fit(z, disc(z))


@pytest.fixture
def small(system):
    z = uniform(300, 1)
    return StabilitySurrogate(system, **SMALL).fit(z, disc(z))


# ---------------------------------------------------------------------- learning
def test_learns_the_disc(model):
    z = uniform(20_000, 99)
    assert model.score(z, disc(z)) >= 0.97
    p = model.stable_proba(z)
    assert p.shape == (20_000,) and p.dtype == np.float64 and p.min() >= 0 and p.max() <= 1
    assert model.stable_proba([0.0, 0.0])[0] > 0.95 and model.stable_proba([0.95, 0.95])[0] < 0.05


def test_fitted_attributes(model, system):
    check_is_fitted(model)
    assert len(model.members_) == 5
    assert model.n_features_in_ == 2 and model.names_ == ("a", "b") and model.units_ == ("rad", "rad/s")
    np.testing.assert_array_equal(model.lower_, [-1, -1])
    assert model.fingerprint_ == system.fingerprint
    assert model.threshold_ is None and model.n_fits_ == 1
    assert len(model.history_["train_loss"]) == model.history_["epochs"] == 60
    meta = model.metadata_
    assert meta["system"]["fingerprint"] == system.fingerprint
    assert meta["system"]["describe"] == system.describe()
    assert meta["horizon"] == 10.0 and meta["kind"] == "forward"
    assert meta["training"]["n_train"] == 2000 and meta["training"]["train_accuracy"] > 0.97
    assert meta["architecture"]["hidden"] == [32, 32, 32]
    json.dumps(meta)


def test_uncertainty_higher_near_the_boundary(model):
    angle = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    ring = np.sqrt(R2) * np.stack([np.cos(angle), np.sin(angle)], 1)
    far = np.concatenate([0.1 * ring, np.clip(1.35 * ring, -1, 1)])
    for kind in ("mutual_information", "std", "entropy"):
        u_near, u_far = model.uncertainty(ring, kind=kind), model.uncertainty(far, kind=kind)
        assert u_near.shape == (200,) and (u_far >= 0).all()
        assert u_near.mean() > 5 * u_far.mean(), kind
    with pytest.raises(ValueError, match="kind"):
        model.uncertainty(ring, kind="variance")


def test_one_point_batch_and_input_types_agree(model):
    z = uniform(64, 5)
    p = model.stable_proba(z)
    np.testing.assert_allclose(model.stable_proba(z[7]), p[7:8], rtol=0, atol=1e-6)
    assert model.stable_proba(z[7]).shape == (1,)
    np.testing.assert_array_equal(model.stable_proba(torch.as_tensor(z)), p)
    np.testing.assert_array_equal(model.stable_proba(z.tolist()), p)
    np.testing.assert_allclose(model.stable_proba(torch.as_tensor(z, dtype=torch.float32)), p, atol=1e-5)
    np.testing.assert_allclose(model.stable_proba(np.asfortranarray(z)), p, atol=1e-6)
    assert model.member_proba(z).shape == (5, 64)
    np.testing.assert_allclose(model.member_proba(z).mean(0), p, atol=1e-6)


def test_predict_threshold(model):
    z = uniform(500, 6)
    p = model.stable_proba(z)
    assert model.predict(z).dtype == bool
    np.testing.assert_array_equal(model.predict(z), p >= 0.5)
    np.testing.assert_array_equal(model.predict(z, threshold=0.9), p >= 0.9)
    with pytest.raises(ValueError, match="threshold"):
        model.predict(z, threshold=float("nan"))


def test_predict_proba_is_shaped_as_scikit_learn_shapes_it(model):
    """Two columns in the order of ``classes_`` (unstable, stable), rows summing to one; the second is
    ``stable_proba``; scikit-learn's metrics read it as they read any classifier's."""
    from sklearn.metrics import log_loss, roc_auc_score

    z = uniform(2000, 7)
    both, p = model.predict_proba(z), model.stable_proba(z)
    assert both.shape == (2000, 2) and both.dtype == np.float64
    np.testing.assert_array_equal(model.classes_, [False, True])
    np.testing.assert_array_equal(both[:, 1], p)
    np.testing.assert_allclose(both.sum(1), 1.0, rtol=0, atol=1e-15)
    y = disc(z)
    np.testing.assert_array_equal(model.classes_[both.argmax(1)], model.predict(z, threshold=0.5))  # no tie at 0.5 here
    assert roc_auc_score(y, both[:, 1]) > 0.99
    assert log_loss(y, both, labels=model.classes_) < 0.2
    assert model.predict_proba([0.0, 0.0]).shape == (1, 2)
    with pytest.raises(NotFittedError):
        StabilitySurrogate(lower=[0, 0], upper=[1, 1]).classes_


def test_same_seed_same_model_different_seed_different(system):
    z = uniform(300, 2)
    a = StabilitySurrogate(system, seed=3, **SMALL).fit(z, disc(z))
    b = StabilitySurrogate(system, seed=3, **SMALL).fit(z, disc(z))
    c = StabilitySurrogate(system, seed=4, **SMALL).fit(z, disc(z))
    ta, tb, tc = a.members_.tensors(), b.members_.tensors(), c.members_.tensors()
    assert all(torch.equal(ta[k], tb[k]) for k in ta)
    assert not torch.equal(ta["W0"], tc["W0"])
    np.testing.assert_array_equal(a.stable_proba(z), b.stable_proba(z))


def test_box_without_system_and_sklearn_api():
    z = uniform(300, 3) * 2 + 5  # box [3, 7]^2
    m = StabilitySurrogate(lower=[3, 3], upper=[7, 7], **SMALL).fit(z, disc((z - 5) / 2))
    assert m.names_ == ("x1", "x2") and m.fingerprint_ is None and m.metadata_["system"] is None
    assert clone(m).get_params()["lower"] == [3, 3]
    with pytest.raises(ValueError, match="domain box"):
        StabilitySurrogate(**SMALL).fit(z, disc(z))
    with pytest.raises(ValueError, match="upper"):
        StabilitySurrogate(lower=[0, 0], upper=[1, 0], **SMALL).fit(z, disc(z))


def test_warm_start_continues_and_keeps_user_metadata(system):
    z = uniform(300, 4)
    m = StabilitySurrogate(system, **SMALL).fit(z, disc(z))
    m.metadata_["round"] = 1
    before = m.members_.tensors()
    m.set_params(lr=1e-6, epochs=1)
    m.fit(z, disc(z), warm_start=True)
    after = m.members_.tensors()
    assert m.n_fits_ == 2 and m.metadata_["round"] == 1 and m.metadata_["training"]["warm_start"]
    assert max(float((after[k] - before[k]).abs().max()) for k in before) < 1e-3
    assert any(not torch.equal(after[k], before[k]) for k in before)
    m.fit(z, disc(z))  # a cold fit re-initialises and forgets caller entries
    assert m.n_fits_ == 1 and "round" not in m.metadata_
    m.set_params(hidden=(4,))
    m.fit(z, disc(z))
    with pytest.raises(ValueError, match="warm_start needs the fitted architecture"):
        m.set_params(hidden=(8, 8)).fit(z, disc(z), warm_start=True)


def test_validation_data_early_stopping(system):
    z, zv = uniform(300, 5), uniform(200, 6)
    m = StabilitySurrogate(system, hidden=(8,), n_members=2, epochs=50, patience=2)
    m.fit(z, disc(z), z_val=zv, y_val=disc(zv))
    assert len(m.history_["val_loss"]) == m.history_["epochs"] <= 50
    assert 0 <= m.metadata_["training"]["val_accuracy"] <= 1
    with pytest.raises(ValueError, match="z_val and y_val"):
        m.fit(z, disc(z), z_val=zv)


def test_sample_weight(system):
    """Weights steer the fit: with the stable points weighted 1e-3, almost nothing is called stable."""
    z = uniform(400, 7)
    y = disc(z)
    zt = uniform(2000, 8)
    fit = dict(hidden=(16, 16), n_members=2, epochs=30)
    plain = StabilitySurrogate(system, **fit).fit(z, y).predict(zt).mean()
    light = StabilitySurrogate(system, **fit).fit(z, y, sample_weight=np.where(y, 1e-3, 1.0)).predict(zt).mean()
    assert plain > 0.3 and light < 0.05
    with pytest.raises(ValueError, match="sample_weight"):
        StabilitySurrogate(system, **SMALL).fit(z, disc(z), sample_weight=-np.ones(200))
    with pytest.raises(ValueError, match="sample_weight has 3 entries"):
        StabilitySurrogate(system, **SMALL).fit(z, disc(z), sample_weight=[1, 2, 3])


# ---------------------------------------------------------------------- bad input
def test_unfitted_refused(system, tmp_path):
    m = StabilitySurrogate(system)
    for call in (
        lambda: m.stable_proba([0, 0]),
        lambda: m.predict([0, 0]),
        lambda: m.uncertainty([0, 0]),
        lambda: m.member_proba([0, 0]),
        lambda: m.save(tmp_path / "x.pt"),
        lambda: m.calibrate([[0, 0]], [1]),
    ):
        with pytest.raises(NotFittedError, match="not fitted"):
            call()
    assert issubclass(NotFittedError, ValueError)


@pytest.mark.parametrize(
    "z, match",
    [
        ([[0.1, float("nan")]], r"z\[0, 1\] is nan"),
        ([[0.1, 0.2], [float("inf"), 0.0]], r"z\[1, 0\] is inf"),
        (np.zeros((4, 3)), r"shape \(batch, 2\) or \(2,\), got \(4, 3\)"),
        (np.zeros((2, 2, 2)), "shape"),
        (np.zeros((0, 2)), "no points"),
        ([["a", "b"]], "numeric"),
    ],
)
def test_bad_queries_refused(small, z, match):
    for call in (small.stable_proba, small.predict, small.uncertainty):
        with pytest.raises(ValueError, match=match):
            call(z)


def test_bad_training_data_refused(system):
    z = uniform(50, 8)
    y = disc(z)
    m = StabilitySurrogate(system, **SMALL)
    bad_z = z.copy()
    bad_z[3, 1] = np.nan
    cases = [
        ((bad_z, y), r"z\[3, 1\] is nan"),
        ((z[:, :1], y), "shape"),
        ((z, y[:-1]), "49 entries but there are 50 points"),
        ((z, np.where(y, 2, 0)), "0/1 or bool"),
        ((z, y * 0.5), "0/1 or bool"),
        ((z, np.ones(50, bool)), "only stable"),
        ((z, np.zeros(50)), "only unstable"),
    ]
    for (zz, yy), match in cases:
        with pytest.raises(ValueError, match=match):
            m.fit(zz, yy)
    with pytest.raises(ValueError, match="out_of_domain"):
        StabilitySurrogate(system, out_of_domain="clip").fit(z, y)


def test_out_of_domain_warn_raise_ignore(system, small):
    z = np.array([[0.0, 0.0], [1.5, 0.0], [0.0, -3.0]])
    with pytest.warns(OutOfDomainWarning, match="2 of 3 points"):
        small.stable_proba(z)
    with pytest.raises(ValueError, match=r"2 of 3 points .* outside the domain box"):
        small.stable_proba(z, out_of_domain="raise")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert small.stable_proba(z, out_of_domain="ignore").shape == (3,)
        small.stable_proba([1.0, -1.0])  # the box is closed
    with pytest.raises(ValueError, match="out_of_domain must be one of"):
        small.stable_proba([0.0, 0.0], out_of_domain="clip")
    strict = StabilitySurrogate(system, out_of_domain="raise", **SMALL).fit(uniform(100, 9), disc(uniform(100, 9)))
    with pytest.raises(ValueError, match="outside"):
        strict.uncertainty(z)
    with pytest.warns(OutOfDomainWarning):
        strict.predict(z, out_of_domain="warn")


# ---------------------------------------------------------------------- calibration
def test_calibrate_keeps_false_stable_rate(system):
    z = uniform(1000, 10)
    m = StabilitySurrogate(system, hidden=(16, 16), epochs=20).fit(z, disc(z))
    zv = uniform(3000, 11)
    yv = disc(zv)
    r = m.calibrate(zv, yv, max_false_stable=0.002)
    assert isinstance(r, ThresholdResult) and m.threshold_ == r.threshold and m.calibration_ == r
    pred = m.predict(zv)
    assert np.sum(pred & ~yv) / np.sum(~yv) <= 0.002
    assert r.false_stable_rate <= 0.002 and 0 <= r.false_unstable_rate < 1
    assert m.metadata_["calibration"]["threshold"] == r.threshold
    m.fit(z, disc(z), warm_start=True)  # the model changed: the calibration is dropped
    assert m.threshold_ is None and m.metadata_["calibration"] is None


# ---------------------------------------------------------------------- save / load
def test_save_load_round_trip(model, system, tmp_path):
    m = clone(model).fit(uniform(500, 12), disc(uniform(500, 12)))
    m.calibrate(uniform(1000, 13), disc(uniform(1000, 13)), 0.01)
    m.metadata_["note"] = {"round": 3}
    path = m.save(tmp_path / "model.pt")
    assert os.listdir(tmp_path) == ["model.pt"]  # no temporary file left behind
    back = StabilitySurrogate.load(path, system=system)
    z = uniform(5000, 14)
    np.testing.assert_array_equal(back.stable_proba(z), m.stable_proba(z))
    np.testing.assert_array_equal(back.uncertainty(z), m.uncertainty(z))
    np.testing.assert_array_equal(back.predict(z), m.predict(z))
    assert back.threshold_ == m.threshold_ and back.calibration_ == m.calibration_
    assert back.metadata_["note"] == {"round": 3}
    assert back.metadata_["system"]["fingerprint"] == system.fingerprint
    assert back.metadata_["system"]["describe"] == system.describe()
    assert back.metadata_["domain"]["units"] == ["rad", "rad/s"]
    assert back.metadata_["horizon"] == 10.0 and back.metadata_["kind"] == "forward"
    assert back.metadata_["training"] == m.metadata_["training"]
    assert isinstance(back.metadata_["package_version"], str)
    assert back.history_["train_loss"] == m.history_["train_loss"]
    assert back.get_params()["hidden"] == m.get_params()["hidden"] and back.system is system
    # without a system: the box, names and units come from the file
    alone = StabilitySurrogate.load(path)
    assert alone.names_ == ("a", "b") and alone.fingerprint_ == system.fingerprint
    np.testing.assert_array_equal(alone.stable_proba(z), m.stable_proba(z))
    # and the loaded model can keep training
    alone.fit(z[:300], disc(z[:300]), warm_start=True)
    assert alone.n_fits_ == 2 and alone.metadata_["system"]["fingerprint"] == system.fingerprint


def test_load_refuses_wrong_system(small, system, other_system, tmp_path):
    path = small.save(tmp_path / "m.pt")
    with pytest.raises(ValueError, match=f"{system.fingerprint}.*{other_system.fingerprint}"):
        StabilitySurrogate.load(path, system=other_system)


def test_load_refuses_truncated_corrupt_and_foreign_files(small, tmp_path):
    path = small.save(tmp_path / "m.pt")
    data = path.read_bytes()
    cases = {"half.pt": data[: len(data) // 2], "empty.pt": b"", "text.pt": b"hello, not a model\n"}
    flipped = bytearray(data)  # one weight's bits flipped inside the stored tensor data
    at = data.find(small.members_.weights[0].detach().numpy().tobytes())
    assert at > 0
    flipped[at + 5] ^= 0xFF
    cases["flipped.pt"] = bytes(flipped)
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    with open(tmp_path / "pickle.pt", "wb") as fh:
        pickle.dump({"format": "wpp-roa-surrogate", "obj": object()}, fh)
    for name in [*cases, "other.pt", "pickle.pt"]:
        with pytest.raises(ValueError, match="truncated or not a surrogate file"):
            StabilitySurrogate.load(tmp_path / name)
    with pytest.raises(FileNotFoundError):
        StabilitySurrogate.load(tmp_path / "missing.pt")


def test_save_replaces_atomically_and_refuses_unjsonable_metadata(small, tmp_path):
    path = tmp_path / "m.pt"
    small.save(path)
    small.metadata_["bad"] = object()
    with pytest.raises(ValueError, match="JSON"):
        small.save(path)
    del small.metadata_["bad"]
    StabilitySurrogate.load(path)  # the earlier file is intact
    assert os.listdir(tmp_path) == ["m.pt"]


def test_a_model_that_calls_nothing_stable_saves_and_loads(small, system, tmp_path):
    """No cut in [0, 1] meets the target (an unstable point at p = 1): NONE_STABLE, just above 1, and the file loads."""
    import copy

    from surrogate.threshold import NONE_STABLE, conservative_threshold

    with pytest.warns(UserWarning, match=r"no threshold in \[0, 1\]"):
        r = conservative_threshold(np.array([1.0, 0.2, 0.9]), np.array([False, False, True]), 0.0)
    assert r.threshold == NONE_STABLE and 1.0 < NONE_STABLE < 1.0 + 1e-15
    m = copy.deepcopy(small)
    m.threshold_ = r.threshold
    m.save(tmp_path / "none.pt")
    back = StabilitySurrogate.load(tmp_path / "none.pt", system=system)
    zv = uniform(400, 12)
    assert back.threshold_ == NONE_STABLE and not back.predict(zv).any()
    with pytest.raises(ValueError, match=r"threshold must be a probability cut in \[0, 1\]"):
        back.predict(zv, threshold=2.0)


def test_huge_finite_points_get_a_probability_not_nan(small):
    z = np.array([[3.5e38, 0.0], [-1e300, 1e300], [0.1, 0.1]])
    p = small.stable_proba(z, out_of_domain="ignore")
    assert np.all(np.isfinite(p)) and np.all((p >= 0) & (p <= 1))
    np.testing.assert_allclose(p[2], small.stable_proba(z[2:])[0])
