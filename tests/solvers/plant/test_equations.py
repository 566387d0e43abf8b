"""The plant's equations with each row's inputs a column of a table, against the independent reference."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from solvers.faults.scenario import post_fault_system, seed_fault_case
from solvers.plant.equations import PlantEquations, stage_inputs
from solvers.plant.reference import ReferencePlant


@pytest.fixture(scope="module")
def plants():
    """Two post-fault plants (stage 0: the id ramp back; stage 1: constant inputs) with other PLL gains."""
    c = seed_fault_case()
    other = c.with_(converters=tuple(replace(x, kp=0.02, ki=1.0) for x in c.converters))
    return [post_fault_system(cc) for cc in (c, other)]


def _rows(plants, b=40, seed=0):
    """Points, times during the ramp and after it, and each row's (plant, stage) and column."""
    rng = np.random.default_rng(seed)
    p0 = plants[0]
    z = p0.lower + (p0.upper - p0.lower) * rng.random((b, 4))
    plant = rng.integers(0, 2, b)
    stage = rng.integers(0, 2, b)
    t = np.where(stage == 0, 0.3 * rng.random(b) * p0.switch_times[0], p0.switch_times[0] + rng.random(b))
    return z, t, plant, stage, plant * 2 + stage


def test_each_row_reads_its_own_column(plants):
    """vq of one table of four columns (two plants, two stages each), row by row as the reference computes it
    with that row's plant, stage and time; a single column as Python floats gives the same numbers."""
    cols = [c for p in plants for c in p.equations.columns]
    eq = PlantEquations(2, plants[0].w0, plants[0].wmax, cols, per_row=True)
    assert eq.table.shape == (2 + 2 + 4 + 4 + 2 + 2 + 2 + 2 + 2 + 2 + 1, 4) and eq.ramps
    z, t, plant, stage, code = _rows(plants)
    got = torch.stack(eq.vq(torch.as_tensor(z[:, 0::2].T.copy()), list(torch.as_tensor(z[:, 1::2].T.copy())),
                            torch.as_tensor(t), torch.as_tensor(code)), 1).numpy()
    refs = [ReferencePlant(p.case, p.stages) for p in plants]
    want = np.array([refs[v].vq(zi[0::2], zi[1::2], ti, k) for zi, ti, v, k in zip(z, t, plant, stage)])
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-9 * np.abs(want).max())
    one = PlantEquations(2, plants[1].w0, plants[1].wmax, [cols[3]], per_row=False)
    assert one.table is None and one.inputs(None) is cols[3]
    sel = code == 3
    alone = one.vq(torch.as_tensor(z[sel][:, 0::2].T.copy()), list(torch.as_tensor(z[sel][:, 1::2].T.copy())),
                   torch.as_tensor(t[sel]), None)
    np.testing.assert_allclose(torch.stack(alone, 1).numpy(), got[sel], rtol=1e-13, atol=1e-10)


def test_the_switch_map_keeps_theta_and_zeta_with_each_rows_inputs(plants):
    """Across a switch from each row's stage-0 column to its stage-1 column: theta and the reference's
    zeta = u - kp vq are continuous, and w jumps."""
    cols = [c for p in plants for c in p.equations.columns]
    eq = PlantEquations(2, plants[0].w0, plants[0].wmax, cols, per_row=True)
    z, _, plant, _, _ = _rows(plants, seed=1)
    ts = plants[0].switch_times[0]
    x = plants[0].to_state(torch.as_tensor(z))
    old, new = torch.as_tensor(plant * 2), torch.as_tensor(plant * 2 + 1)
    tt = torch.full((len(z),), ts, dtype=torch.float64)
    after = eq.jump(x, tt, old, new)
    refs = [ReferencePlant(p.case, p.stages) for p in plants]
    za = plants[0].to_z(after).numpy()
    for i, v in enumerate(plant):
        y_before = refs[v].from_z(z[i], ts, 0)
        y_after = refs[v].from_z(za[i], ts, 1)
        np.testing.assert_allclose(y_after, y_before, rtol=1e-10, atol=1e-9)
    assert np.abs(za[:, 1::2] - z[:, 1::2]).max() > 1e-3  # the inputs changed: w jumps


def test_bad_tables():
    c = stage_inputs(post_fault_system(seed_fault_case()).stages[1], 0.0, [0.03, 0.03], [2.0, 2.0])
    with pytest.raises(ValueError, match="at least one column"):
        PlantEquations(2, 100.0, [50.0, 50.0], [], per_row=True)
    with pytest.raises(ValueError, match="2 columns of inputs are gathered per row"):
        PlantEquations(2, 100.0, [50.0, 50.0], [c, c], per_row=False)
    with pytest.raises(ValueError, match="need each row's column"):
        PlantEquations(2, 100.0, [50.0, 50.0], [c, c], per_row=True).inputs(None)
