"""The active-learning loop that joins solvers and surrogate: designs, pools, acquisition, rounds."""

from .acquisition import acquisition_scores, select_diverse
from .checkpoint import RoundStore
from .evaluation import TestSet, band_test_set, error_rates, evaluate, uniform_test_set
from .learner import ActiveLearner
from .state import History, LearnerState
from .pools import bisect_boundary, near_boundary, sobol_points, uniform_points
from .seeding import SurfaceSeeds
from .executors import ExecutorSpec, open_executor, parse_executor
from .store import LabelStore, StoredLabels, StoreError

__all__ = [
    "ActiveLearner", "History", "LearnerState", "RoundStore", "SurfaceSeeds",
    "acquisition_scores", "select_diverse", "sobol_points", "uniform_points", "near_boundary",
    "bisect_boundary", "TestSet", "uniform_test_set", "band_test_set", "error_rates", "evaluate",
    "ExecutorSpec", "open_executor", "parse_executor", "LabelStore", "StoredLabels", "StoreError",
]
