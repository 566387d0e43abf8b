"""The screens (surrogate/screen.py, surrogate/cascade.py): where one answers, the cascade answers as the
look-ahead model does."""

import math

import numpy as np
import pytest
import torch

import solvers
from sampling.evaluation import band_test_set, reverse_time_ends
from sampling.screening import add_screen
from solvers import PlantSystem, seed_case
from surrogate import StabilitySurrogate
from surrogate.screen import Interval, sure_interval


@pytest.fixture(scope="module")
def plant():
    return PlantSystem(seed_case())


@pytest.fixture(scope="module")
def teacher(plant):
    """A look-ahead model of the seed plant, calibrated, with its verification margin and a cascade of
    screens: on the point, and after 5, 10 and 15 of the look ahead's 20 steps."""
    rng = np.random.default_rng(0)
    z = rng.uniform(plant.lower, plant.upper, (2000, 4))
    y = solvers.label(plant, z, 2.25)
    model = StabilitySurrogate(plant, lookahead=0.3, hidden=(16, 16), n_members=2, epochs=40,
                               out_of_domain="ignore").fit(z, y)
    zv = rng.uniform(plant.lower, plant.upper, (1000, 4))
    yv = solvers.label(plant, zv, 2.25)
    model.calibrate(zv, yv, max_false_stable=0.02)
    model.calibrate_verification(zv, yv, max_error=0.002)
    add_screen(model, z, seed=0, n_fit=3000, n_cal=6000, ellipsoid=solvers.lyapunov_ellipsoid(plant), horizon=2.25,
               at=(0.0, 0.25, 0.5, 0.75))
    return model


@pytest.fixture(scope="module")
def hard_points(teacher, plant):
    """Fresh points of the kinds that could differ: uniform, and bands around the model's own boundary
    (within 8 %, 2 % and 0.5 % of the domain, and one around the ends of fresh reverse-time runs, the
    whole boundary), none of them seen by the screen."""
    rng = np.random.default_rng(99)
    thr = teacher.threshold_

    def answer(z):
        return teacher.stable_proba(z, screen=False) >= thr

    ends = reverse_time_ends(plant, solvers.lyapunov_ellipsoid(plant), 2.25, 1500, rng)
    return {"uniform": rng.uniform(plant.lower, plant.upper, (20000, 4)),
            "whole band": band_test_set(answer, plant.lower, plant.upper, 6000, rng, stable=ends, crossings=1500).z,
            "wide band": band_test_set(answer, plant.lower, plant.upper, 6000, rng, width=0.08).z,
            "band": band_test_set(answer, plant.lower, plant.upper, 6000, rng).z,
            "thin band": band_test_set(answer, plant.lower, plant.upper, 6000, rng, width=0.005).z}


#: The share of points the screen may answer unstable where the model is unsure of them (surrogate.screen's
#: SCREEN_MAX_DISAGREE on its held-out points, with room for fresh ones).
CAUTIOUS = 1e-3


def test_the_cascade_answers_as_the_model_wherever_the_screen_answers(teacher, hard_points):
    """Wherever the model is sure, the cascade's answer is the model's; where it is unsure (verification would
    ask the solver) the screen may answer unstable, on a bounded share of points."""
    thr = teacher.threshold_
    below, above = teacher.verify_margin_
    for name, z in hard_points.items():
        sure = teacher.screened(z)
        p_model = teacher.stable_proba(z, screen=False)
        got = teacher.predict(z)
        model_unsure = (p_model > thr - below) & (p_model < thr + above)
        differ = got != (p_model >= thr)
        np.testing.assert_array_equal(got[~model_unsure], (p_model >= thr)[~model_unsure], err_msg=name)
        assert not got[differ].any() and np.all(sure[differ]), name  # the screen's cautious answers
        assert differ.mean() <= CAUTIOUS, (name, int(differ.sum()))
        assert np.all(p_model[sure & got] >= thr), name  # its stable answers: the model's (sure ones: verified)
        p = teacher.stable_proba(z)
        # the model's own P where the screen is unsure (a batch of another size rounds the last float32 bit)
        np.testing.assert_allclose(p[~sure], p_model[~sure], rtol=1e-6, atol=0)
        np.testing.assert_array_equal(p >= thr, got)
    # calibrated on the whole boundary too (a band around the ends of reverse-time runs of its own) and on
    # points all but on it (the edge)
    first = teacher.screen_.screens[0]
    assert first.record["n_calibration"] == 30000
    assert {"answered_band_reverse", "answered_edge"} <= set(teacher.screen_.record)
    # the screens are no bystanders: they answer most uniform points and many near the boundary
    shares = {name: teacher.screened(z).mean() for name, z in hard_points.items()}
    assert shares["uniform"] > 0.5 and shares["wide band"] > 0.1


