"""The basin surrogate: classes as columns, verified answers, the confidence rule, files, slices."""

import math

import numpy as np
import pytest
import torch

from surrogate import NotFittedError
from surrogate.basin_model import BasinSurrogate, class_confidence
from surrogate.basin_slices import basin_slice, plot_basin_slice
from surrogate.model_file import SystemMismatch

CLASSES = ("left", "right", "ring")


def truth(z):
    """Three basins with closed-form borders: a disc of radius 0.5, and the two halves around it."""
    z = np.atleast_2d(z)
    return np.where(np.hypot(z[:, 0], z[:, 1]) < 0.5, "ring", np.where(z[:, 0] > 0, "right", "left"))


def draw(n, seed):
    return np.random.default_rng(seed).uniform(-1, 1, (n, 2))


@pytest.fixture(scope="module")
def model():
    z, zv = draw(3000, 0), draw(1000, 1)
    m = BasinSurrogate(lower=[-1, -1], upper=[1, 1], classes=CLASSES, epochs=80)
    m.fit(z, truth(z), z_val=zv, y_val=truth(zv))
    m.calibrate_verification(zv, truth(zv))
    return m


def test_the_columns_follow_the_classes_and_the_answers_are_right(model):
    z = draw(5000, 2)
    p = model.predict_proba(z)
    assert p.shape == (5000, 3) and np.allclose(p.sum(1), 1.0)
    assert model.classes_ == CLASSES
    assert np.array_equal(model.predict(z), np.asarray(CLASSES, dtype=object)[p.argmax(1)])
    assert model.score(z, truth(z)) > 0.98
    assert model.member_proba(z[:7]).shape == (5, 7, 3)
    for kind in ("mutual_information", "entropy", "margin"):
        u = model.uncertainty(z, kind=kind)
        assert u.shape == (5000,) and np.all(u >= 0)
    # the entropy is largest next to the borders, where the classes meet
    u = model.uncertainty(z, kind="entropy")
    near = np.abs(np.hypot(z[:, 0], z[:, 1]) - 0.5) < 0.03
    assert np.median(u[near]) > 10 * np.median(u[~near])


def test_verified_answers_ask_the_labeller_only_where_unsure(model):
    z = draw(5000, 3)
    calls = []

    def label_fn(q):
        calls.append(len(q))
        return truth(q)

    ans = model.answer(z, verify=label_fn)
    top = ans.proba.max(1)
    assert np.array_equal(ans.verified, top < model.verify_confidence_)
    assert calls == [int(ans.verified.sum())] and 0 < ans.verified.mean() < 0.2
    assert np.mean(ans.label == truth(z)) >= 0.999
    assert np.array_equal(ans.label[~ans.verified], model.predict(z)[~ans.verified])
    assert sum(ans.shares().values()) == pytest.approx(1.0)
    # a confidence of 1 asks the labeller wherever the model is short of certainty; one of 1/K nowhere
    all_ = model.answer(z[:50], verify=truth, confidence=1.0)
    assert np.array_equal(all_.verified, all_.proba.max(1) < 1.0) and all_.verified.any()
    assert not model.answer(z[:50], verify=truth, confidence=1 / 3).verified.any()


def test_class_confidence_leaves_the_allowed_errors_and_no_more():
    # ten points, three wrong with top probabilities 0.9, 0.8, 0.7
    p = np.array([[0.95, 0.05], [0.9, 0.1], [0.2, 0.8], [0.7, 0.3], [0.99, 0.01],
                  [0.6, 0.4], [0.1, 0.9], [0.85, 0.15], [0.05, 0.95], [0.3, 0.7]])
    y = np.array([0, 1, 0, 1, 0, 0, 1, 0, 1, 1])
    assert class_confidence(p, y, max_error=0.0, slack=0.0) == np.nextafter(0.9, 1)
    assert class_confidence(p, y, max_error=0.1, slack=0.0) == np.nextafter(0.8, 1)  # one may stay wrong
    assert class_confidence(p, y, max_error=0.3, slack=0.0) == 0.5  # all three may: nothing verified
    c = class_confidence(p, y, max_error=0.0, slack=1.0)
    assert math.log(c / (1 - c)) == pytest.approx(math.log(0.9 / 0.1) + 1.0)
    with pytest.raises(ValueError, match="column indices"):
        class_confidence(p, y + 2)
    with pytest.raises(ValueError, match="max_error"):
        class_confidence(p, y, max_error=1.0)


