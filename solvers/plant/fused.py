"""The plant's right-hand side as a few large tensor operations (docs/model.md, :mod:`solvers.plant.model`).

Everything in ``du/dt`` except the saturation and the loop solve is *linear* in the features

    F = [cos(theta_k), cos(theta_j - theta_k), sin(theta_k), sin(theta_j - theta_k)]   (k < j)

with coefficients that depend only on the stage inputs (and, while currents ramp, affinely on the
time since the stage started).  So one ``addmm`` of the ``(batch, m)`` features with a
precomputed coefficient matrix gives, per sample, every combination the right-hand side needs:

* ``A0_k = ki_k a_k + kp_k H0_k``      (``H``: the ramp terms of ``D``, docs/model.md)
* ``Bt_kj = ki_k B_kj + kp_k H1_kj``   (so ``ki vq + kp H = A0 + Bt w``)
* ``E'_k = kp_k (cos theta_k Er_k + sin theta_k Ei_k)``
* ``P'_kj, Q'_kj``: ``kp_k`` times the frozen-``w`` derivative terms of ``D``
* ``K'_kj = kp_k B_kj`` (the loop matrix is ``I - K' S``)

and the rest is a handful of element-wise operations and a closed-form solve for n <= 2.  It is
the same arithmetic as :meth:`PlantSystem.rhs_elementwise` in another order, so the two agree to
round-off.  Multi-stage systems gather their stage's block of a wider product.
"""

from __future__ import annotations

import warnings

import numpy as np
import torch

from ..ode.system import DTYPE

__all__ = ["FusedPlantRHS", "ENGINES"]