def test_the_screens_along_the_look_ahead_answer_where_the_plain_one_is_unsure(teacher, hard_points):
    """Each later screen reads the state after more of the look ahead and answers band points no earlier one
    did; what each answers is recorded, and each answer says how many steps its network read."""
    import copy

    assert teacher.screen_.steps == (0, 5, 10, 15)
    plain = copy.deepcopy(teacher)
    plain.screen_ = type(teacher.screen_)(teacher.screen_.screens[:1])
    z = hard_points["band"]
    got = teacher.answer(z)
    assert got.stage.tolist() == np.where(teacher.screened(z), 0, 1).tolist()
    by_steps = {s: float((got.steps == s).mean()) for s in (0, 5, 10, 15, 20)}
    assert sum(by_steps.values()) == pytest.approx(1.0)
    assert by_steps[5] > 0 and by_steps[10] > 0 and by_steps[15] > 0, by_steps
    assert teacher.screened(z).mean() > plain.screened(z).mean() + 0.1
    np.testing.assert_array_equal(got.steps[got.stage == 1], 20)
    ps = teacher.screen_proba(z)  # the screens' answers alone, NaN where the model answers
    np.testing.assert_array_equal(np.isnan(ps), got.stage == 1)
    np.testing.assert_array_equal(ps[got.stage == 0], got.p_stable[got.stage == 0])
    rec = teacher.screen_.record
    assert rec["answered_band"] == pytest.approx(sum(rec["by_steps"][k]["answered_band"] for k in ("0", "5", "10", "15")))


def test_verified_answers_are_those_of_the_model_with_the_screen(teacher, hard_points):
    """The solver answers wherever the model is unsure, but for the few points the screen answers unstable
    there: a labelling that contradicts the model shows each such point."""
    thr = teacher.threshold_
    below, above = teacher.verify_margin_

    def contrary(z):
        return ~(teacher.stable_proba(z, screen=False) >= thr)

    for name, z in hard_points.items():
        got, sent = teacher.predict(z, verify=contrary, return_verified=True)
        p_model = teacher.stable_proba(z, screen=False)
        unsure = (p_model > thr - below) & (p_model < thr + above)
        want = p_model >= thr
        want[unsure] = ~want[unsure]
        skipped = unsure & ~sent  # unsure points the screen answered
        assert np.all(teacher.screened(z)[skipped]) and not got[skipped].any(), name
        assert skipped.mean() <= CAUTIOUS and not (sent & ~unsure).any(), name
        np.testing.assert_array_equal(got[~skipped], want[~skipped], err_msg=name)


def test_another_threshold_or_a_wider_margin_asks_the_model(teacher, hard_points):
    z = hard_points["band"]
    p_model = teacher.stable_proba(z, screen=False)
    np.testing.assert_array_equal(teacher.predict(z, threshold=0.3), p_model >= 0.3)
    scr, thr = teacher.screen_, teacher.decision_threshold
    assert scr.intervals(0.3, (0.0, 0.0)) is None  # the screens have no answers for another threshold
    wide = tuple(m + 0.01 for m in teacher.verify_margin_)
    assert scr.intervals(thr, wide) is None and len(scr.intervals(thr, (0.0, 0.0))) == 4


def test_answer_gives_every_figure_in_one_pass(teacher, hard_points):
    z = np.vstack([hard_points["uniform"][:3000], hard_points["band"][:3000]])
    got = teacher.answer(z)
    np.testing.assert_array_equal(got.stage == 0, teacher.screened(z))
    np.testing.assert_array_equal(got.stable, teacher.predict(z))
    np.testing.assert_allclose(got.p_stable, teacher.stable_proba(z), rtol=0, atol=1e-7)
    rest = got.stage == 1
    np.testing.assert_allclose(got.uncertainty[rest], teacher.uncertainty(z)[rest], rtol=1e-6, atol=1e-9)
    assert got.counts()["screen"] + got.counts()["model"] == len(z) and got.counts()["solver"] == 0
    v = teacher.answer(z, verify=lambda zz: np.ones(len(zz), bool))
    assert np.all(v.stable[v.stage == 2]) and v.counts()["solver"] > 0
    p_model = teacher.stable_proba(z, screen=False)
    below, above = teacher.verify_margin_
    unsure = (p_model > teacher.threshold_ - below) & (p_model < teacher.threshold_ + above)
    assert not (v.verified & ~unsure).any() and (unsure & ~v.verified).mean() <= CAUTIOUS


