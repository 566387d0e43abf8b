"""Physics and numerics: systems, the batched integrator, equilibria, initial regions, TLRoA, labels."""

from .cases import CaseError, PlantCase, load_case, save_case, seed_case
from .ellipsoid import Ellipsoid, lyapunov_ellipsoid
from .integrate import Event, Solution, integrate
from .labels import LabelResult, label, label_details
from .plant import EquilibriumError, PlantSystem, Stage, plant_system
from .faults import (
    FaultOnSystem, FaultScenario, fault_on_system, fault_scenario, post_fault_system, seed_fault_case,
    with_partial_fault,
)
from .reverse_time import TLRoAResult, reverse_time_tlroa
from .status import Status
from .system import ODESystem

__all__ = [
    "ODESystem", "PlantSystem", "PlantCase", "Stage", "CaseError", "EquilibriumError",
    "seed_case", "load_case", "save_case", "plant_system", "post_fault_system",
    "Event", "Solution", "Status", "integrate",
    "Ellipsoid", "lyapunov_ellipsoid", "TLRoAResult", "reverse_time_tlroa",
    "LabelResult", "label", "label_details", "seed_system",
    "FaultOnSystem", "FaultScenario", "fault_on_system", "fault_scenario", "seed_fault_case", "with_partial_fault",
]


def seed_system() -> PlantSystem:
    """The seed case's steady plant (:func:`seed_case`) as a system."""
    return PlantSystem(seed_case())
