"""Physics and numerics: systems, the batched integrator, equilibria, initial regions, TLRoA, labels."""

from .integrate import Event, Solution, integrate
from .status import Status
from .system import ODESystem

__all__ = ["ODESystem", "Event", "Solution", "Status", "integrate"]