def test_the_screen_survives_save_and_load(teacher, hard_points, plant, tmp_path):
    path = teacher.save(tmp_path / "m.pt")
    back = StabilitySurrogate.load(path, system=plant)
    z = hard_points["band"]
    np.testing.assert_array_equal(back.screened(z), teacher.screened(z))
    np.testing.assert_array_equal(back.stable_proba(z), teacher.stable_proba(z))
    assert back.metadata_["screen"]["stages"] == teacher.screen_.to_dict()["stages"]
    assert back.screen_.steps == (0, 5, 10, 15)


def test_files_of_format_version_3_read_their_screen_as_a_cascade_of_one(teacher, hard_points, plant, tmp_path):
    """A file written before cascades (version 3: one screen's description and unprefixed tensors) loads
    with that screen alone."""
    import copy
    import json

    from surrogate import model_file as mf

    m = copy.deepcopy(teacher)
    m.screen_ = type(teacher.screen_)(teacher.screen_.screens[:1])
    want = m.stable_proba(hard_points["band"])
    path = m.save(tmp_path / "m.pt")
    blob = torch.load(path, weights_only=True)
    meta = json.loads(blob["metadata"])
    meta["screen"] = meta["screen"]["stages"][0]
    meta["screen"].pop("steps")
    blob["metadata"] = json.dumps(meta, sort_keys=True)
    blob["format_version"] = 3
    blob["screen_tensors"] = {k.split(".", 1)[1]: v for k, v in blob["screen_tensors"].items()}
    blob["checksum"] = mf.checksum(blob["tensors"], blob["metadata"], blob["history"], blob["screen_tensors"])
    torch.save(blob, path)
    back = StabilitySurrogate.load(path, system=plant)
    assert back.screen_.steps == (0,)
    np.testing.assert_array_equal(back.stable_proba(hard_points["band"]), want)


def test_a_new_calibration_or_fit_drops_the_screen(teacher, plant):
    import copy

    zv = np.random.default_rng(5).uniform(plant.lower, plant.upper, (300, 4))
    yv = teacher.stable_proba(zv, screen=False) > 0.5
    for step in (lambda m: m.calibrate(zv, yv), lambda m: m.calibrate_verification(zv, yv),
                 lambda m: m.fit(zv, yv, warm_start=True)):
        m = copy.deepcopy(teacher)
        step(m)
        assert m.screen_ is None and m.metadata_["screen"] is None
        assert not m.screened(zv).any()


def test_sure_interval_by_hand():
    # teacher: thr 0.5, no margin; scores of six points (both rows alike: one member)
    p = np.array([0.0, 0.1, 0.4, 0.6, 0.9, 1.0])
    s1 = np.array([-9.0, -6.0, -1.0, 2.0, 5.0, 8.0])
    lo, hi = sure_interval(np.stack([s1, s1]), p, 0.5, (0.0, 0.0), slack=1.0)
    # hi: 1 above the largest score of an unstable point (-1 + 1 = 0); lo: 1 below the smallest of a stable
    # one (2 - 1 = 1), held at or below logit(0.5) = 0
    assert (lo, hi) == (0.0, 0.0)
    lo, hi = sure_interval(np.stack([s1, s1]), p, 0.5, (0.3, 0.3), slack=1.0)
    # sure stable: p >= 0.8 (scores 5, 8); sure unstable: p <= 0.2 (-9, -6)
    assert hi == pytest.approx(3.0) and lo == pytest.approx(-2.0)  # beyond logit(0.8) = 1.39, logit(0.2)
    # a lone stable point deep among the unstable ones closes the unstable side ...
    p2, s2 = np.append(p, 0.7), np.append(s1, -50.0)
    lo2, _ = sure_interval(np.stack([s2, s2]), p2, 0.5, (0.3, 0.3), slack=1.0)
    assert lo2 == pytest.approx(-51.0)
    # ... unless one disagreement in seven is allowed there, as the teacher is unsure of it (0.2 < p < 0.8) ...
    lo3, _ = sure_interval(np.stack([s2, s2]), p2, 0.5, (0.3, 0.3), slack=1.0, max_disagree=1 / 7)
    assert lo3 == pytest.approx(lo)
    # ... but never one the teacher is sure is stable, and never on the stable side
    p5 = np.append(p, 0.95)
    lo5, _ = sure_interval(np.stack([s2, s2]), p5, 0.5, (0.3, 0.3), slack=1.0, max_disagree=1 / 7)
    assert lo5 == pytest.approx(-51.0)
    p4, s4 = np.append(p, 0.1), np.append(s1, 50.0)
    _, hi4 = sure_interval(np.stack([s4, s4]), p4, 0.5, (0.3, 0.3), slack=1.0, max_disagree=1 / 7)
    assert hi4 == pytest.approx(51.0)


