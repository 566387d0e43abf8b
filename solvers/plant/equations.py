"""The plant's equations on per-sample columns, with each row's inputs read from a table of columns.

One column holds the inputs of one stage of one plant (docs/model.md): the network's open-circuit
voltages ``E`` and matrices ``R``, ``L``, the current references and their rates, the PI gains and
the instant the stage starts.  A :class:`~solvers.plant.model.PlantSystem`'s columns are its
stages; a :class:`~solvers.plant.family.PlantFamily`'s are every member's stages (member ``v``,
stage ``k``: column ``v K + k``).  Both hold a :class:`PlantEquations` and pass each row's column
as a ``code``; the algebra below is the one home of the reference (term-by-term) right-hand side,
the q-axis voltages, the PI integrator states and the switch map.

Every expression works on per-sample ``(batch,)`` tensors or on Python floats (the inputs of a
system with a single column), and terms whose input is exactly zero are skipped
(:mod:`solvers.plant.algebra`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from ..ode.system import DTYPE
from .algebra import _m, _s, _solve

__all__ = ["PlantEquations", "stage_inputs", "stage_rows"]

#: The inputs of a column in their flattened order (then ``t_ref``).
KEYS = ("Er", "Ei", "R", "L", "Ir", "Ii", "dIr", "dIi", "kp", "ki")


def stage_inputs(stage, start: float, kp: Sequence[float], ki: Sequence[float]) -> dict:
    """One column of inputs: a :class:`~solvers.plant.model.Stage` starting at ``start`` [s] with PI gains
    ``kp`` [rad/(V s)] and ``ki`` [rad/(V s^2)], as Python floats."""
    net = stage.network
    n = net.n
    return {
        "Er": [float(v) for v in net.E.real],
        "Ei": [float(v) for v in net.E.imag],
        "R": [[float(net.R[k, j]) for j in range(n)] for k in range(n)],
        "L": [[float(net.L[k, j]) for j in range(n)] for k in range(n)],
        "Ir": [float(v) for v in stage.id],
        "Ii": [float(v) for v in stage.iq],
        "dIr": [float(v) for v in stage.did],
        "dIi": [float(v) for v in stage.diq],
        "kp": [float(v) for v in kp],
        "ki": [float(v) for v in ki],
        "t_ref": float(start),
    }


def _flatten(column: dict) -> list[float]:
    out = []
    for key in KEYS:
        v = column[key]
        out.extend(x for row in v for x in (row if isinstance(row, list) else [row]))
    out.append(column["t_ref"])
    return out


def stage_rows(b: int, t, stage, n_stages: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Times ``(b,)`` [s] and stages ``(b,)`` int64 of ``b`` rows from scalars or per-row values (stage default:
    the last of ``n_stages``)."""
    tt = torch.as_tensor(t, dtype=DTYPE).reshape(-1).expand(b).contiguous()
    k = n_stages - 1 if stage is None else stage
    st = torch.as_tensor(k, dtype=torch.long).reshape(-1).expand(b).contiguous()
    return tt, st


