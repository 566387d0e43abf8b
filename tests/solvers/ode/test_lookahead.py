"""The look ahead in parts (solvers/ode/lookahead.py): stopped anywhere and resumed, it is the one-call map."""

import numpy as np
import pytest
import torch

import solvers
from solvers.faults.scenario import post_fault_system
from solvers.ode.lookahead import LookAheadState
from solvers.plant.case import seed_case


@pytest.fixture(scope="module")
def post():
    return post_fault_system(seed_case())


def _points(system, n, seed):
    z0 = torch.as_tensor(system.z0)
    return z0 + torch.as_tensor(np.random.default_rng(seed).uniform(-1, 1, (n, 4))) * torch.tensor([1.0, 5.0, 1.0, 5.0])


@pytest.mark.parametrize("duration, steps, total", [(0.3, 20, 20), (0.8, 8, 8), (0.5, 10, 10), (0.6, 3, 3)])
def test_stopped_at_any_step_and_resumed_it_is_one_call_bit_for_bit(post, duration, steps, total):
    """Through the post-fault plant's ramp, across its switch at 0.5 s (inside the look ahead, at its end, or
    with one step after it), every stop gives the state one call gives, to the last bit."""
    z = _points(post, 30, 1)
    want = post.lookahead_state(z, duration, steps)
    assert post.lookahead_total_steps(duration, steps) == total
    for k in range(total + 1):
        mid = post.lookahead_advance(post.lookahead_begin(z), duration, steps, k)
        assert mid.step == k
        end = post.lookahead_advance(mid, duration, steps, total)
        assert torch.equal(end.x, want), k
    # and in many parts
    s = post.lookahead_begin(z)
    for k in range(1, total + 1):
        s = post.lookahead_advance(s, duration, steps, k)
    assert torch.equal(s.x, want)


def test_rows_dropped_between_the_parts_go_on_as_in_one_call():
    system = solvers.ODESystem(lambda t, x: torch.stack([x[:, 1], -torch.sin(x[:, 0]) - 0.3 * x[:, 1]], 1), 2,
                               [0.0, 0.0], [-3.0, -3.0], [3.0, 3.0])
    z = torch.as_tensor(np.random.default_rng(2).uniform(-3, 3, (50, 2)))
    want = system.lookahead_state(z, 0.4, 20)
    keep = torch.as_tensor(np.random.default_rng(3).random(50) < 0.4)
    mid = system.lookahead_advance(system.lookahead_begin(z), 0.4, 20, 7).take(keep)
    got = system.lookahead_advance(mid, 0.4, 20, 20)
    assert torch.equal(got.x, want[keep])
    parts = LookAheadState.cat([mid.take(slice(0, 5)), mid.take(slice(5, None))])
    assert torch.equal(system.lookahead_advance(parts, 0.4, 20, 20).x, want[keep])


def test_a_step_out_of_reach_or_parts_at_two_steps_are_refused(post):
    z = _points(post, 4, 3)
    mid = post.lookahead_advance(post.lookahead_begin(z), 0.3, 20, 6)
    for bad in (5, 21, True, 6.0):
        with pytest.raises(ValueError, match="to_step must be an integer from the state's 6 to the look ahead's 20"):
            post.lookahead_advance(mid, 0.3, 20, bad)
    with pytest.raises(ValueError, match="at one step"):
        LookAheadState.cat([mid, post.lookahead_begin(z)])