def test_sure_interval_without_one_class_answers_nothing_on_that_side():
    s = np.stack([np.linspace(-5, 5, 11)] * 2)
    lo, hi = sure_interval(s, np.zeros(11), 0.5, (0.0, 0.0), slack=1.0)
    assert lo == -math.inf and hi == math.inf


@pytest.mark.parametrize("kw, message", [
    ({"slack": -1.0}, "slack must be a finite number >= 0"),
    ({"max_disagree": 1.0}, r"max_disagree must lie in \[0, 1\)"),
    ({"s": np.zeros(6)}, r"s must be \(2, n\)"),
])
def test_sure_interval_refuses_bad_input(kw, message):
    args = {"s": np.zeros((2, 6)), "p": np.linspace(0, 1, 6), "threshold": 0.5, "margin": (0.0, 0.0), "slack": 1.0}
    args.update(kw)
    with pytest.raises(ValueError, match=message):
        sure_interval(**args)


def test_interval_returns_p_on_its_side_of_the_unsure_interval():
    iv = Interval((0.2, 0.3), lo=-4.0, hi=4.0)
    s = torch.tensor([[-5.0, 6.0], [-5.0, 4.5]])
    p = iv.proba(s, 0.5)
    assert p[0] <= 0.3 and p[1] >= 0.8
    assert iv.covers((0.1, 0.3)) and not iv.covers((0.3, 0.1))
    with pytest.raises(ValueError, match="lo <= hi"):
        Interval((0.0, 0.0), lo=1.0, hi=0.0)


def test_a_tampered_screen_is_refused(teacher, tmp_path):
    path = teacher.save(tmp_path / "m.pt")
    blob = torch.load(path, weights_only=True)
    assert blob["format_version"] == 4
    assert set(blob["screen_tensors"]) == {f"{k}.{n}" for k in range(4) for n in ("W0", "b0", "W1", "b1", "W2", "b2")}
    blob["screen_tensors"]["2.W0"] = blob["screen_tensors"]["2.W0"] + 1.0
    torch.save(blob, path)
    with pytest.raises(ValueError, match="checksum mismatch"):
        StabilitySurrogate.load(path)


def test_a_model_without_a_screen_answers_as_before(teacher, hard_points):
    import copy

    m = copy.deepcopy(teacher)
    m.screen_ = None
    z = hard_points["band"]
    np.testing.assert_array_equal(m.stable_proba(z), teacher.stable_proba(z, screen=False))
    assert not m.screened(z).any() and m.answer(z).counts()["screen"] == 0


def test_files_of_format_version_2_still_read(teacher, hard_points, tmp_path):
    """A file written before the screen (version 2: no screen tensors) loads as a model without one."""
    import copy
    import json

    from surrogate import model_file as mf

    m = copy.deepcopy(teacher)
    m.screen_ = None
    path = m.save(tmp_path / "m.pt")
    blob = torch.load(path, weights_only=True)
    meta = json.loads(blob["metadata"])
    meta.pop("screen")
    blob["metadata"] = json.dumps(meta, sort_keys=True)
    blob["format_version"] = 2
    del blob["screen_tensors"]
    blob["checksum"] = mf.checksum(blob["tensors"], blob["metadata"], blob["history"])
    torch.save(blob, path)
    back = StabilitySurrogate.load(path, system=teacher.system)
    assert back.screen_ is None
    z = hard_points["band"][:500]
    np.testing.assert_array_equal(back.stable_proba(z), teacher.stable_proba(z, screen=False))