def test_labels_outside_the_classes_and_a_single_class_are_refused():
    z = draw(100, 4)
    with pytest.raises(ValueError, match=r"labels \['ring'\] are not among the classes"):
        BasinSurrogate(lower=[-1, -1], upper=[1, 1], classes=("left", "right"), epochs=1).fit(z, truth(z))
    with pytest.raises(ValueError, match="one class only"):
        BasinSurrogate(lower=[-1, -1], upper=[1, 1], epochs=1).fit(z, ["left"] * 100)
    with pytest.raises(ValueError, match="one label per point"):
        BasinSurrogate(lower=[-1, -1], upper=[1, 1], epochs=1).fit(z, truth(z)[:50])
    with pytest.raises(NotFittedError):
        BasinSurrogate(lower=[-1, -1], upper=[1, 1]).predict(z)
    m = BasinSurrogate(lower=[-1, -1], upper=[1, 1], epochs=2).fit(z, truth(z))
    assert m.classes_ == CLASSES  # sorted by default
    m.set_params(classes=("left", "right", "ring", "new"))
    with pytest.raises(ValueError, match="warm_start needs the same classes"):
        m.fit(z, truth(z), warm_start=True)
    with pytest.raises(ValueError, match="verify needs a confidence"):
        BasinSurrogate(lower=[-1, -1], upper=[1, 1], epochs=2).fit(z, truth(z)).predict(z, verify=truth)


def test_a_saved_model_answers_alike_and_a_changed_file_is_refused(model, tmp_path):
    path = model.save(tmp_path / "basins.pt")
    back = BasinSurrogate.load(path, label_fn=truth)
    z = draw(2000, 5)
    assert np.array_equal(back.predict_proba(z), model.predict_proba(z))
    assert back.classes_ == model.classes_ and back.verify_confidence_ == model.verify_confidence_
    assert np.array_equal(back.predict(z, verify=True), model.predict(z, verify=truth))
    blob = torch.load(path, weights_only=True)
    blob["tensors"]["W0"] = blob["tensors"]["W0"] + 1e-3
    torch.save(blob, tmp_path / "changed.pt")
    with pytest.raises(ValueError, match="checksum mismatch"):
        BasinSurrogate.load(tmp_path / "changed.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="not a basin model file"):
        BasinSurrogate.load(tmp_path / "junk.pt")


def test_the_system_gives_the_box_and_periodic_inputs_and_is_checked_on_load(tmp_path):
    import solvers

    def f(t, z):
        return torch.stack([z[:, 1], -0.1 * z[:, 1] + 0.5 - torch.sin(z[:, 0])], 1)

    system = solvers.ODESystem(f, 2, None, [-math.pi, -2.0], [math.pi, 2.0], periodic={0: 2 * math.pi})
    z = np.random.default_rng(6).uniform(system.lower, system.upper, (300, 2))
    y = np.where(np.cos(z[:, 0]) > 0, "a", "b")
    m = BasinSurrogate(system, epochs=3).fit(z, y)
    assert m.periodic_ == {0: 2 * math.pi} and m.members_.n_in == 3  # the angle as sine and cosine
    assert BasinSurrogate(system, periodic={}, epochs=3).fit(z, y).members_.n_in == 2
    path = m.save(tmp_path / "m.pt")
    other = solvers.ODESystem(lambda t, z: -z, 2, None, system.lower, system.upper)
    with pytest.raises(SystemMismatch):
        BasinSurrogate.load(path, other)
    assert BasinSurrogate.load(path, system).fingerprint_ == system.fingerprint


def test_a_slice_draws_the_basins_with_their_shares(model):
    sl = basin_slice(model, resolution=101)
    assert sl.label.shape == (101, 101) and sl.classes == CLASSES
    shares = sl.shares()
    assert shares["ring"] == pytest.approx(math.pi * 0.25 / 4, abs=0.01)
    assert shares["left"] == pytest.approx(shares["right"], abs=0.01)
    assert 0 < sl.unsure.mean() < 0.1
    verified = basin_slice(model, resolution=101, verify=truth)
    nodes = verified.grid.z.reshape(101, 101, 2)
    right = np.asarray(CLASSES)[verified.label] == truth(nodes.reshape(-1, 2)).reshape(101, 101)
    assert right.mean() >= 0.999
    fig = plot_basin_slice(sl)
    assert len(fig.axes) == 1
