"""StabilitySurrogate(lookahead=...): the networks read the system's state a short flow after each point."""

import copy

import numpy as np
import pytest
import torch

import solvers
from solvers import PlantSystem, integrate, seed_case
from surrogate import StabilitySurrogate


@pytest.fixture(scope="module")
def plant():
    return PlantSystem(seed_case())


@pytest.fixture(scope="module")
def data(plant):
    z = plant.lower + (plant.upper - plant.lower) * np.random.default_rng(0).random((600, 4))
    return z, solvers.label(plant, z, 2.25)


@pytest.fixture(scope="module")
def model(plant, data):
    return StabilitySurrogate(plant, lookahead=0.3, hidden=(16, 16), n_members=2, epochs=5,
                              out_of_domain="ignore").fit(*data)


def test_the_lookahead_state_is_rk4_on_the_integration_state(plant):
    z = torch.as_tensor(plant.lower + (plant.upper - plant.lower) * np.random.default_rng(1).random((50, 4)))
    x = plant.lookahead_state(z, 0.3, 20)
    ref = integrate(plant, z, 0.0, 0.3, method="rk4", dt=0.015, escape=False)
    torch.testing.assert_close(plant.to_z(x), ref.z, rtol=0, atol=1e-10)
    tight = integrate(plant, z, 0.0, 0.3, rtol=1e-10, atol=1e-10, escape=False)  # near the flow itself:
    err = (plant.to_z(x) - tight.z).abs().numpy() / (plant.upper - plant.lower)  # within 1 % of the box
    assert err.max() < 0.01


def test_the_networks_read_the_scaled_state_after_the_lookahead(model, plant):
    z = torch.as_tensor(plant.lower + (plant.upper - plant.lower) * np.random.default_rng(2).random((20, 4)))
    x = plant.lookahead_state(z, 0.3, 20)
    st = torch.zeros(2, dtype=torch.long)
    box = plant.to_state(torch.as_tensor(np.stack([plant.lower, plant.upper])), torch.zeros(2), st)
    want = (x - (box[0] + box[1]) / 2) * 2 / (box[1] - box[0])
    torch.testing.assert_close(torch.as_tensor(model.network_inputs(z)).double(), want, rtol=1e-6, atol=1e-6)
    assert model.lookahead_ == (0.3, 20)


def test_the_look_ahead_is_taken_in_rows_the_system_chooses_with_the_same_states(plant):
    """surrogate.domain.look_ahead calls the system on at most its ``lookahead_rows`` rows at a time (the
    working set then stays in cache); each row's state is the one of a single call on all rows."""
    from surrogate.domain import look_ahead

    class Counted(PlantSystem):
        lookahead_rows = 64
        sizes: list = []

        def lookahead_advance(self, state, duration, steps, to_step):
            self.sizes.append(len(state.x))
            return super().lookahead_advance(state, duration, steps, to_step)

    counted = Counted(seed_case())
    z = torch.as_tensor(plant.lower + (plant.upper - plant.lower) * np.random.default_rng(4).random((300, 4)))
    got = look_ahead(counted, z, (0.3, 20), chunk=16384)
    assert counted.sizes == [64, 64, 64, 64, 44]
    torch.testing.assert_close(got, plant.lookahead_state(z, 0.3, 20), rtol=1e-12, atol=1e-12)
    assert [PlantSystem(seed_case()).lookahead_rows, solvers.ODESystem(lambda t, x: -x, 12, [0.0] * 12, [-1.0] * 12,
                                                                     [1.0] * 12).lookahead_rows] == [16384, 2048]


def test_a_flow_that_overflows_reads_as_far_away_not_nan(model, plant):
    z = torch.as_tensor(np.array([plant.z0, plant.z0]))
    z[1, 1] = 1e308  # not a state: the flow overflows
    x = model.network_inputs(z, out_of_domain="ignore")
    assert np.isfinite(x).all()
    assert np.all(np.isfinite(model.stable_proba(z.numpy(), out_of_domain="ignore")))


