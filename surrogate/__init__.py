"""Learning and the geometry of a learned set: the ensemble classifier, thresholds, save/load.

Imports nothing from ``solvers`` or ``sampling`` (docs/architecture.md): findings that need a
simulation take a labelling callable ``label_fn(z) -> bool array``.
"""

from .basin_model import BasinSurrogate
from .basin_slices import BasinSlice, basin_slice
from .ensemble import MLPEnsemble, entropy, mutual_information, train_ensemble
from .estimator import NotFittedError, OutOfDomainWarning, StabilitySurrogate
from .threshold import ThresholdResult, clopper_pearson_upper, conservative_threshold
from .islands import Component, SliceReport, find_islands, find_islands_2d, find_islands_through
from .model_file import ModelFile, read_model_file
from .slices import SliceGrid, hyperplane_basis, plane_grid, plane_grid_2d, slice_grid

_PLOTS = ("plot_slice", "plot_plane_cut_3d", "plot_slice_proba")

__all__ = [
    "MLPEnsemble", "entropy", "mutual_information", "train_ensemble",
    "NotFittedError", "OutOfDomainWarning", "StabilitySurrogate", "ThresholdResult", "conservative_threshold",
    "clopper_pearson_upper", "Component", "SliceReport", "find_islands", "find_islands_2d", "find_islands_through",
    "ModelFile", "read_model_file", "SliceGrid", "hyperplane_basis", "plane_grid", "plane_grid_2d", "slice_grid",
    "BasinSurrogate", "BasinSlice", "basin_slice", *_PLOTS,
]


def __getattr__(name):  # the plot functions load matplotlib only when first used
    if name in _PLOTS:
        from . import plots

        return getattr(plots, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
