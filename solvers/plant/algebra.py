"""Scalar algebra on per-sample entries for :mod:`solvers.plant.model`: products, sums, a small solve.

Each entry is a ``(batch,)`` tensor or a Python float (a parameter of a single-stage system);
terms whose float factor is exactly zero are skipped, so the right-hand side of a plant with
few couplings costs few tensor operations.
"""

from __future__ import annotations


def _m(*factors):
    """Product that is exactly 0.0 when a float factor is 0 (skips the tensor ops)."""
    out = 1.0
    for f in factors:
        if isinstance(f, float) and f == 0.0:
            return 0.0
    for f in factors:
        out = f * out if isinstance(out, float) else out * f
    return out


def _s(*terms):
    """Sum that skips float zeros."""
    out = 0.0
    for t in terms:
        if isinstance(t, float):
            if t != 0.0:
                out = out + t
        else:
            out = t if isinstance(out, float) and out == 0.0 else out + t
    return out


def _solve(M, b):
    """Solve ``M y = b`` for lists of per-sample entries (Gaussian elimination, no pivoting).

    ``M = I - kp B S`` is a small perturbation of the identity (``|kp B| ~ 1e-2`` for the seed
    case), so elimination without pivoting is stable; a singular loop gives non-finite values,
    which the integrator reports as a status.
    """
    n = len(b)
    if n == 1:
        return [b[0] / M[0][0]]
    if n == 2:
        det = M[0][0] * M[1][1] - M[0][1] * M[1][0]
        return [(M[1][1] * b[0] - M[0][1] * b[1]) / det, (M[0][0] * b[1] - M[1][0] * b[0]) / det]
    A = [list(r) for r in M]
    y = list(b)
    for p in range(n):
        inv = 1.0 / A[p][p]
        for r in range(p + 1, n):
            f = A[r][p] * inv
            for q in range(p + 1, n):
                A[r][q] = A[r][q] - f * A[p][q]
            y[r] = y[r] - f * y[p]
    out = [None] * n
    for p in reversed(range(n)):
        acc = y[p]
        for q in range(p + 1, n):
            acc = acc - A[p][q] * out[q]
        out[p] = acc / A[p][p]
    return out