def test_lookahead_survives_save_and_load_with_its_system(model, plant, data, tmp_path):
    path = model.save(tmp_path / "m.pt")
    back = StabilitySurrogate.load(path, system=plant, out_of_domain="ignore")
    assert back.lookahead_ == (0.3, 20)
    np.testing.assert_array_equal(back.stable_proba(data[0][:100]), model.stable_proba(data[0][:100]))
    assert "0.3 s look ahead (20 RK4 steps)" in back.metadata_["architecture"]["input_scaling"]
    bare = StabilitySurrogate.load(path)  # the metadata read without the system; queries need it
    with pytest.raises(ValueError, match=r"reads the state after 0\.3 s of its system's flow .*system=\.\.\."):
        bare.stable_proba(data[0][:3])


def test_a_warm_start_with_another_lookahead_is_refused(model, data):
    warm = copy.deepcopy(model)
    warm.set_params(lookahead=0.2, epochs=1)
    with pytest.raises(ValueError, match=r"warm_start needs the fitted lookahead \(0\.3, 20\).*\(0\.2, 20\)"):
        warm.fit(*data, warm_start=True)


def test_the_lookahead_separates_the_seed_boundary_at_least_as_well(plant, data):
    z = plant.lower + (plant.upper - plant.lower) * np.random.default_rng(3).random((1500, 4))
    y = solvers.label(plant, z, 2.25)
    zt = plant.lower + (plant.upper - plant.lower) * np.random.default_rng(4).random((1500, 4))
    yt = solvers.label(plant, zt, 2.25)
    fit = dict(hidden=(16, 16), n_members=2, epochs=30, out_of_domain="ignore")
    look = StabilitySurrogate(plant, lookahead=0.3, **fit).fit(z, y)
    plain = StabilitySurrogate(plant, **fit).fit(z, y)  # the same networks and labels on the points themselves
    acc_look, acc_plain = (look.predict(zt) == yt).mean(), (plain.predict(zt) == yt).mean()
    assert acc_look > 0.99 and acc_look >= acc_plain + 0.02  # measured: 0.997 against 0.955-0.959


@pytest.mark.parametrize("params, message", [
    ({"lookahead": 0.0}, r"lookahead must be a duration \[s\] > 0 or None, got 0\.0"),
    ({"lookahead": "0.3"}, r"lookahead must be a duration \[s\] > 0 or None, got '0\.3'"),
    ({"lookahead": 0.3, "lookahead_steps": 0}, r"lookahead_steps must be a positive integer, got 0"),
    ({"lookahead": 0.3, "lookahead_steps": 2.5}, r"lookahead_steps must be a positive integer, got 2\.5"),
    ({"lookahead": 0.3, "periodic": {0: 6.283185307179586}}, r"lookahead .* does not take periodic coordinates"),
])
def test_bad_lookahead_is_refused_by_name(params, message, plant, data):
    with pytest.raises(ValueError, match=message):
        StabilitySurrogate(plant, epochs=1, **params).fit(*data)


def test_a_lookahead_without_a_system_is_refused(plant, data):
    with pytest.raises(ValueError, match=r"lookahead needs the system whose flow it follows"):
        StabilitySurrogate(lower=plant.lower, upper=plant.upper, lookahead=0.3, epochs=1).fit(*data)


def test_a_staged_system_reads_its_points_through_its_switch(tmp_path):
    """The post-fault plant (the ramp, then the constant stage at 0.5 s): a look ahead past the switch is
    the model's input, saved and loaded with the plant."""
    post = solvers.fault_scenario(solvers.seed_fault_case()).post_fault
    assert post.n_stages == 2 and post.switch_times == (0.5,)
    z = post.lower + (post.upper - post.lower) * np.random.default_rng(1).random((300, 4))
    y = solvers.label(post, z, kind="roa")
    m = StabilitySurrogate(post, kind="roa", lookahead=0.8, hidden=(8,), n_members=2, epochs=3,
                           out_of_domain="ignore").fit(z, y)
    assert m.lookahead_ == (0.8, m.lookahead_steps) and np.isfinite(m.stable_proba(z)).all()
    m.save(tmp_path / "m.pt")
    back = StabilitySurrogate.load(tmp_path / "m.pt", system=post)
    np.testing.assert_array_equal(back.stable_proba(z), m.stable_proba(z))
