"""Physics and numerics: systems, the batched integrator, equilibria, initial regions, TLRoA, labels."""

from .cases import CaseError, PlantCase, load_case, resolve_case, save_case, seed_case
from .ellipsoid import Ellipsoid, lyapunov_ellipsoid
from .integrate import Event, Solution, integrate
from .labels import LabelResult, Labeller, label, label_details, labeller
from .plant import EquilibriumError, PlantSystem, Stage
from .faults import (
    FaultOnSystem, FaultScenario, fault_on_system, fault_scenario, post_fault_system, seed_fault_case,
    with_partial_fault,
)
from .reverse_time import TLRoAResult, reverse_time_tlroa
from .clearing import ClearingResult, clearing_windows
from .status import Status
from .system import Box, ODESystem

__all__ = [
    "ODESystem", "Box", "PlantSystem", "PlantCase", "Stage", "CaseError", "EquilibriumError",
    "seed_case", "load_case", "resolve_case", "save_case", "post_fault_system",
    "Event", "Solution", "Status", "integrate",
    "Ellipsoid", "lyapunov_ellipsoid", "TLRoAResult", "reverse_time_tlroa",
    "LabelResult", "Labeller", "label", "label_details", "labeller", "seed_system",
    "FaultOnSystem", "FaultScenario", "fault_on_system", "fault_scenario", "seed_fault_case", "with_partial_fault",
    "ClearingResult", "clearing_windows",
]


def seed_system() -> PlantSystem:
    """The seed case's steady plant (:func:`seed_case`) as a system."""
    return PlantSystem(seed_case())
