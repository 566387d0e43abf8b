"""Surrogate estimate of clearing windows, guided confirmation, figures (exact stand-in classifier)."""

import math

import numpy as np
import pytest
import torch

from anchors import SEED_CCT
from sampling.cct import estimate_cct, fault_on_samples, guided_clearing, run_cct
from solvers import ODESystem
from solvers.faults.scenario import FaultScenario


def disc_scenario() -> FaultScenario:
    """As in tests/solvers/faults/test_clearing.py: windows [0, 1/6] and [5/6, 7/6] s."""
    w = 2 * math.pi
    fo = ODESystem(lambda t, z: torch.stack([-w * z[:, 1], w * (z[:, 0] - 1.0)], 1), 2, [0.0, 0.0], [-3, -3], [3, 3],
                    fixed_point=False)
    pf = ODESystem(lambda t, z: -z * (1.0 - (z * z).sum(1, keepdim=True)), 2, [0.0, 0.0], [-2, -2], [2, 2])
    return FaultScenario(fo, pf, name="disc")


class DiscModel:
    """Stand-in with the StabilitySurrogate interface: P(stable) = 1 inside a disc of radius ``r``."""

    def __init__(self, r=1.0):
        self.r = r

    def stable_proba(self, z):
        return (np.linalg.norm(np.asarray(z), axis=1) < self.r).astype(float)


def test_estimate_windows_on_the_trajectory():
    sc = disc_scenario()
    est = estimate_cct(DiscModel(), sc, t_max=1.25)
    assert len(est.windows) == 2
    assert abs(est.cct - 1 / 6) < 1e-4 and abs(est.windows[1][0] - 5 / 6) < 1e-4 and abs(est.windows[1][1] - 7 / 6) < 1e-4
    assert [k for _, k in est.edges] == ["exit", "entry", "exit"]
    assert "CCT: 166." in est.summary()


class ScreenedDiscModel(DiscModel):
    """A :class:`DiscModel` with a stand-in screen: sure of points farther than ``band`` from the circle;
    counts the calls whose rows it is not sure of (a look ahead's calls, the cost an estimate saves)."""

    screen_ = "stand-in"

    def __init__(self, r=1.0, band=0.05):
        super().__init__(r)
        self.band, self.unsure_calls = band, []

    def screened(self, z):
        return np.abs(np.linalg.norm(np.asarray(z), axis=1) - self.r) > self.band

    def screen_proba(self, z):  # the screens' answers alone: no call counted
        return np.where(self.screened(z), super().stable_proba(z), np.nan)

    def stable_proba(self, z):
        unsure = int((~self.screened(z)).sum())
        if unsure:
            self.unsure_calls.append(unsure)
        return super().stable_proba(z)


@pytest.mark.parametrize("band, saved", [(0.01, 1), (0.05, 0)])
def test_an_estimate_with_a_screen_classifies_its_unsure_points_and_first_brackets_in_one_call(band, saved):
    """Where the screen is sure of most of the trajectory, the grid's unsure points and the first refinement
    pass of every bracket that may change class go to the model in one call, one call fewer; the estimate
    is the one without a screen.  Where too many brackets may change class (PREFETCH_POINTS), the grid and
    each pass call the model as before (a band of 0.05 about the circle holds 54 grid points, 57 brackets)."""
    sc = disc_scenario()
    plain_model = ScreenedDiscModel(band=band)
    plain_model.screen_ = None  # no screen: every call is the model's
    plain = estimate_cct(plain_model, sc, t_max=1.25, tol=1e-5)
    model = ScreenedDiscModel(band=band)
    got = estimate_cct(model, sc, t_max=1.25, tol=1e-5)
    assert got.windows == plain.windows and got.cct == plain.cct and got.edges == plain.edges
    np.testing.assert_array_equal(got.proba, plain.proba)
    assert len(plain_model.unsure_calls) == 3  # the grid, then the passes to 62.5 us and to 3.9 us
    assert len(model.unsure_calls) == len(plain_model.unsure_calls) - saved, model.unsure_calls
    assert sum(model.unsure_calls) <= sum(plain_model.unsure_calls) + saved * 512


