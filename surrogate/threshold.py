"""Conservative decision threshold: call a point stable only where the surrogate is sure enough.

Calling an unstable operating point stable (a *false stable*) is the costly error in a
region-of-attraction study; calling a stable point unstable (a *false unstable*) only shrinks the
certified region.  :func:`conservative_threshold` picks, on held-out labelled points, the smallest
probability cut that keeps the false-stable rate at or below a target, which keeps as much of the
stable region as that target allows.

A point is called stable when ``p >= threshold``.

By default the rate is controlled on the validation points only: on fresh points it fluctuates
around the validation value (binomially, with ``n_unstable`` trials).  With ``confidence`` the
cut is the Neyman-Pearson umbrella order statistic (Tong, Feng & Li, Sci. Adv. 2018): the
false-stable rate on fresh points from the same distribution is at most the target with at least
that probability over the draw of the validation points.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import asdict, dataclass

import numpy as np
import torch

__all__ = ["ThresholdResult", "conservative_threshold", "as_labels", "clopper_pearson_upper", "NONE_STABLE",
           "check_threshold"]

#: The threshold that calls no point stable: the float just above 1 (every P(stable) is at most 1).
#: :func:`conservative_threshold` returns it where no cut in [0, 1] meets the target, and a saved
#: model with it loads (nothing is then called stable).
NONE_STABLE = float(np.nextafter(1.0, 2.0))


def check_threshold(threshold, name: str = "threshold") -> float:
    """``threshold`` as a float in [0, 1] or :data:`NONE_STABLE`; a ``ValueError`` naming it otherwise."""
    if isinstance(threshold, bool) or not isinstance(threshold, numbers.Real) or not math.isfinite(float(threshold)) \
            or not 0.0 <= float(threshold) <= NONE_STABLE:
        raise ValueError(f"{name} must be a probability cut in [0, 1] (or NONE_STABLE, just above 1: nothing "
                         f"stable), got {threshold!r}")
    return float(threshold)


@dataclass(frozen=True)
class ThresholdResult:
    """A chosen threshold and both error kinds it makes on the validation points.

    Attributes
    ----------
    threshold : float
        Probability cut; a point is called stable when ``p >= threshold``.
    max_false_stable : float
        The target the threshold was chosen for.
    false_stable_rate : float
        Unstable points called stable / unstable points.
    false_unstable_rate : float
        Stable points called unstable / stable points (NaN when there are no stable points).
    n_stable, n_unstable : int
        Validation points of each label.
    n_false_stable, n_false_unstable : int
        Counts of each error kind.
    confidence : float or None
        The confidence the target holds with on fresh points (None: on the validation points).
    """

    threshold: float
    max_false_stable: float
    false_stable_rate: float
    false_unstable_rate: float
    n_stable: int
    n_unstable: int
    n_false_stable: int
    n_false_unstable: int
    confidence: float | None = None

    @property
    def counts(self) -> dict[str, int]:
        """The four counts by name."""
        return {
            "n_stable": self.n_stable,
            "n_unstable": self.n_unstable,
            "n_false_stable": self.n_false_stable,
            "n_false_unstable": self.n_false_unstable,
        }

    def to_dict(self) -> dict:
        """JSON-able dict of all fields (NaN kept as ``float('nan')``)."""
        return asdict(self)


def as_labels(y, n: int | None = None, name: str = "y") -> np.ndarray:
    """Validate binary labels (bool, or numbers equal to 0 or 1); return a bool array ``(n,)``.

    Parameters
    ----------
    y : array_like or torch.Tensor, shape (n,)
        Labels, True / 1 = stable, False / 0 = unstable.
    n : int, optional
        Required length.
    name : str
        Name used in error messages.
    """
    if isinstance(y, torch.Tensor):
        y = y.detach().cpu().numpy()
    a = np.asarray(y)
    if a.ndim == 2 and a.shape[1] == 1:
        a = a[:, 0]
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional (n,), got shape {a.shape}")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} has {a.shape[0]} entries but there are {n} points")
    if a.dtype == bool:
        return a
    if not (np.issubdtype(a.dtype, np.number)):
        raise ValueError(f"{name} must be bool or 0/1 numbers, got dtype {a.dtype}")
    bad = ~((a == 0) | (a == 1))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{name}[{i}] = {a[i].item()!r}: labels must be 0/1 or bool (1 = stable)")
    return a == 1


def conservative_threshold(p, y, max_false_stable: float = 0.01, floor: float = 0.5, groups=None,
                           confidence: float | None = None) -> ThresholdResult:
    """Smallest threshold, but never below ``floor``, whose false-stable rate is at most the target.

    With ``k = floor(max_false_stable * n_unstable)`` false stables allowed (with ``confidence``:
    the largest ``k`` with ``P(Binomial(n_unstable, max_false_stable) <= k) <= 1 - confidence``,
    so that a cut whose true rate exceeds the target lets ``k`` or fewer validation points through
    with probability at most ``1 - confidence``), the threshold is the
    smallest float above the ``(k + 1)``-th largest probability of an unstable point, so at most
    ``k`` unstable points (those strictly above it) are called stable; where that cut would lie
    above 1 (more than ``k`` unstable points have p = 1) it is kept, with a warning that nothing
    will be called stable.  When ``k >= n_unstable``
    every point may be called stable.  The result is then raised to ``floor`` (default 0.5): a
    conservative cut only ever makes "stable" harder to earn than the plain majority vote, so a
    model that already meets the target at 0.5 keeps 0.5.

    Parameters
    ----------
    p : array_like, shape (n,)
        Validation probabilities of stability, in ``[0, 1]``.
    y : array_like, shape (n,)
        Validation labels, 1 / True = stable.
    max_false_stable : float
        Target false-stable rate in ``[0, 1]`` (unstable called stable / unstable points).
    floor : float
        Lowest threshold returned, in ``[0, 1]`` (0 gives the plain Neyman-Pearson cut).
    groups : array_like, shape (n,), optional
        A group name per point (say ``"uniform"`` and ``"band"`` validation points): the target
        then holds within every group that has unstable points, the threshold being the largest
        of the groups' own.  The counts of the result are over all points.
    confidence : float, optional
        In ``(0, 1)``: the target holds on fresh points with this probability (see above).  When
        even ``k = 0`` cannot give it (fewer than ``log(1 - confidence) / log(1 - target)``
        unstable points) the cut keeps every unstable point below it, with a warning.

    Returns
    -------
    ThresholdResult

    Raises
    ------
    ValueError
        If ``p`` is empty, not finite or outside ``[0, 1]``, if ``y`` is not binary or of another
        length, if the target is outside ``[0, 1]``, or if ``y`` has no unstable point: the
        false-stable rate is then 0 / 0, undefined, and no threshold can be certified by these
        data (add unstable validation points).  Validation data without *stable* points are
        accepted; ``false_unstable_rate`` is then NaN.
    """
    if isinstance(p, torch.Tensor):
        p = p.detach().cpu().numpy()
    p = np.asarray(p, dtype=np.float64)
    if p.ndim != 1:
        raise ValueError(f"p must be one-dimensional (n,), got shape {p.shape}")
    if p.size == 0:
        raise ValueError("p and y are empty: a threshold needs validation points")
    if not np.all(np.isfinite(p)) or p.min() < 0 or p.max() > 1:
        raise ValueError("p must hold finite probabilities in [0, 1]")
    stable = as_labels(y, p.shape[0])
    target = float(max_false_stable)
    if not 0.0 <= target <= 1.0:
        raise ValueError(f"max_false_stable must lie in [0, 1], got {max_false_stable}")
    p_unstable = np.sort(p[~stable])[::-1]
    n_u, n_s = int(p_unstable.size), int(stable.sum())
    if n_u == 0:
        raise ValueError(
            "y has no unstable point: the false-stable rate (unstable called stable / unstable) "
            "is undefined, so no threshold can be certified; add unstable validation points"
        )
    if not 0.0 <= floor <= 1.0:
        raise ValueError(f"floor must lie in [0, 1], got {floor}")
    if groups is not None:
        g = np.asarray(groups)
        if g.shape != p.shape:
            raise ValueError(f"groups must have one entry per point ({p.size}), got shape {g.shape}")
        threshold = max(conservative_threshold(p[g == name], stable[g == name], target, floor,
                                               confidence=confidence).threshold
                        for name in np.unique(g) if (~stable[g == name]).any())
    else:
        k = _rate_k(n_u, target) if confidence is None else _umbrella_k(n_u, target, confidence)
        threshold = 0.0 if k >= n_u else float(np.nextafter(p_unstable[k], np.inf))
    if threshold > 1.0:  # an unstable point has p = 1: no cut in [0, 1] meets the target
        n_one = int((p_unstable >= 1.0).sum())
        warnings.warn(
            f"no threshold in [0, 1] keeps the false-stable rate at or below {target:g}: {n_one} unstable "
            f"validation point(s) have p = 1; the threshold {threshold!r} lies above 1, so no point "
            f"will be called stable (more training or a larger target)",
            UserWarning, stacklevel=2,
        )
    threshold = max(threshold, float(floor))
    called = p >= threshold
    n_fs = int((called & ~stable).sum())
    n_fu = int((~called & stable).sum())
    return ThresholdResult(
        threshold=threshold,
        max_false_stable=target,
        false_stable_rate=n_fs / n_u,
        false_unstable_rate=n_fu / n_s if n_s else float("nan"),
        n_stable=n_s,
        n_unstable=n_u,
        n_false_stable=n_fs,
        n_false_unstable=n_fu,
        confidence=None if confidence is None else float(confidence),
    )


def _rate_k(n_unstable: int, target: float) -> int:
    """The largest ``k`` with ``k / n_unstable <= target``, despite rounding."""
    k = int(np.floor(target * n_unstable))
    if (k + 1) / n_unstable <= target:
        k += 1
    elif k / n_unstable > target:
        k -= 1
    return k


def _umbrella_k(n_unstable: int, target: float, confidence) -> int:
    """False stables allowed among ``n_unstable`` validation points for ``target`` at ``confidence``."""
    from scipy.stats import binom

    if isinstance(confidence, bool) or not isinstance(confidence, (int, float)) or not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be a number in (0, 1) or None, got {confidence!r}")
    ks = np.arange(n_unstable + 1)
    ok = ks[binom.cdf(ks, n_unstable, target) <= 1.0 - float(confidence)]
    if ok.size:
        return int(ok.max())
    warnings.warn(
        f"{n_unstable} unstable validation point(s) cannot show a false-stable rate <= {target:g} at "
        f"confidence {confidence:g} (that needs {int(np.ceil(np.log1p(-confidence) / np.log1p(-target)))} "
        f"or more); the threshold keeps all of them below it",
        UserWarning, stacklevel=3,
    )
    return 0


def clopper_pearson_upper(k: int, n: int, confidence: float = 0.95) -> float:
    """One-sided Clopper-Pearson upper confidence bound of a binomial rate.

    With ``k`` events in ``n`` independent trials, the rate is at most the returned value with
    probability at least ``confidence`` (exact, conservative): the ``confidence`` quantile of
    ``Beta(k + 1, n - k)``, and 1 when ``k == n``.  For ``k = 0`` it is
    ``1 - (1 - confidence) ** (1 / n)`` (about ``3 / n`` at 95 %, the rule of three).  Applied to
    false stables among the unstable points of a held-out set, it bounds the false-stable rate.

    Parameters
    ----------
    k : int
        Events (e.g. unstable points called stable), ``0 <= k <= n``.
    n : int
        Trials (e.g. unstable points), ``n >= 1``.
    confidence : float
        One-sided confidence level in ``(0, 1)`` [-].

    Returns
    -------
    float
        The upper bound of the rate [-].
    """
    from scipy.stats import beta

    k, n = int(k), int(n)
    if n < 1:
        raise ValueError(f"n must be at least 1 (no trials bound nothing), got {n}")
    if not 0 <= k <= n:
        raise ValueError(f"k must lie in [0, n] = [0, {n}], got {k}")
    if not 0.0 < float(confidence) < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    if k == n:
        return 1.0
    return float(beta.ppf(float(confidence), k + 1, n - k))
