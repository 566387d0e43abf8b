"""The plant's right-hand side as a few large tensor operations (docs/model.md, :mod:`solvers.plant.model`).

Every coefficient of ``du/dt`` pairs the cosine and sine of an angle difference,
``X_kj cos(theta_j - theta_k) + Y_kj sin(theta_j - theta_k)``, with numbers that depend only on the
stage inputs (and, while currents ramp, affinely on the time since the stage started).  By the
addition theorems, ``cos(theta_j - theta_k) = c_j c_k + s_j s_k`` and
``sin(theta_j - theta_k) = s_j c_k - c_j s_k`` with ``c = cos theta``, ``s = sin theta``, so a sum
over ``j`` of such terms times a function ``phi_j`` of converter ``j``'s state is

    c_k sum_j (X_kj c_j + Y_kj s_j) phi_j  +  s_k sum_j (X_kj s_j - Y_kj c_j) phi_j,

two rows of one matrix product of *constant* coefficients with the features
``[c phi, s phi]``.  The features are the rows

    F = [c, s] x [S, 1, w, w^2]  =  [c S, s S, c, s, c w, s w, c w^2, s w^2]    (8n rows),

with ``S = 1 - (w / wmax)^2``.  The loop's right-hand side ``r = kp D + ki vq`` needs ``phi`` in
``{1, w, w^2}`` with the sums multiplied by ``w_k`` or not, and terms in converter ``k``'s own
angle: one ``(5n, 6n)`` product of the last six blocks gives ``[U1, V1, Uw, Vw, T]`` and

    r = c (U1 - w Uw) + s (V1 - w Vw) + T,

where ``r_k = A0_k - w_k E_k + sum_j [Bt_kj w_j + (w_j - w_k)(P_kj + w_j Q_kj)]`` with

* ``A0_k = ki_k a_k + kp_k H0_k``      (``H``: the ramp terms of ``D``, docs/model.md)
* ``Bt_kj = ki_k B_kj + kp_k H1_kj``   (so ``ki vq + kp H = A0 + Bt w``)
* ``E_k = kp_k (cos theta_k Er_k + sin theta_k Ei_k)``
* ``P_kj, Q_kj``: ``kp_k`` times the frozen-``w`` derivative terms of ``D``.

The loop matrix ``M = I - kp B S`` comes from a ``(2 n^2, 4n)`` product of the first two blocks in
the same way, ``M_kj = c_k G_kj + s_k H_kj`` (the identity as ``delta_kj (c_k^2 + s_k^2)``).  Its
rows are diagonally dominant for every state of a plant whose PLL gains and currents are of any
practical size (``sum_j |kp_k L_kj I_j| <= 1/2``, checked once per stage): it is then solved by
elimination without pivoting on contiguous ``(batch,)`` rows, which is stable for such matrices;
other plants take the same elimination with row swaps per sample (:func:`solve_rows`).

Nothing of size ``n^2`` is formed except the loop matrix, and everything runs on contiguous
``(batch,)`` rows: element-wise torch operations on those run at memory speed, broadcasts over tiny
trailing dimensions do not.  It is the same arithmetic as :meth:`PlantSystem.rhs_elementwise` in
another order, so the two agree to round-off.  Multi-stage systems gather their stage's block of a
wider product.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import torch

from ..ode.system import DTYPE

__all__ = ["FusedPlantRHS", "ENGINES", "solve_rows"]

#: The loop matrix is solved without pivoting where each row's off-identity part sums to at most
#: this in absolute value, for every state of every stage (its pivots then stay >= 1/2).
DOMINANCE = 0.5


def _coefficients(tb: dict, kp: np.ndarray, ki: np.ndarray, w0: float, ramp_part: bool) -> tuple[np.ndarray, np.ndarray]:
    """The two coefficient matrices of one stage: ``r``'s over ``F[2n:]`` ``(5n, 6n)`` and the loop's over ``F[:4n]`` ``(2 n^2, 4n)``.

    ``ramp_part=False``: the values at the stage's start (the time since the start is 0);
    ``ramp_part=True``: their rate of change with that time (currents replaced by their rates,
    which are constant within a stage; E and the dI-only ramp terms drop out).
    """
    R, L = np.asarray(tb["R"], dtype=np.float64), np.asarray(tb["L"], dtype=np.float64)
    n = R.shape[0]
    Ir, Ii, dIr, dIi, Er, Ei = (np.asarray(tb[k], dtype=np.float64) for k in ("Ir", "Ii", "dIr", "dIi", "Er", "Ei"))
    if ramp_part:
        Ir, Ii = dIr, dIi
        dIr, dIi = np.zeros(n), np.zeros(n)
        Er, Ei = np.zeros(n), np.zeros(n)
    kp_, ki_ = kp[:, None], ki[:, None]
    cr = R * Ir - w0 * L * Ii + L * dIr       # [k, j]: the sin(theta_j - theta_k) coefficient of a_k
    ci = R * Ii + w0 * L * Ir + L * dIi       # its cos coefficient
    off = 1.0 - np.eye(n)
    # each term X cos(theta_j - theta_k) + Y sin(theta_j - theta_k); sin vanishes on the diagonal
    A = (ki_ * ci + kp_ * (R * dIi + w0 * L * dIr), (ki_ * cr + kp_ * (R * dIr - w0 * L * dIi)) * off)
    Bt = (ki_ * L * Ir + kp_ * L * dIr, -(ki_ * L * Ii + kp_ * L * dIi) * off)
    P = (kp_ * cr * off, -kp_ * ci * off)
    Q = (-kp_ * L * Ii * off, -kp_ * L * Ir * off)
    K = (kp_ * L * Ir, -kp_ * L * Ii * off)
    BP = (Bt[0] + P[0], Bt[1] + P[1])

    def sums(*terms):
        """The U and V rows of ``sum_j (X cos + Y sin) phi_j`` over ``F[2n:]``'s blocks, one ``(X, Y)`` per block."""
        U, V = np.zeros((n, 6 * n)), np.zeros((n, 6 * n))
        for block, (X, Y) in terms:
            U[:, 2 * block * n:(2 * block + 1) * n] += X          # times c_j phi_j
            U[:, (2 * block + 1) * n:(2 * block + 2) * n] += Y    # times s_j phi_j
            V[:, 2 * block * n:(2 * block + 1) * n] -= Y
            V[:, (2 * block + 1) * n:(2 * block + 2) * n] += X
        return U, V

    U1, V1 = sums((0, A), (1, BP), (2, Q))      # phi = 1, w, w^2, not multiplied by w_k
    Uw, Vw = sums((0, P), (1, Q))               # multiplied by w_k
    own = np.zeros((n, 6 * n))                  # ki_k a_k's own-angle terms Ei c_k - Er s_k, and -w_k E_k
    k = np.arange(n)
    own[k, k], own[k, n + k] = ki * Ei, -ki * Er
    own[k, 2 * n + k], own[k, 3 * n + k] = -kp * Er, -kp * Ei
    rhs = np.concatenate([U1, V1, Uw, Vw, own])
    loop = np.zeros((2, n, n, 4 * n))  # M_kj = c_k G_kj + s_k H_kj = delta_kj - S_j (K cos + K' sin)
    for k in range(n):
        for j in range(n):
            loop[0, k, j, j], loop[0, k, j, n + j] = -K[0][k, j], -K[1][k, j]
            loop[1, k, j, j], loop[1, k, j, n + j] = K[1][k, j], -K[0][k, j]
        if not ramp_part:
            loop[0, k, k, 2 * n + k] = loop[1, k, k, 3 * n + k] = 1.0
    return rhs, loop.reshape(2 * n * n, 4 * n)


