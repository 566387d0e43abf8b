"""Figures the tests hold the project to, each with where it comes from (one home per figure)."""

#: The seed fault's CCT [s]: the reference model (``solve_ivp`` in (theta, zeta), no plant code)
#: bisects its edge to 738.2 ms (tests/solvers/faults/test_scenario.py checks the project against
#: it), and ``clearing_windows(fault_scenario(seed_fault_case()), 1.2, 0.01)`` brackets it as
#: (0.7382 stable, 0.7383 unstable) (benchmarks/bench_cct.py prints it).
SEED_CCT = 0.7382
