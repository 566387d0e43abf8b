"""solvers.ode.system: the one rule that wraps periodic coordinates."""

import math
import re
from pathlib import Path

import numpy as np
import torch

from solvers.ode.system import period_shift

ROOT = Path(__file__).resolve().parents[3]


def test_period_shift_takes_whole_periods_to_the_nearest_copy():
    per = torch.tensor([2 * math.pi, 0.0, 3.0], dtype=torch.float64)
    rng = np.random.default_rng(0)
    k = torch.as_tensor(rng.integers(-4, 5, (200, 3)), dtype=torch.float64)
    f = torch.as_tensor(rng.uniform(-0.49, 0.49, (200, 3)))
    d = (k + f) * per + torch.tensor([0.0, 1.0, 0.0]) * torch.as_tensor(rng.normal(0, 50, (200, 1)))
    shift = period_shift(d, per)
    torch.testing.assert_close(shift[:, [0, 2]], k[:, [0, 2]] * per[[0, 2]], rtol=0, atol=1e-12)
    assert (shift[:, 1] == 0).all()  # not periodic: never moved
    wrapped = d - shift
    assert (wrapped[:, [0, 2]].abs() <= 0.5 * per[[0, 2]]).all()
    # one coordinate's period on rows, as the events' rows forms pass it
    torch.testing.assert_close(period_shift(d[:, 2], per[2]), shift[:, 2], rtol=0, atol=0)
    torch.testing.assert_close(period_shift(d[:, 0], 2 * math.pi), shift[:, 0], rtol=0, atol=0)


def test_periodic_coordinates_are_wrapped_in_one_place():
    """Every wrap of a periodic coordinate in solvers goes through period_shift: a second copy of the
    rule, a quotient rounded to whole periods, anywhere else in the library fails here."""
    quotient = re.compile(r"(torch|np)\.round\(.*[^/]/[^/]")
    found = [f"{path.relative_to(ROOT)}:{i}" for path in sorted((ROOT / "solvers").rglob("*.py"))
             for i, line in enumerate(path.read_text().splitlines(), 1) if quotient.search(line)]
    assert len(found) == 1 and found[0].startswith("solvers/ode/system.py:"), found
