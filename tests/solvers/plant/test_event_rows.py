"""Events written on rows (solvers.ode.events.Event ``rows``): the derived condition, bad forms
refused, and the label events' rows forms against their batch conditions (solvers.region.labels,
solvers.plant.model), with the quadratic form on rows against Ellipsoid.value."""

import math

import numpy as np
import pytest
import torch

from solvers import lyapunov_ellipsoid
from solvers.region.ellipsoid import quadratic_rows
from solvers.ode.events import Event
from solvers.region.labels import region_event

from test_fused import SYSTEMS  # noqa: E402  (tests/solvers/plant is on the path)

F64 = torch.float64


def _above(t, z, stage, level):
    return z[0] + z[1] > level


def test_rows_form_gives_the_condition():
    ev = Event("sum above", rows=(_above, (torch.tensor(0.5, dtype=F64),)))
    z = torch.tensor([[0.1, 0.2], [0.4, 0.3], [1.0, -0.6]], dtype=F64)
    got = ev.condition(torch.zeros(3, dtype=F64), z, torch.zeros(3, dtype=torch.long))
    assert got.tolist() == [False, True, False]


@pytest.mark.parametrize("rows", [_above, (_above,), (_above, [1.0]), ("f", ()), (_above, (), ())],
                         ids=["bare function", "no arguments", "list of arguments", "not callable", "three parts"])
def test_bad_rows_form_is_refused(rows):
    with pytest.raises(ValueError, match="'e': rows must be a pair"):
        Event("e", rows=rows)


def test_event_needs_a_condition():
    with pytest.raises(ValueError, match="'e' needs a condition"):
        Event("e")
    with pytest.raises(ValueError, match="'e' needs a condition"):
        Event("e", condition="not a function")


def _points(system, ell, n, seed):
    """Uniform points, points near the equilibrium and near its copies shifted by 2 pi m (pole slips)."""
    rng = np.random.default_rng(seed)
    z0 = system.z0
    spread = np.sqrt(ell.level * np.diag(np.linalg.inv(ell.P)))
    scale = np.where(np.arange(n) % 2 == 0, 0.3, 1.5).reshape(n, 1)  # mostly inside, mostly outside
    near = z0 + rng.uniform(-1.0, 1.0, size=(n, system.dim)) * spread * scale
    shift = np.zeros((n, system.dim))
    shift[:, 0::2] = 2 * math.pi * rng.integers(-2, 3, size=(n, system.n))
    wide = rng.uniform(system.lower, system.upper, size=(n, system.dim))
    return torch.as_tensor(np.concatenate([wide, near, near + shift]), dtype=F64)


@pytest.mark.parametrize("name", ["seed", "three-port", "seed post-fault (ramp stages)"])
def test_label_events_rows_agree_with_batch_conditions(name):
    system = SYSTEMS[name]
    ell = lyapunov_ellipsoid(system)
    z = _points(system, ell, 400, seed=3)
    B = z.shape[0]
    t = torch.as_tensor(np.random.default_rng(4).uniform(0.0, 2.25, size=B), dtype=F64)
    stage = torch.as_tensor(np.random.default_rng(5).integers(0, system.n_stages, size=B))
    events = (region_event(system, ell), *system.label_events(ell, 2.25))
    for e in events:
        fn, args = e.rows
        want = e.condition(t, z, stage)
        got = fn(t, list(z.t().contiguous().unbind(0)), stage, *args)
        assert torch.equal(got, want), e.name
    fired = [int(e.condition(t, z, stage).sum()) for e in events]
    assert min(fired) > 10 and max(fired) < B, fired  # each event both holds and fails on these points


def test_quadratic_rows_is_the_ellipsoid_value():
    system = SYSTEMS["three-port"]
    ell = lyapunov_ellipsoid(system)
    z = _points(system, ell, 300, seed=8)
    P, center, _ = ell.tensors()
    got = quadratic_rows([zi - center[i] for i, zi in enumerate(z.t().unbind(0))], P)
    want = ell.value(z)
    torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-12 * float(want.abs().max()))