class FusedPlantRHS:
    """``rhs(t, x, stage)`` of a :class:`~solvers.plant.model.PlantSystem` in fused form.

    Two products of coefficient tables with features, each taken transposed, ``G^T = C^T F^T`` of
    shape ``(p, batch)``, so that every combination is a contiguous ``(batch,)`` row:
    :attr:`PRODUCTS` names them, ``C0T[i]`` holds product ``i``'s values at each stage's start
    (stages stacked), ``C1T[i]`` their ramp rates and ``p[i]`` its rows per stage.

    Parameters
    ----------
    system : PlantSystem
        Read once (parameters, stage tables); the object keeps no reference to it.
    """

    #: The products: ``r``'s over ``F[2n:]`` and the loop matrix's over ``F[:4n]``.
    PRODUCTS = ("rhs", "loop")

    def __init__(self, system) -> None:
        n = system.n
        self.n = n
        self.K = system.n_stages
        self.ramps = bool(system.equations.ramps)
        kp = np.asarray(system.kp, dtype=np.float64)
        ki = np.asarray(system.ki, dtype=np.float64)
        w0 = float(system.w0)
        durations = [s.duration for s in system.stages]
        blocks = {part: ([], []) for part in self.PRODUCTS}
        worst = 0.0
        for tb, duration in zip(system.equations.columns, durations):
            at0, rate = _coefficients(tb, kp, ki, w0, False), _coefficients(tb, kp, ki, w0, True)
            for i, part in enumerate(self.PRODUCTS):
                blocks[part][0].append(at0[i])
                blocks[part][1].append(rate[i])
            worst = max(worst, _loop_bound(at0[1], rate[1], duration, n))
        self.p = [blocks[part][0][0].shape[0] for part in self.PRODUCTS]
        # each product (K p, m): the stages' blocks stacked
        self.C0T = [torch.tensor(np.concatenate(blocks[part][0]), dtype=DTYPE) for part in self.PRODUCTS]
        self.C1T = [torch.tensor(np.concatenate(blocks[part][1]), dtype=DTYPE) for part in self.PRODUCTS]
        self.t_ref = torch.tensor([tb["t_ref"] for tb in system.equations.columns], dtype=DTYPE)
        self.wmax = torch.tensor(system.wmax, dtype=DTYPE).unsqueeze(1)  # (n, 1)
        #: Whether the loop matrix is solved without pivoting (:data:`DOMINANCE`).
        self.dominant = worst <= DOMINANCE
        self._one = torch.ones((), dtype=DTYPE)
        self._rows_of = torch.eye(2 * n, dtype=DTYPE)

    # ------------------------------------------------------------------ evaluation
    def _combinations(self, t, F, stage, i: int) -> torch.Tensor:
        """Product ``i``'s ``(p[i], batch)`` combinations at each sample's time and stage (``F``: its features)."""
        C0T, C1T, p = self.C0T[i], self.C1T[i], self.p[i]
        Bn = F.shape[1]
        k = 0 if self.K == 1 or not Bn else int(stage[0])
        if self.K == 1 or bool((stage == k).all()):  # every sample in one stage (a look ahead, most batches)
            rows = slice(k * p, (k + 1) * p)  # that stage's coefficients alone
            G = torch.mm(C0T[rows], F)
            if self.ramps:
                G = G.addcmul_(t - self.t_ref[k], torch.mm(C1T[rows], F))
            return G
        G = torch.mm(C0T, F).view(self.K, p, Bn)
        if self.ramps:
            dt = t - self.t_ref.index_select(0, stage)
            G = G.addcmul_(dt, torch.mm(C1T, F).view(self.K, p, Bn))
        return G.gather(0, stage.view(1, 1, Bn).expand(1, p, Bn)).view(p, Bn)

    def __call__(self, t: torch.Tensor, x: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        n, Bn = self.n, x.shape[0]
        X = torch.mm(self._rows_of, x.T)  # the state as contiguous rows: BLAS reads the transpose in place
        c, s = torch.cos(X[:n]), torch.sin(X[:n])
        tw = torch.tanh(X[n:] / self.wmax)
        w = tw * self.wmax
        S = torch.addcmul(self._one, tw, tw, value=-1.0)
        cw, sw = c * w, s * w
        F = torch.cat([c * S, s * S, c, s, cw, sw, cw * w, sw * w])
        G = self._combinations(t, F[2 * n:], stage, 0)
        Y = torch.addcmul(G[: 2 * n].view(2, n, Bn), w, G[2 * n: 4 * n].view(2, n, Bn), value=-1.0)  # U1 - w Uw, V1 - w Vw
        r = torch.addcmul(G[4 * n:], c, Y[0]).addcmul_(s, Y[1])
        GH = self._combinations(t, F[: 4 * n], stage, 1).view(2, n, n, Bn)
        M = torch.addcmul(c.unsqueeze(1) * GH[0], s.unsqueeze(1), GH[1])  # I - kp B S
        du = solve_rows([list(row.unbind(0)) for row in M.unbind(0)], list(r.unbind(0)), pivot=not self.dominant)
        return torch.stack([*w.unbind(0), *du], dim=1)


def _loop_bound(at0: np.ndarray, rate: np.ndarray, duration: float, n: int) -> float:
    """The largest row sum of ``|Km_kj|`` over every state of a stage, from its loop coefficients.

    ``|X cos + Y sin| <= hypot(X, Y)`` and ``S <= 1``; within the stage the coefficients are affine
    in the time since its start, so their size is largest at one end.
    """
    ends = [at0] if not np.any(rate) else [at0, at0 + (duration if math.isfinite(duration) else 0.0) * rate]
    worst = 0.0
    for C in ends:
        C = C.reshape(2, n, n, 4 * n)[0]  # the G rows: -X_kj at column j (c_j S_j), -Y_kj at column n + j
        X = np.take_along_axis(C[:, :, :n], np.arange(n)[None, :, None], axis=2)[..., 0]
        Y = np.take_along_axis(C[:, :, n:], np.arange(n)[None, :, None], axis=2)[..., 0]
        worst = max(worst, float(np.hypot(X, Y).sum(axis=1).max()))
    return worst


def solve_rows(M: list[list], r: list, pivot: bool = True) -> list:
    """Solve ``M x = r`` per sample; ``M[k][j]`` and ``r[k]`` are rows ``(batch,)``; the ``n`` solution rows.

    Gaussian elimination on contiguous rows (at the small ``n`` of a plant the number of
    operations, not their size, is the cost).  With ``pivot``, partial pivoting, each sample with
    its own row swaps, made of comparisons and selections only (no gather, nothing in place), so
    that autograd and the compiler see plain element-wise operations; without, no swaps, which is
    stable for matrices whose rows are diagonally dominant (:data:`DOMINANCE`).
    """
    n = len(r)
    rows = [list(M[k]) + [r[k]] for k in range(n)]
    for k in range(n - 1):
        piv, below = rows[k], rows[k + 1:]
        if pivot:
            best = rows[k][k].abs()
            idx = torch.zeros_like(best, dtype=torch.long) + k
            for i in range(k + 1, n):
                a = rows[i][k].abs()
                better = a > best  # ties keep the upper row, as LAPACK does
                best = torch.where(better, a, best)
                idx = torch.where(better, i, idx)
            for i in range(k + 1, n):
                piv = [torch.where(idx == i, a, b) for a, b in zip(rows[i], piv)]
            # the row that gave the pivot takes row k's old entries
            below = [[torch.where(idx == i, a, b) for a, b in zip(rows[k], rows[i])] for i in range(k + 1, n)]
        for i, row in enumerate(below, start=k + 1):
            f = row[k] / piv[k]
            rows[i] = row[: k + 1] + [torch.addcmul(row[j], f, piv[j], value=-1.0) for j in range(k + 1, n + 1)]
        rows[k] = piv
    x = [None] * n
    for k in range(n - 1, -1, -1):
        acc = rows[k][n]
        for j in range(k + 1, n):
            acc = torch.addcmul(acc, rows[k][j], x[j], value=-1.0)
        x[k] = acc / rows[k][k]
    return x


# ---------------------------------------------------------------------- engine choice
ENGINES = ("fused", "elementwise", "compiled")
_ENV = "WPP_ROA_RHS"
_warned: set[str] = set()


def _warn_once(key: str, msg: str) -> None:
    if key not in _warned:
        _warned.add(key)
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
