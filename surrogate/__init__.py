"""Learning and the geometry of a learned set: the ensemble classifier, thresholds, save/load."""

from .ensemble import MLPEnsemble, entropy, mutual_information, train_ensemble
from .estimator import NotFittedError, OutOfDomainWarning, StabilitySurrogate
from .threshold import ThresholdResult, conservative_threshold
from .islands import Component, SliceReport, find_islands, find_islands_2d
from .slices import SliceGrid, hyperplane_basis, plane_grid_2d, slice_grid

_PLOTS = ("plot_slice", "plot_plane_cut_3d", "plot_slice_proba")


def __getattr__(name):  # the plot functions load matplotlib only when first used
    if name in _PLOTS:
        from . import plots

        return getattr(plots, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
