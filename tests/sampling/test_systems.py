"""sampling.systems: the system of a case a command trains, with the plant's engine passed through."""

import pytest

from sampling.systems import system_for_case
from solvers import seed_fault_case


@pytest.mark.parametrize("which", ["pre-fault", "post-fault"])
def test_system_for_case_passes_the_engine(which, monkeypatch):
    monkeypatch.delenv("WPP_ROA_RHS", raising=False)
    system, ell = system_for_case(seed_fault_case(), which, engine="elementwise")
    assert system.engine == "elementwise" and system._engine() == system.rhs_elementwise
    default, _ = system_for_case(seed_fault_case(), which)
    assert default.engine is None and default.fingerprint == system.fingerprint
    assert ell.level == seed_fault_case().level


def test_system_for_case_refuses_an_unknown_engine():
    with pytest.raises(ValueError, match=r"engine must be one of \('fused', 'elementwise', 'compiled'\)"):
        system_for_case(seed_fault_case(), engine="gpu")