def test_cct_is_zero_when_clearing_at_once_is_unstable():
    """The same rule as the ground truth: a first window that opens after tc = 0 gives CCT 0, not its end."""
    sc = disc_scenario()
    late = FaultScenario(sc.fault_on, sc.post_fault, start=[2.0, 0.0], name="late")
    est = estimate_cct(DiscModel(), late, t_max=1.0)
    assert len(est.windows) == 1 and abs(est.windows[0][1] - 2 / 3) < 1e-4
    assert est.cct == 0.0
    g = guided_clearing(late, est, rtol=1e-9, atol=1e-9)
    assert g.cct == 0.0 and len(g.brackets) == 2


def test_guided_confirmation_takes_few_simulations_and_matches():
    sc = disc_scenario()
    # a slightly wrong surrogate (radius 0.999): the guide walks to the true edges
    est = estimate_cct(DiscModel(0.9995), sc, t_max=1.25)
    g = guided_clearing(sc, est, rtol=1e-9, atol=1e-9)
    assert len(g.brackets) == 3 and g.n_simulations <= 3 * 5
    for (s, u, _), want in zip(g.brackets, (1 / 6, 5 / 6, 7 / 6)):
        assert abs(s - u) <= 1e-4 + 1e-12 and abs(s - want) <= 1.2e-4
    assert abs(g.cct - 1 / 6) <= 1.2e-4


@pytest.mark.parametrize("kw, msg", [
    ({"t_max": "0.4"}, r"t_max must be a number \[s\]"),
    ({"step": 0.0}, "step must be positive and finite"),
    ({"resolution": 0.5, "verify": True}, r"resolution \(0.5 s\) must not exceed t_max \(0.4 s\)"),
])
def test_run_cct_checks_its_times_before_any_work(kw, msg):
    """The same checks as ``clearing_windows`` (solvers.faults.clearing.check_seconds), before any simulation."""
    with pytest.raises(ValueError, match=msg):
        run_cct(DiscModel(), disc_scenario(), **{"t_max": 0.4, **kw})


def test_run_cct_writes_figures_and_summary(tmp_path):
    sc = disc_scenario()
    res = run_cct(DiscModel(), sc, t_max=0.4, out=tmp_path)
    assert res.cct == res.estimate.cct and res.verification is None and str(res) == res.text
    for f in res.files:
        assert f.exists() and f.stat().st_size > 0
    assert "CCT: 166." in (tmp_path / "cct.txt").read_text()


def test_samples_interpolate_between_grid_points():
    sc = disc_scenario()
    s = fault_on_samples(sc, 0.5, 1e-3)
    t = np.array([0.12345, 0.4321])
    want = np.stack([1 - np.cos(2 * np.pi * t), -np.sin(2 * np.pi * t)], 1)
    np.testing.assert_allclose(s.at(t).numpy(), want, atol=1e-8)


@pytest.mark.slow
def test_guided_confirmation_of_the_seed_cct_from_an_estimate_1ms_off():
    from sampling.cct import CCTEstimate
    from solvers.faults.scenario import fault_scenario, seed_fault_case

    sc = fault_scenario(seed_fault_case())
    guess = SEED_CCT + 0.9e-3          # a synthetic estimate, 0.9 ms late
    t = np.array([0.0, 1.2])
    est = CCTEstimate(t=t, proba=np.array([1.0, 0.0]), stable=np.array([True, False]), windows=[(0.0, guess)],
                      edges=[(guess, "exit")], cct=guess, t_max=1.2, step=1e-3, tol=1e-4, threshold=0.5,
                      seconds=0.0, n_queries=0, name="synthetic")
    g = guided_clearing(sc, est)
    (s, u, kind), = g.brackets
    assert kind == "exit" and 0 < u - s <= 1e-4 + 1e-12
    assert abs(g.cct - SEED_CCT) <= 1e-4 + 1e-12 and g.cct == s
    assert g.n_simulations <= 10 and g.n_fault_on_runs <= 9
