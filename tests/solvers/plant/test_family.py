"""A family of plants as one batched system: each row runs as its member would alone."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from solvers.faults.scenario import fault_scenario, post_fault_system, seed_fault_case
from solvers.ode.integrator import integrate
from solvers.plant.case import seed_case
from solvers.plant.family import PlantFamily
from solvers.plant.model import PlantSystem
from solvers.region.labels import label_details


def _variant(case, kp=None, ki=None, wt_id=None):
    conv = list(case.converters)
    conv = [replace(c, kp=c.kp if kp is None else kp, ki=c.ki if ki is None else ki) for c in conv]
    if wt_id is None:
        return case.with_(converters=tuple(conv))
    # id ramps back at a rate in proportion: the ramp ends when the others' does (the switch is shared)
    conv[0] = replace(conv[0], id=wt_id * conv[0].id)
    return case.with_(converters=tuple(conv), fault=replace(case.fault, ramp_rate=wt_id * case.fault.ramp_rate))


@pytest.fixture(scope="module")
def members():
    """Post-fault plants (two stages: the id ramp back, then constant inputs) with other PLL gains and another
    operating current (another equilibrium)."""
    c = seed_fault_case()
    cases = [c, _variant(c, kp=0.02, ki=1.0), _variant(c, kp=0.035, ki=2.5), _variant(c, wt_id=0.8)]
    return [post_fault_system(cc, theta_halfwidth=3 * np.pi) for cc in cases]


def _starts(members, seed=0):
    rng = np.random.default_rng(seed)
    z = np.stack([m.z0 for m in members]).repeat(3, axis=0)
    z[:, 0::2] += rng.normal(0.0, 0.6, (len(z), 2))
    z[:, 1::2] = rng.normal(0.0, 4.0, (len(z), 2))
    return z, np.arange(len(members)).repeat(3)


@pytest.mark.parametrize("gathered", [False, True])
def test_rows_take_their_members_trajectories(members, gathered):
    """Against each member integrated alone: the same states through the switch at the ramp's end, the same steps,
    with the low-rank form of the coefficients and with each row's block gathered."""
    fam = PlantFamily(members, low_rank=not gathered)
    assert all((pr["alpha"] is None) == gathered for pr in fam.engine_rhs.products)
    z, v = _starts(members)
    te = np.linspace(0.0, 2.0, 9)
    sol = integrate(fam, fam.points(torch.as_tensor(z), torch.as_tensor(v)), 0.0, 2.0, rtol=1e-8, atol=1e-8,
                    t_eval=te)
    for i, (zi, vi) in enumerate(zip(z, v)):
        alone = integrate(members[vi], torch.as_tensor(zi[None]), 0.0, 2.0, rtol=1e-8, atol=1e-8, t_eval=te)
        assert torch.allclose(sol.z_eval[i, :, :-1], alone.z_eval[0], rtol=0, atol=1e-10), i
        assert int(sol.n_steps[i]) == int(alone.n_steps[0])
        assert torch.all(sol.z_eval[i, :, -1] == vi)


def test_labels_are_the_members_labels(members):
    fam = PlantFamily(members)
    ells = [fault_scenario(m.case).ellipsoid for m in members]
    z, v = _starts(members, seed=1)
    got = label_details(fam, fam.points(torch.as_tensor(z), torch.as_tensor(v)), kind="roa",
                        ellipsoid=fam.ellipsoid(ells), rtol=1e-8, atol=1e-8)
    for k, m in enumerate(members):
        own = label_details(m, z[v == k], kind="roa", ellipsoid=ells[k], rtol=1e-8, atol=1e-8)
        np.testing.assert_array_equal(got.labels[v == k], own.labels)
        np.testing.assert_array_equal(got.status[v == k], own.status)
        np.testing.assert_allclose(got.time_to_region[v == k], own.time_to_region, rtol=0, atol=1e-6)


