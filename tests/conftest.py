"""Shared fixtures: one torch thread, the seed plant built once per session."""

import os

# One OpenMP thread per test process (and per process a test starts), before numpy's BLAS and torch
# read it: on the 2-core machine a fresh clone's `.ci/run` ran the suite in 12.9 minutes without
# it and in 7.5 with it (2026-12-25), two spinning threads per worker against each other.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest  # noqa: E402
import torch  # noqa: E402

# Figures are written to files only; the library leaves the backend to its caller.
os.environ.setdefault("MPLBACKEND", "Agg")

# The tests integrate small batches, where a second OpenMP thread gains nothing; on a shared
# machine two spinning threads against other processes made small-batch labelling ~50x slower.
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def seed_case():
    from solvers.plant.case import seed_case as make

    return make()


@pytest.fixture(scope="session")
def seed_system(seed_case):
    from solvers.plant.model import PlantSystem

    return PlantSystem(seed_case)


@pytest.fixture(scope="session")
def post_fault(seed_case):
    from solvers.faults.scenario import post_fault_system

    return post_fault_system(seed_case)
