"""Case files: a TOML that is either a port case or a network description, read into a :class:`PlantCase`.

This module sits above the plant and the network layers (docs/architecture.md): the plant's own
:meth:`PlantCase.from_dict` takes port matrices only, and a network description is reduced to
them here (:mod:`solvers.network.reduction`), so nothing below needs to know which form a file has.
"""

from __future__ import annotations

from pathlib import Path

from .network.reduction import case_dict_from_description, read_case_dict
from .network.scan import Scan
from .plant.case import PlantCase, seed_case
from .plant.parts import CaseError, is_description

__all__ = ["case_from_dict", "load_case", "load_network_case", "resolve_case"]


def case_from_dict(d: dict, source: str = "case") -> PlantCase:
    """Build and validate a case from its nested-dict (TOML) layout, port matrices or a network description.

    Parameters
    ----------
    d : dict
        The whole case (:meth:`PlantCase.to_dict`, or a ``[network]`` description with buses and
        elements, :mod:`solvers.network.description`).
    source : str
        Where it came from, for the error messages.

    Raises
    ------
    CaseError
        If a field is missing or invalid (named).
    """
    if isinstance(d, dict) and is_description(d.get("network")):  # reduce it to port matrices
        d = case_dict_from_description(d, source)
    return PlantCase.from_dict(d, source=source)


def load_case(path) -> PlantCase:
    """Read and validate a case from a TOML file (layout: :meth:`PlantCase.to_dict`, or a network
    description, :mod:`solvers.network.description`).

    Raises
    ------
    CaseError
        If the file is missing, is not TOML, or a field is missing or invalid (named).
    """
    return case_from_dict(read_case_dict(path), source=Path(path).name)



def load_network_case(path, equivalents=None, scan: Scan | None = None, warn: bool = True) -> PlantCase:
    """Read a case file with a network description, optionally with other equivalents or a measured scan.

    Parameters
    ----------
    path : path
        Case TOML file with a ``[network]`` description.
    equivalents : optional
        Overrides the file's ``[network] equivalents`` (:func:`solvers.network.equivalents.group_ports`).
    scan : Scan, optional
        Measured scan of the description's ports.
    warn : bool
        Warn where the fit band is not near-linear.
    """
    if scan is not None and not isinstance(scan, Scan):
        raise TypeError(f"scan must be a solvers.network.scan.Scan, got {type(scan).__name__} {scan!r}; read a CSV with "
                        "solvers.network.scan.read_scan_csv(path)")
    d = read_case_dict(path)
    name = Path(path).name
    if not is_description(d.get("network")):
        raise CaseError(f"{name}: [network] is not a network description (it has no buses, grid or elements)")
    return PlantCase.from_dict(case_dict_from_description(d, name, equivalents=equivalents, scan=scan, warn=warn),
                               source=name)


def resolve_case(spec) -> PlantCase:
    """A case from its name or file: ``"seed"`` gives :func:`seed_case`, anything else is read
    as a TOML path with :func:`load_case`.

    Raises
    ------
    CaseError
        If ``spec`` is neither ``"seed"`` nor an existing file, or the file is not a valid case.
    """
    if spec == "seed":
        return seed_case()
    p = Path(spec)
    if not p.exists():
        raise CaseError(f"case {str(spec)!r} is neither 'seed' nor an existing file")
    return load_case(p)
