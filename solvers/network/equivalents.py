"""Machine equivalents: the strings of a plant kept as one aggregate or split into k ports.

A *string* (:mod:`solvers.network.description`, ``[[network.string]]``) is ``units`` identical turbines
aggregated per paper eq. 4 (currents x N, transformer R and L / N) behind an equivalent
collector cable; every string is its own converter port in the network's scan.  An asymmetric
plant (strings of different cable length or rating) is not one aggregate (paper, Sec. V): it
needs several machine equivalents.  Here a *group* of strings becomes one equivalent whose
converter is the sum of the group's converters (rating and currents add, the PLL data must be
the same) and whose port model is the power-consistent reduction of the group's ports:

- the group's converters are taken as coherent (one PLL angle) with currents in proportion to
  their ratings, ``i_s = a_s i_g`` with ``a_s = imax_s / sum imax`` over the group;
- the equivalent's voltage is the rating-weighted mean ``v_g = sum a_s v_s`` of the members'
  terminal voltages, so ``sum v_s conj(i_s) = v_g conj(i_g)`` (the power is kept).

With ``T`` the ``(n_ports, k)`` matrix of the weights (``T[s, g] = a_s``; a converter port that
is not a string is a group of its own with weight 1) the reduced scan is ``T^T Z(f) T`` and the
open-circuit voltages ``T^T E``: a congruence, so symmetry and passivity are kept, and being
linear it commutes with the fit of paper eq. 8.  For identical strings it is exactly eq. 4 (two
strings of N/2 turbines with cables Z_c in parallel give the transformer / N and Z_c / 2).  The
reduction is exact for the steady state when the members' currents are proportional to their
ratings; the dynamics of one equivalent are those of a coherent group.

The state dimension of a case with k string equivalents and m other converters is
``2 (k + m)``.
"""

from __future__ import annotations

import numpy as np

from ..plant.parts import CaseError

__all__ = ["group_ports", "reduction_matrix", "merged_converters"]

_PLL_KEYS = ("kp", "ki", "wmax")


def group_ports(desc, equivalents=None, diag_impedance=None) -> list[list[int]]:
    """Partition the description's ports into machine equivalents.

    Parameters
    ----------
    desc : solvers.network.description.NetworkDescription
    equivalents : None, "each", "one", int or list of list of str
        ``None`` or ``"each"``: every string its own equivalent; ``"one"``: all strings one
        aggregate; an int ``k``: ``k`` equivalents of strings with similar electrical distance
        (sorted by ``|Z_ss(f0)|``, split into ``k`` contiguous groups of near-equal size);
        a list of lists of string names: those groups (every string in exactly one).
        Converter ports that are not strings are always their own group.
    diag_impedance : array_like, shape (n_ports,), optional
        ``|Z_ss(f0)|`` [Ohm] of each port, needed for an int ``equivalents``.

    Returns
    -------
    list of list of int
        Port indices of each group; strings' groups first (in order of their first member),
        then the other converter ports in order.

    Raises
    ------
    CaseError
        For an unknown mode, a k outside 1..(number of strings), an unknown or repeated string
        name, or a string left out.
    """
    strings = [k for k, p in enumerate(desc.ports) if p.string]
    others = [[k] for k, p in enumerate(desc.ports) if not p.string]
    names = {desc.ports[k].name: k for k in strings}
    e = equivalents
    if e is None or e == "each":
        groups = [[k] for k in strings]
    elif e == "one":
        groups = [strings] if strings else []
    elif isinstance(e, (int, np.integer)) and not isinstance(e, bool):
        if not 1 <= int(e) <= len(strings):
            raise CaseError(f"network.equivalents = {e}: must lie in 1..{len(strings)} (the number of strings)")
        if diag_impedance is None:
            raise CaseError("network.equivalents as a number needs the port impedances")
        d = np.asarray(diag_impedance, dtype=np.float64)
        order = sorted(strings, key=lambda k: (d[k], k))
        groups = [sorted(int(v) for v in g) for g in np.array_split(np.array(order), int(e))]
        groups.sort(key=min)
    elif isinstance(e, list) and all(isinstance(g, list) for g in e):
        groups, used = [], set()
        for g in e:
            if not g:
                raise CaseError("network.equivalents: a group must name at least one string")
            idx = []
            for nm in g:
                if nm not in names:
                    raise CaseError(f"network.equivalents: {nm!r} is not a string of the network "
                                    f"(strings: {', '.join(names) or 'none'})")
                if nm in used:
                    raise CaseError(f"network.equivalents: string {nm!r} is in two groups")
                used.add(nm)
                idx.append(names[nm])
            groups.append(sorted(idx))
        left = [nm for nm in names if nm not in used]
        if left:
            raise CaseError(f"network.equivalents: string(s) {left} are in no group")
        groups.sort(key=min)
    else:
        raise CaseError(f"network.equivalents must be 'each', 'one', a number of equivalents or a list of "
                        f"groups of string names, got {e!r}")
    return groups + others


def reduction_matrix(desc, groups) -> np.ndarray:
    """The ``(n_ports, k)`` weights ``T[s, g] = imax_s / sum imax`` of the groups (module docstring)."""
    T = np.zeros((desc.n_ports, len(groups)))
    for g, members in enumerate(groups):
        imax = np.array([desc.ports[k].converter["imax"] for k in members], dtype=np.float64)
        if np.any(imax <= 0):
            k = members[int(np.argmax(imax <= 0))]
            raise CaseError(f"converter {desc.ports[k].name!r}: imax must be positive, got {imax.min():g}")
        T[members, g] = imax / imax.sum()
    return T


def merged_converters(desc, groups) -> list[dict]:
    """One converter table per group: ``name`` (members joined by '+'), the common PLL data, summed currents.

    Raises
    ------
    CaseError
        If the members' ``kp``, ``ki`` or ``wmax`` differ.
    """
    out = []
    for members in groups:
        ps = [desc.ports[k] for k in members]
        first = ps[0].converter
        for p in ps[1:]:
            for key in _PLL_KEYS:
                if not np.isclose(p.converter[key], first[key], rtol=1e-12, atol=0.0):
                    raise CaseError(f"strings {ps[0].name!r} and {p.name!r} cannot be one equivalent: "
                                    f"their {key} differ ({first[key]:g} and {p.converter[key]:g})")
        c = {"name": "+".join(p.name for p in ps)}
        c.update({key: float(first[key]) for key in _PLL_KEYS})
        for key in ("imax", "id", "iq"):
            c[key] = float(sum(p.converter[key] for p in ps)) if len(ps) > 1 else float(first[key])
        out.append(c)
    return out