def test_switch_maps_per_member(members):
    """zeta, its inverse and vq with each row's own inputs, as each member computes them; the family holds its
    members' inputs (every member's stages, member by member) and is none of them."""
    fam = PlantFamily(members)
    assert not isinstance(fam, PlantSystem)
    assert fam.equations.columns == tuple(c for m in members for c in m.equations.columns)
    z, v = _starts(members, seed=2)
    pts = fam.points(torch.as_tensor(z), torch.as_tensor(v))
    zeta = fam.zeta(pts, t=0.0, stage=0)
    back = fam.z_from_zeta(pts[:, 0:-1:2], zeta, t=0.0, stage=0, member=torch.as_tensor(v))
    for k, m in enumerate(members):
        sel = v == k
        own = m.zeta(z[sel], t=0.0, stage=0)
        assert torch.allclose(zeta[torch.as_tensor(sel)], own, rtol=0, atol=1e-12)
    assert torch.allclose(back, pts, rtol=0, atol=1e-9)
    vq = fam.vq(pts, t=0.1, stage=0)
    for k, m in enumerate(members):
        sel = torch.as_tensor(v == k)
        assert torch.allclose(vq[sel], m.vq(z[v == k], t=0.1, stage=0), rtol=1e-13, atol=1e-9)


def test_bad_members_and_points(members):
    with pytest.raises(ValueError, match="at least one member"):
        PlantFamily([])
    with pytest.raises(TypeError, match="member 1: a family's members are PlantSystems"):
        PlantFamily([members[0], "plant"])
    with pytest.raises(TypeError, match="member 0: a family's members are PlantSystems, got PlantFamily"):
        PlantFamily([PlantFamily(members)])
    with pytest.raises(TypeError, match="low_rank must be True or False, got 'no'"):
        PlantFamily(members, low_rank="no")
    pre = PlantSystem(seed_case())
    with pytest.raises(ValueError, match="member 1 switches at"):
        PlantFamily([members[0], pre])
    c = seed_case()
    other = c.with_(converters=(replace(c.converters[0], wmax=20.0), c.converters[1]))
    with pytest.raises(ValueError, match="member 1 has wmax"):
        PlantFamily([pre, PlantSystem(other)])
    fam = PlantFamily(members)
    z = fam.points(torch.as_tensor(members[0].z0[None]), 0)
    z[0, -1] = 4
    with pytest.raises(ValueError, match=r"z\[0\]: member 4 is not an index 0..3"):
        fam.check_z(z)
    z[0, -1] = 0.5
    with pytest.raises(ValueError, match="member 0.5 is not an index"):
        fam.check_z(z)
    with pytest.raises(ValueError, match="EllipsoidFamily"):
        fam.label_events(fault_scenario(members[0].case).ellipsoid, 10.0)
    ok = fam.points(torch.as_tensor(members[0].z0[None]), 0)
    with pytest.raises(ValueError, match=r"stage must lie in 0..1, got 2"):  # would read member 1's stage 0
        fam.vq(ok, stage=2)
    with pytest.raises(ValueError, match=r"member must lie in 0..3"):
        fam.z_from_zeta(ok[:, 0:-1:2], torch.zeros(1, 2), member=7)
    with pytest.raises(ValueError, match="no single equilibrium or Jacobian; its initial region is PlantFamily.ellipsoid"):
        label_details(fam, ok, kind="roa")


def test_a_family_of_multi_string_plants():
    """Four converters on a network description (d = 8): other gains and currents, each row as its member alone."""
    from pathlib import Path

    from solvers import resolve_case

    c = resolve_case(str(Path(__file__).resolve().parents[3] / "cases" / "three_strings.toml"))
    other = c.with_(converters=tuple(replace(x, kp=1.5 * x.kp, id=0.8 * x.id) for x in c.converters))
    members = [PlantSystem(c), PlantSystem(other)]
    fam = PlantFamily(members)
    rng = np.random.default_rng(4)
    z = np.stack([m.z0 for m in members])
    z[:, 1::2] = rng.normal(0.0, 3.0, (2, 4))
    te = np.linspace(0.0, 2.0, 5)
    sol = integrate(fam, fam.points(torch.as_tensor(z), torch.arange(2)), 0.0, 2.0, rtol=1e-8, atol=1e-8, t_eval=te)
    for k, m in enumerate(members):
        alone = integrate(m, torch.as_tensor(z[k:k + 1]), 0.0, 2.0, rtol=1e-8, atol=1e-8, t_eval=te)
        assert torch.allclose(sol.z_eval[k, :, :-1], alone.z_eval[0], rtol=0, atol=1e-10)
        assert int(sol.n_steps[k]) == int(alone.n_steps[0])