class PlantEquations:
    """The equations of ``n`` converters on per-sample columns, each row with the inputs of its column ``code``.

    Parameters
    ----------
    n : int
        Converters.
    w0 : float
        Grid frequency [rad/s].
    wmax : sequence of float
        The PLLs' frequency limits [rad/s].
    columns : sequence of dict
        The columns of inputs (:func:`stage_inputs`).
    per_row : bool
        Gather each row's inputs from a tensor of the columns.  False (one column only) keeps the
        inputs as Python floats, so that terms whose input is exactly zero cost nothing.

    Attributes
    ----------
    columns : tuple of dict
    ramps : bool
        Whether any column's currents ramp.
    table : torch.Tensor or None
        ``(n_inputs, n_columns)``, the flattened columns (None unless ``per_row``).
    """

    def __init__(self, n: int, w0: float, wmax: Sequence[float], columns: Sequence[dict], *, per_row: bool) -> None:
        self.n, self.w0 = int(n), float(w0)
        self.wmax = [float(v) for v in wmax]
        self.columns = tuple(columns)
        if not self.columns:
            raise ValueError("a plant's equations need at least one column of inputs")
        if not per_row and len(self.columns) != 1:
            raise ValueError(f"{len(self.columns)} columns of inputs are gathered per row (per_row=True)")
        self.ramps = any(v != 0 for c in self.columns for v in c["dIr"] + c["dIi"])
        self.table = (torch.tensor(np.array([_flatten(c) for c in self.columns]).T, dtype=DTYPE) if per_row
                      else None)

    # ------------------------------------------------------------------ inputs
    def inputs(self, code: torch.Tensor | None) -> dict:
        """Each row's inputs: Python floats for a single column, else ``(batch,)`` rows of columns ``code``."""
        if self.table is None:
            return self.columns[0]
        if code is None:
            raise ValueError("inputs gathered per row need each row's column (code)")
        rows = self.table.index_select(1, code)
        n = self.n
        it = iter(range(rows.shape[0]))
        out = {}
        for key in KEYS:
            if key in ("R", "L"):
                out[key] = [[rows[next(it)] for _ in range(n)] for _ in range(n)]
            else:
                out[key] = [rows[next(it)] for _ in range(n)]
        out["t_ref"] = rows[next(it)]
        return out

    # ------------------------------------------------------------------ the physics
    def currents(self, t, p):
        """The current references at ``t`` [s] with inputs ``p`` [A peak]."""
        if not self.ramps:
            return p["Ir"], p["Ii"]
        dt = t - p["t_ref"]
        Ir = [_s(p["Ir"][j], _m(p["dIr"][j], dt)) for j in range(self.n)]
        Ii = [_s(p["Ii"][j], _m(p["dIi"][j], dt)) for j in range(self.n)]
        return Ir, Ii

    def geometry(self, th):
        """cos, sin of the angles and of their differences ``theta_j - theta_k``."""
        n = self.n
        c = [torch.cos(th[k]) for k in range(n)]
        s = [torch.sin(th[k]) for k in range(n)]
        cy = [[1.0] * n for _ in range(n)]
        sy = [[0.0] * n for _ in range(n)]
        for k in range(n):
            for j in range(k + 1, n):
                cj = c[j] * c[k] + s[j] * s[k]          # cos(theta_j - theta_k)
                sj = s[j] * c[k] - c[j] * s[k]          # sin(theta_j - theta_k)
                cy[k][j], sy[k][j] = cj, sj
                cy[j][k], sy[j][k] = cj, -sj
        return c, s, cy, sy

    def aB(self, c, s, cy, sy, p, Ir, Ii):
        """a_k(theta, t) and B_kj(theta, t) of ``vq = a + B w`` (docs/model.md), and the couplings' parts."""
        n, w0 = self.n, self.w0
        R, L = p["R"], p["L"]
        a, B, Cr, Ci = [], [], [], []
        for k in range(n):
            crk, cik = [], []
            terms = [_m(c[k], p["Ei"][k]), -_m(s[k], p["Er"][k])]
            Bk = []
            for j in range(n):
                cr = _s(_m(R[k][j], Ir[j]), -_m(w0, L[k][j], Ii[j]), _m(L[k][j], p["dIr"][j]))
                ci = _s(_m(R[k][j], Ii[j]), _m(w0, L[k][j], Ir[j]), _m(L[k][j], p["dIi"][j]))
                crk.append(cr)
                cik.append(ci)
                terms.append(_m(cr, sy[k][j]))
                terms.append(_m(ci, cy[k][j]))
                Bk.append(_m(L[k][j], _s(_m(Ir[j], cy[k][j]), -_m(Ii[j], sy[k][j]))))
            a.append(_s(*terms))
            B.append(Bk)
            Cr.append(crk)
            Ci.append(cik)
        return a, B, Cr, Ci

    def _vq(self, a, B, w):
        return [_s(a[k], *[_m(B[k][j], w[j]) for j in range(self.n)]) for k in range(self.n)]

    def _loop_matrix(self, B, w, kp):
        """``I - kp B S`` with ``S = diag(1 - (w / wmax)^2)``: the Jacobian of the algebraic loop in u."""
        n = self.n
        S = [1.0 - (w[j] / self.wmax[j]) ** 2 for j in range(n)]
        return [[_s(1.0 if k == j else 0.0, -_m(kp[k], B[k][j], S[j])) for j in range(n)] for k in range(n)]

    def frequencies(self, u):
        """The saturated PLL frequencies ``w = wmax tanh(u / wmax)`` [rad/s] of the PI outputs ``u``."""
        return [self.wmax[k] * torch.tanh(u[k] / self.wmax[k]) for k in range(self.n)]

    def rhs(self, t: torch.Tensor, x: torch.Tensor, code: torch.Tensor | None) -> torch.Tensor:
        """d theta/dt and du/dt on the integration states ``x`` ``(batch, 2n)``, term by term (the reference form)."""
        n, w0 = self.n, self.w0
        cols = x.T.contiguous()
        th, u = cols[:n], cols[n:]
        p = self.inputs(code)
        Ir, Ii = self.currents(t, p)
        c, s, cy, sy = self.geometry(th)
        w = self.frequencies(u)
        a, B, Cr, Ci = self.aB(c, s, cy, sy, p, Ir, Ii)
        vq = self._vq(a, B, w)
        R, L = p["R"], p["L"]
        rhs_u = []
        for k in range(n):
            terms = [-(w[k] * _s(_m(c[k], p["Er"][k]), _m(s[k], p["Ei"][k])))]
            for j in range(n):
                if j != k:
                    gr = _s(Cr[k][j], -_m(L[k][j], Ii[j], w[j]))
                    gi = _s(Ci[k][j], _m(L[k][j], Ir[j], w[j]))
                    re_gy = _s(_m(gr, cy[k][j]), -_m(gi, sy[k][j]))
                    terms.append(_m(w[j] - w[k], re_gy))
                if self.ramps:
                    wj = w0 + w[j]
                    hr = _s(_m(R[k][j], p["dIr"][j]), -_m(L[k][j], wj, p["dIi"][j]))
                    hi = _s(_m(R[k][j], p["dIi"][j]), _m(L[k][j], wj, p["dIr"][j]))
                    terms.append(_m(hr, sy[k][j]))
                    terms.append(_m(hi, cy[k][j]))
            D = _s(*terms)
            rhs_u.append(_s(_m(p["kp"][k], D), _m(p["ki"][k], vq[k])))
        du = _solve(self._loop_matrix(B, w, p["kp"]), rhs_u)
        return torch.stack(w + du, dim=1)

    # ------------------------------------------------------------------ maps
    def vq(self, th, w, t, code):
        """The q-axis voltages [V peak] on per-sample columns: angles ``th`` [rad], frequencies ``w`` [rad/s]."""
        return self._vq_with(th, w, t, self.inputs(code))

    def _vq_with(self, th, w, t, p):
        Ir, Ii = self.currents(t, p)
        c, s, cy, sy = self.geometry(th)
        a, B, _, _ = self.aB(c, s, cy, sy, p, Ir, Ii)
        return self._vq(a, B, w)

    def zeta(self, th, u, t, code):
        """zeta_k = u_k - kp_k vq_k [rad/s] on per-sample columns (docs/model.md: the PI integrator)."""
        p = self.inputs(code)
        vq = self._vq_with(th, self.frequencies(u), t, p)
        return [u[k] - p["kp"][k] * vq[k] for k in range(self.n)]

    def u_of_zeta(self, th, zeta, t, code, u=None):
        """Newton on the algebraic loop ``u = kp (a + B w(u)) + zeta`` on per-sample columns.

        Starts from ``u`` (default ``zeta``); stops when the largest step is below 1e-12 of the
        largest |u| (a few iterations: kp B is about 1e-2), at most 30.
        """
        n = self.n
        u = list(zeta) if u is None else list(u)
        p = self.inputs(code)
        Ir, Ii = self.currents(t, p)
        c, s, cy, sy = self.geometry(th)
        a, B, _, _ = self.aB(c, s, cy, sy, p, Ir, Ii)
        a = [ak if not isinstance(ak, float) else torch.full_like(u[0], ak) for ak in a]
        for _ in range(30):
            w = self.frequencies(u)
            vq = self._vq(a, B, w)
            g = [u[k] - p["kp"][k] * vq[k] - zeta[k] for k in range(n)]
            du = _solve(self._loop_matrix(B, w, p["kp"]), g)
            u = [u[k] - du[k] for k in range(n)]
            step = max(float(d.abs().max()) for d in du) if du[0].numel() else 0.0
            if not step > 1e-12 * max(1.0, max(float(v.abs().max()) for v in u)):
                break
        return u

    def jump(self, x: torch.Tensor, t: torch.Tensor, old: torch.Tensor, new: torch.Tensor) -> torch.Tensor:
        """The integration states ``x`` ``(batch, 2n)`` across a switch from columns ``old`` to ``new``: theta and
        zeta = u - kp vq are continuous."""
        n = self.n
        cols = x.T.contiguous()
        th, u = cols[:n], list(cols[n:])
        zeta = self.zeta(th, u, t, old)
        return torch.stack(list(th) + self.u_of_zeta(th, zeta, t, new, u), dim=1)
