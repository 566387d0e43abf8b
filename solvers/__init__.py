"""Physics and numerics: systems, the batched integrator, equilibria, initial regions, TLRoA, labels."""

from .case_files import case_from_dict, load_case, load_network_case, resolve_case
from .plant.case import CaseError, PlantCase, save_case, seed_case
from .region.ellipsoid import Ellipsoid, lyapunov_ellipsoid
from .ode.events import Event
from .ode.integrator import Solution, integrate
from .region.labels import LabelResult, Labeller, label, label_details, labeller
from .plant.model import EquilibriumError, PlantSystem, Stage
from .faults.scenario import (
    SYSTEMS, FaultOnSystem, FaultScenario, fault_on_system, fault_scenario, post_fault_system, seed_fault_case,
    system_from_recipe, with_partial_fault,
)
from .region.reverse_time import TLRoAResult, reverse_time_tlroa
from .region.attractors import Attractor, AttractorLabels, attractor_labels
from .region.basins import BasinStability, BasinStudy, basin_stability, basin_stability_study
from .region.problems import BasinProblem, load_problem
from .faults.clearing import ClearingResult, clearing_windows
from .faults.batch import clearing_windows_many
from .faults.ride_through import RideThroughProfile, RideThroughResult, ride_through
from .plant.family import PlantFamily
from .studies import Study, StudyTable, load_study, study
from .ode.status import Status
from .ode.system import Box, ODESystem

__all__ = [
    "ODESystem", "Box", "PlantSystem", "PlantCase", "Stage", "CaseError", "EquilibriumError",
    "seed_case", "load_case", "load_network_case", "case_from_dict", "resolve_case", "save_case", "post_fault_system",
    "Event", "Solution", "Status", "integrate",
    "Ellipsoid", "lyapunov_ellipsoid", "TLRoAResult", "reverse_time_tlroa",
    "LabelResult", "Labeller", "label", "label_details", "labeller", "seed_system",
    "Attractor", "AttractorLabels", "attractor_labels", "BasinStability", "BasinStudy", "basin_stability",
    "basin_stability_study", "BasinProblem", "load_problem",
    "FaultOnSystem", "FaultScenario", "fault_on_system", "fault_scenario", "seed_fault_case", "with_partial_fault",
    "SYSTEMS", "system_from_recipe",
    "ClearingResult", "clearing_windows", "clearing_windows_many", "PlantFamily",
    "Study", "StudyTable", "load_study", "study", "RideThroughProfile", "RideThroughResult", "ride_through",
]


def seed_system() -> PlantSystem:
    """The seed case's steady plant (:func:`seed_case`) as a system."""
    return PlantSystem(seed_case())
