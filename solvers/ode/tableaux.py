"""Explicit Runge-Kutta tableaux and one batched step.

A method is data (:class:`Tableau`); :func:`rk_step` takes one step of it for every sample of a
batch at once, each with its own step size.  Embedded pairs also return the local error
estimate (DOP853: its fifth- and third-order estimates, which
:func:`~solvers.ode.controller.error_norm` combines as Hairer's code does).  The first stage is passed in (``k1 = f(t, x)``), so FSAL methods evaluate the right-hand
side ``stages - 1`` times per step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

__all__ = ["Tableau", "DOPRI5", "TSIT5", "DOP853", "RK4", "METHODS", "embedded_pair", "rk_step"]


@dataclass(frozen=True)
class Tableau:
    """Butcher tableau of an explicit method.

    Attributes
    ----------
    name : str
    order : int
        Order of the propagated solution.
    c, a, b : tuple
        Nodes, lower-triangular coefficients (row ``i`` has ``i`` entries) and weights.
    b_err : tuple or None
        ``b - b_hat`` of the embedded method (None for fixed-step methods).
    fsal : bool
        The last stage is evaluated at the new point (first-same-as-last).
    b_err3 : tuple or None
        A second, lower-order error estimate, combined with the first in the error norm (DOP853's
        third-order one); None for an ordinary pair.
    """

    name: str
    order: int
    c: tuple[float, ...]
    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    b_err: tuple[float, ...] | None
    fsal: bool
    b_err3: tuple[float, ...] | None = None

    @property
    def stages(self) -> int:
        return len(self.c)

    @property
    def adaptive(self) -> bool:
        return self.b_err is not None


DOPRI5 = Tableau(
    name="dopri5",
    order=5,
    c=(0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0),
    a=(
        (),
        (1 / 5,),
        (3 / 40, 9 / 40),
        (44 / 45, -56 / 15, 32 / 9),
        (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
        (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
        (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
    ),
    b=(35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0),
    b_err=(
        35 / 384 - 5179 / 57600,
        0.0,
        500 / 1113 - 7571 / 16695,
        125 / 192 - 393 / 640,
        -2187 / 6784 + 92097 / 339200,
        11 / 84 - 187 / 2100,
        -1 / 40,
    ),
    fsal=True,
)

# Tsitouras (2011) 5(4), coefficients as in OrdinaryDiffEq.jl / torchode.
_T = {
    "c2": 0.161, "c3": 0.327, "c4": 0.9, "c5": 0.9800255409045097,
    "a21": 0.161,
    "a31": -0.008480655492356989, "a32": 0.335480655492357,
    "a41": 2.897153057105493, "a42": -6.359448489975075, "a43": 4.3622954328695815,
    "a51": 5.325864828439257, "a52": -11.748883564062828, "a53": 7.4955393428898365,
    "a54": -0.09249506636175525,
    "a61": 5.86145544294642, "a62": -12.92096931784711, "a63": 8.159367898576159,
    "a64": -0.071584973281401, "a65": -0.028269050394068383,
    "b1": 0.09646076681806523, "b2": 0.01, "b3": 0.4798896504144996, "b4": 1.379008574103742,
    "b5": -3.290069515436081, "b6": 2.324710524099774,
    "e1": -0.00178001105222577714, "e2": -0.0008164344596567469, "e3": 0.007880878010261995,
    "e4": -0.1447110071732629, "e5": 0.5823571654525552, "e6": -0.45808210592918697,
    "e7": 0.015151515151515152,
}
TSIT5 = Tableau(
    name="tsit5",
    order=5,
    c=(0.0, _T["c2"], _T["c3"], _T["c4"], _T["c5"], 1.0, 1.0),
    a=(
        (),
        (_T["a21"],),
        (_T["a31"], _T["a32"]),
        (_T["a41"], _T["a42"], _T["a43"]),
        (_T["a51"], _T["a52"], _T["a53"], _T["a54"]),
        (_T["a61"], _T["a62"], _T["a63"], _T["a64"], _T["a65"]),
        (_T["b1"], _T["b2"], _T["b3"], _T["b4"], _T["b5"], _T["b6"]),
    ),
    b=(_T["b1"], _T["b2"], _T["b3"], _T["b4"], _T["b5"], _T["b6"], 0.0),
    b_err=tuple(-_T[f"e{i}"] for i in range(1, 8)),
    fsal=True,
)

RK4 = Tableau(
    name="rk4",
    order=4,
    c=(0.0, 0.5, 0.5, 1.0),
    a=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
    b=(1 / 6, 1 / 3, 1 / 3, 1 / 6),
    b_err=None,
    fsal=False,
)

# Dormand and Prince's 8(5,3) pair as Hairer's DOP853 gives it (Hairer, Norsett & Wanner, Solving ODEs I,
# II.10; the coefficients as scipy.integrate's DOP853 transcribes them): 12 stages, then the new point's
# derivative as a 13th (first-same-as-last, weight 0); two error estimates, of orders 5 and 3.  At the tight
# tolerances of basin-stability runs (1e-8) it takes 2.3-3.1 times fewer steps than DOPRI5.
DOP853 = Tableau(
    name="dop853",
    order=8,
    c=(0.0, 0.05260015195876773, 0.0789002279381516, 0.1183503419072274, 0.2816496580927726, 0.3333333333333333, 0.25, 0.3076923076923077, 0.6512820512820513, 0.6, 0.8571428571428571, 1.0, 1.0),
    a=(
        (),
        (0.05260015195876773,),
        (0.0197250569845379, 0.0591751709536137),
        (0.02958758547680685, 0.0, 0.08876275643042054),
        (0.2413651341592667, 0.0, -0.8845494793282861, 0.924834003261792),
        (0.037037037037037035, 0.0, 0.0, 0.17082860872947386, 0.12546768756682242),
        (0.037109375, 0.0, 0.0, 0.17025221101954405, 0.06021653898045596, -0.017578125),
        (0.03709200011850479, 0.0, 0.0, 0.17038392571223998, 0.10726203044637328, -0.015319437748624402, 0.008273789163814023),
        (0.6241109587160757, 0.0, 0.0, -3.3608926294469414, -0.868219346841726, 27.59209969944671, 20.154067550477894, -43.48988418106996),
        (0.47766253643826434, 0.0, 0.0, -2.4881146199716677, -0.590290826836843, 21.230051448181193, 15.279233632882423, -33.28821096898486, -0.020331201708508627),
        (-0.9371424300859873, 0.0, 0.0, 5.186372428844064, 1.0914373489967295, -8.149787010746927, -18.52006565999696, 22.739487099350505, 2.4936055526796523, -3.0467644718982196),
        (2.273310147516538, 0.0, 0.0, -10.53449546673725, -2.0008720582248625, -17.9589318631188, 27.94888452941996, -2.8589982771350235, -8.87285693353063, 12.360567175794303, 0.6433927460157636),
        (0.054293734116568765, 0.0, 0.0, 0.0, 0.0, 4.450312892752409, 1.8915178993145003, -5.801203960010585, 0.3111643669578199, -0.1521609496625161, 0.20136540080403034, 0.04471061572777259),
    ),
    b=(0.054293734116568765, 0.0, 0.0, 0.0, 0.0, 4.450312892752409, 1.8915178993145003, -5.801203960010585, 0.3111643669578199, -0.1521609496625161, 0.20136540080403034, 0.04471061572777259, 0.0),
    b_err=(0.01312004499419488, 0.0, 0.0, 0.0, 0.0, -1.2251564463762044, -0.4957589496572502, 1.6643771824549864, -0.35032884874997366, 0.3341791187130175, 0.08192320648511571, -0.022355307863886294, 0.0),
    b_err3=(-0.18980075407240762, 0.0, 0.0, 0.0, 0.0, 4.450312892752409, 1.8915178993145003, -5.801203960010585, -0.4226823213237919, -0.1521609496625161, 0.20136540080403034, 0.02265179219836082, 0.0),
    fsal=True,
)


METHODS = {m.name: m for m in (DOPRI5, TSIT5, DOP853, RK4)}


def embedded_pair(method: str) -> Tableau:
    """The embedded pair ``method`` names (``"dopri5"``, ``"tsit5"``, ``"dop853"``); ValueError for another name."""
    tab = METHODS.get(method)
    if tab is None or not tab.adaptive:
        pairs = sorted(m for m, t in METHODS.items() if t.adaptive)
        raise ValueError(f"method must be an embedded pair, one of {pairs}, got {method!r}")
    return tab


def _combine(coeffs, ks) -> torch.Tensor | None:
    acc = None
    for a, k in zip(coeffs, ks):
        if a == 0.0:
            continue
        acc = k * a if acc is None else acc.add_(k, alpha=a)
    return acc


def rk_step(
    tab: Tableau,
    f: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    t: torch.Tensor,
    x: torch.Tensor,
    h: torch.Tensor,
    k1: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
    """One step of ``tab`` for every sample.

    Parameters
    ----------
    tab : Tableau
    f : callable
        ``f(t, x)`` batched right-hand side.
    t : torch.Tensor, shape (batch,)
        Current times [s].
    x : torch.Tensor, shape (batch, n)
        Current states.
    h : torch.Tensor, shape (batch,)
        Step sizes [s] (positive: the integrator always runs forward in its own time).
    k1 : torch.Tensor, shape (batch, n)
        ``f(t, x)``.

    Returns
    -------
    x_new : torch.Tensor, shape (batch, n)
    err : torch.Tensor, tuple or None
        Local error estimate ``x_new - x_hat`` (None for fixed-step methods); with ``b_err3``,
        the pair of estimates.
    f_new : torch.Tensor or None
        ``f(t + h, x_new)`` for FSAL methods, else None.
    """
    hc = h.unsqueeze(1)
    ks = [k1]
    for i in range(1, tab.stages):
        inc = _combine(tab.a[i], ks)
        xi = x if inc is None else torch.addcmul(x, hc, inc)
        if tab.fsal and i == tab.stages - 1:
            x_new = xi
        ks.append(f(t + tab.c[i] * h, xi))
    if not tab.fsal:
        x_new = torch.addcmul(x, hc, _combine(tab.b, ks))
    err = None
    if tab.b_err is not None:
        err = _combine(tab.b_err, ks) * hc
        if tab.b_err3 is not None:
            err = (err, _combine(tab.b_err3, ks) * hc)
    f_new = ks[-1] if tab.fsal else None
    return x_new, err, f_new