class _Features:
    """Index of the features: cos block then sin block, each ``[theta_k, theta_j - theta_k]``."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.pairs = [(k, j) for k in range(n) for j in range(k + 1, n)]
        self.na = n + len(self.pairs)
        self.m = 2 * self.na
        self._pair = {kj: n + i for i, kj in enumerate(self.pairs)}

    def zero(self) -> np.ndarray:
        return np.zeros(self.m + 1)  # last entry: the constant

    def c(self, k):
        v = self.zero()
        v[k] = 1.0
        return v

    def s(self, k):
        v = self.zero()
        v[self.na + k] = 1.0
        return v

    def cy(self, k, j):
        """cos(theta_j - theta_k) as a linear form."""
        v = self.zero()
        if k == j:
            v[-1] = 1.0
        else:
            v[self._pair[(min(k, j), max(k, j))]] = 1.0
        return v

    def sy(self, k, j):
        """sin(theta_j - theta_k) as a linear form."""
        v = self.zero()
        if k != j:
            v[self.na + self._pair[(min(k, j), max(k, j))]] = 1.0 if k < j else -1.0
        return v


class FusedPlantRHS:
    """``rhs(t, x, stage)`` of a :class:`~solvers.plant.model.PlantSystem` in fused form.

    The product is taken transposed, ``G^T = C^T F^T`` of shape ``(p, batch)``, so that every
    combination is a contiguous ``(batch,)`` row: element-wise torch operations on contiguous rows
    run at memory speed, while broadcasts over tiny trailing dimensions and reductions over them
    do not.  For n = 2 the loop is solved in closed form on pairs of rows; other n use a batched
    solve.

    Parameters
    ----------
    system : PlantSystem
        Read once (parameters, stage tables); the object keeps no reference to it.
    """

    def __init__(self, system) -> None:
        n = system.n
        self.n = n
        self.K = system.n_stages
        self.ramps = bool(system._ramps)
        fe = _Features(n)
        self._fe = fe
        kp = np.asarray(system.kp, dtype=np.float64)
        ki = np.asarray(system.ki, dtype=np.float64)
        w0 = float(system.w0)
        blocks0, blocks1 = [], []
        for tb in system._tables:
            for ramp_part, blocks in ((False, blocks0), (True, blocks1)):
                forms = self._forms(fe, tb, kp, ki, w0, ramp_part)
                blocks.append(self._two_rows(forms) if n == 2 else self._general_rows(forms))
        self.p = blocks0[0].shape[1]
        C0 = np.concatenate(blocks0, axis=1)  # (m + 1, K p)
        C1 = np.concatenate(blocks1, axis=1)
        # (K p, m + 1): the last feature row is the constant 1 (a bias row, not a broadcast bias,
        # which addmm would first copy out to the full output)
        self.C0T = torch.tensor(C0.T.copy(), dtype=DTYPE)
        self.C1T = torch.tensor(C1.T.copy(), dtype=DTYPE)
        self.t_ref = torch.tensor([tb["t_ref"] for tb in system._tables], dtype=DTYPE)
        self.wmax = torch.tensor(system.wmax, dtype=DTYPE).unsqueeze(1)  # (n, 1)
        sel = np.zeros((fe.na + n, 2 * n))
        for k in range(n):
            sel[k, k] = 1.0
            sel[fe.na + k, n + k] = 1.0
        for i, (k, j) in enumerate(fe.pairs):
            sel[n + i, j], sel[n + i, k] = 1.0, -1.0
        self._select = torch.tensor(sel, dtype=DTYPE)
        self._eye = torch.eye(n, dtype=DTYPE)
        self._one = torch.ones((), dtype=DTYPE)

    # ------------------------------------------------------------------ set-up
    @staticmethod
    def _forms(fe: _Features, tb: dict, kp, ki, w0: float, ramp_part: bool) -> dict:
        """The combinations as linear forms in the features (the a, B, D of docs/model.md, with kp and ki folded in).

        ``ramp_part=False``: the values at the stage's start (the time since the start is 0);
        ``ramp_part=True``: their rate of change with that time (currents replaced by their
        rates, which are constant within a stage; E and the dI-only ramp terms drop out).
        """
        n = fe.n
        R, L = tb["R"], tb["L"]
        if ramp_part:
            Ir, Ii = tb["dIr"], tb["dIi"]
            dIr, dIi = [0.0] * n, [0.0] * n
            Er, Ei = [0.0] * n, [0.0] * n
        else:
            Ir, Ii, dIr, dIi = tb["Ir"], tb["Ii"], tb["dIr"], tb["dIi"]
            Er, Ei = tb["Er"], tb["Ei"]
        A0, E = [], []
        Bt, P, Q, Kp = ({} for _ in range(4))
        for k in range(n):
            a = Ei[k] * fe.c(k) - Er[k] * fe.s(k)
            H0 = fe.zero()
            E.append(kp[k] * (Er[k] * fe.c(k) + Ei[k] * fe.s(k)))
            for j in range(n):
                cy, sy = fe.cy(k, j), fe.sy(k, j)
                cr = R[k][j] * Ir[j] - w0 * L[k][j] * Ii[j] + L[k][j] * dIr[j]
                ci = R[k][j] * Ii[j] + w0 * L[k][j] * Ir[j] + L[k][j] * dIi[j]
                a = a + cr * sy + ci * cy
                B = L[k][j] * (Ir[j] * cy - Ii[j] * sy)
                H1 = L[k][j] * (dIr[j] * cy - dIi[j] * sy)
                H0 = H0 + R[k][j] * dIr[j] * sy + R[k][j] * dIi[j] * cy + w0 * H1
                Bt[k, j] = ki[k] * B + kp[k] * H1
                Kp[k, j] = kp[k] * B
                if j == k:
                    P[k, j] = fe.zero()
                    Q[k, j] = fe.zero()
                else:
                    P[k, j] = kp[k] * (cr * cy - ci * sy)
                    Q[k, j] = kp[k] * L[k][j] * (-Ii[j] * cy - Ir[j] * sy)
            A0.append(ki[k] * a + kp[k] * H0)
        return {"A0": A0, "E": E, "Bt": Bt, "P": P, "Q": Q, "Kp": Kp, "n": n}

    @staticmethod
    def _general_rows(f: dict) -> np.ndarray:
        n = f["n"]
        cols = list(f["A0"])
        for name in ("Bt", "P", "Q", "Kp"):
            cols += [f[name][k, j] for k in range(n) for j in range(n)]
        cols += list(f["E"])
        return np.stack(cols, axis=1)

    @staticmethod
    def _two_rows(f: dict) -> np.ndarray:
        """Rows for n = 2: pairs ``[., .]`` ordered so that each pair is one contiguous block."""
        A0, E, Bt, P, Q, Kp = f["A0"], f["E"], f["Bt"], f["P"], f["Q"], f["Kp"]
        cols = [
            A0[0], A0[1],
            Bt[0, 0] - E[0], Bt[1, 1] - E[1],   # multiplies w_k
            Bt[0, 1], Bt[1, 0],                 # multiplies the other w
            P[0, 1], P[1, 0],
            Q[0, 1], Q[1, 0],
            Kp[1, 1], Kp[0, 0],                 # loop diagonal, swapped: [k11, k00] (times [S1, S0])
            Kp[0, 1], Kp[1, 0],                 # loop off-diagonal [k01, k10] (times [S1, S0])
        ]
        return np.stack(cols, axis=1)

    # ------------------------------------------------------------------ evaluation
    def _rows(self, x: torch.Tensor) -> torch.Tensor:
        """``[theta_k, theta_j - theta_k (k < j), u_k]`` as contiguous rows, ``(n_angles + n, batch)``.

        One matrix product with a 0/+-1 selection matrix reads the ``(batch, 2n)`` state in place
        (BLAS takes the transpose for free) and is exact: each row is one entry or one rounded
        difference.
        """
        return torch.mm(self._select, x.T)

    def _combinations(self, t, F, stage) -> torch.Tensor:
        """``(p, batch)`` coefficient combinations at each sample's time and stage (``F``: features and a row of ones)."""
        if self.K == 1:
            G = torch.mm(self.C0T, F)
            if self.ramps:
                G = G.addcmul_(t - self.t_ref[0], torch.mm(self.C1T, F))
            return G
        Bn, p = F.shape[1], self.p
        G = torch.mm(self.C0T, F).view(self.K, p, Bn)
        if self.ramps:
            dt = t - self.t_ref.index_select(0, stage)
            G = G.addcmul_(dt, torch.mm(self.C1T, F).view(self.K, p, Bn))
        return G.gather(0, stage.view(1, 1, Bn).expand(1, p, Bn)).view(p, Bn)

    def __call__(self, t: torch.Tensor, x: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        n, na = self.n, self._fe.na
        rows = self._rows(x)
        ang, u = rows[:na], rows[na:]
        F = torch.cat([torch.cos(ang), torch.sin(ang), self._one.expand(1, x.shape[0])], dim=0)
        G = self._combinations(t, F, stage)
        tw = torch.tanh(u / self.wmax)
        w = tw * self.wmax
        S = torch.addcmul(self._one, tw, tw, value=-1.0)
        du = self._two(G, w, S) if n == 2 else self._general(G, w, S)
        return torch.stack([*w.unbind(0), *du.unbind(0)], dim=1)

    def _two(self, G, w, S):
        A0, Xd, Bo, P, Q, Kd, Ko = (G[i : i + 2] for i in range(0, 14, 2))
        ws = w.flip(0)  # [w1, w0]
        # r_k = kp_k D_k + ki_k vq_k = A0 + w_k Xd + w_other Bo + (w_other - w_k)(P + w_other Q)
        r = torch.addcmul(A0, w, Xd).addcmul_(ws, Bo).addcmul_(ws - w, torch.addcmul(P, ws, Q))
        Ss = S.flip(0)  # [S1, S0]
        Md = torch.addcmul(self._one, Kd, Ss, value=-1.0)  # [1 - k11, 1 - k00]
        Ko = Ko * Ss                                       # [k01, k10]
        det = Md[0] * Md[1] - Ko[0] * Ko[1]
        return torch.addcmul(Md * r, Ko, r.flip(0)).div_(det)

    def _general(self, G, w, S):
        n, Bn = self.n, w.shape[1]
        nn = n * n
        A0 = G[:n].T
        Bt, P, Q, Kp = (G[n + i * nn : n + (i + 1) * nn].T.reshape(Bn, n, n) for i in range(4))
        E = G[n + 4 * nn :].T
        wr, Sr = w.T, S.T
        wj = wr.unsqueeze(1)
        inner = torch.addcmul(Bt * wj, wj - wr.unsqueeze(2), torch.addcmul(P, wj, Q))
        r = torch.addcmul(A0, wr, E, value=-1.0) + inner.sum(2)
        Km = Kp * Sr.unsqueeze(1)  # kp B S; the loop matrix is I - Km
        du = torch.linalg.solve(self._eye - Km, r.unsqueeze(2)).squeeze(2)
        return du.T


# ---------------------------------------------------------------------- engine choice
ENGINES = ("fused", "elementwise", "compiled")
_ENV = "WPP_ROA_RHS"
_warned: set[str] = set()


def _warn_once(key: str, msg: str) -> None:
    if key not in _warned:
        _warned.add(key)
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
