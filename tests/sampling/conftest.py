"""The unit-disc system shared by the learner and checkpoint tests: ``z' = -z (1 - |z|^2)``."""

import pytest

from solvers import ODESystem
from surrogate import StabilitySurrogate


def radial(t, x):
    r2 = (x * x).sum(1, keepdim=True)
    return -x * (1 - r2)


@pytest.fixture(scope="module")
def system():
    return ODESystem(radial, 2, [0, 0], [-1.5, -1.5], [1.5, 1.5], name="unit-disc")


@pytest.fixture(scope="module")
def template(system):
    return StabilitySurrogate(system, hidden=(16, 16), n_members=3, epochs=30, seed=0)
