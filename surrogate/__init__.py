"""Learning and the geometry of a learned set: the ensemble classifier, thresholds, save/load."""

from .ensemble import MLPEnsemble, entropy, mutual_information, train_ensemble
from .estimator import NotFittedError, OutOfDomainWarning, StabilitySurrogate
from .threshold import ThresholdResult, conservative_threshold
