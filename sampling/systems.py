"""Saved surrogates and the solver: the system a model belongs to, and a labeller to check it.

A model saved by :meth:`surrogate.StabilitySurrogate.save` records the system it was trained for
(``metadata["system"] = {"fingerprint", "describe", "recipe"}``; a plant's ``recipe`` says which
system of which case it is) and how its labels were made (``metadata["kind"]``, ``metadata["horizon"]``).  These
helpers rebuild the system from that record and make the matching solver labelling, so a caller
(the ``roa slice`` command, a notebook) can check a learned set with
:func:`surrogate.find_islands` without the surrogate knowing any solver.
"""

from __future__ import annotations

import numpy as np

from solvers import (
    CaseError, PlantCase, PlantSystem, fault_scenario, labeller, lyapunov_ellipsoid, post_fault_system, resolve_case,
    system_from_recipe,
)
from solvers.faults.scenario import POST_FAULT_THETA_HALFWIDTH
from solvers.region.labels import KINDS

from .defaults import SYSTEMS

__all__ = ["system_for_model", "system_for_case", "label_setting", "labeller_for_model", "load_with_labeller",
           "LABEL_KINDS", "SYSTEMS"]

LABEL_KINDS = KINDS  # the label kinds are solvers.region.labels.KINDS


def system_for_case(case: PlantCase, system: str = "pre-fault", *, engine: str | None = None):
    """The plant system ``system`` of ``case`` and its initial region A_ini.

    Parameters
    ----------
    case : PlantCase
    system : {"pre-fault", "post-fault"}
        ``"pre-fault"``: :class:`solvers.PlantSystem` of the case; ``"post-fault"``: the
        post-fault plant of :func:`solvers.fault_scenario` (what ``roa train --system post-fault``
        trains and ``roa cct`` classifies with).
    engine : {"fused", "elementwise", "compiled"}, optional
        The plant's engine (:class:`solvers.PlantSystem`; default ``WPP_ROA_RHS``, else "fused").

    Returns
    -------
    system : PlantSystem
    ellipsoid : Ellipsoid
        ``lyapunov_ellipsoid(system, level=case.level)``.

    Raises
    ------
    ValueError
        For an unknown ``system``; a :class:`~solvers.CaseError` naming ``fault`` for
        ``"post-fault"`` on a case without a ``[fault]`` table.
    """
    if system not in SYSTEMS:
        raise ValueError(f"system must be one of {SYSTEMS}, got {system!r}")
    if system == "post-fault":
        sc = fault_scenario(case, engine=engine)
        return sc.post_fault, sc.ellipsoid
    plant = PlantSystem(case, engine=engine)
    return plant, lyapunov_ellipsoid(plant, level=case.level)


def _candidates(case):
    """The systems a model of ``case`` can have been trained for, built one at a time: steady, then post-fault.

    Only for model files that record no recipe (written before recipes were): the post-fault plant
    comes in the case's own domain and in the wider one of :func:`solvers.fault_scenario`
    (``roa train --system post-fault``).
    """
    yield PlantSystem(case)
    if getattr(case, "fault", None) is not None:
        yield post_fault_system(case)
        if case.theta_halfwidth != POST_FAULT_THETA_HALFWIDTH:
            yield post_fault_system(case, theta_halfwidth=POST_FAULT_THETA_HALFWIDTH)


def _checked(system, saved_fp: str | None, source: str):
    if saved_fp is not None and system.fingerprint != saved_fp:
        raise CaseError(f"the model was trained for system fingerprint {saved_fp}, but {source} gives "
                        f"{system.fingerprint}; pass the right --case")
    return system


def _match(case, saved_fp: str | None, source: str):
    systems = []
    for s in _candidates(case):  # the first that matches: each costs an equilibrium solve
        if saved_fp is None or s.fingerprint == saved_fp:
            return s
        systems.append(s)
    got = ", ".join(s.fingerprint for s in systems)
    raise CaseError(
        f"the model was trained for system fingerprint {saved_fp}, but case {source} gives {got} "
        f"(steady{', post-fault' if len(systems) > 1 else ''}); pass the right --case"
    )


def system_for_model(metadata: dict, case: str | None = None):
    """The plant system a saved model belongs to, or None when it records no plant.

    The model's recipe (``metadata["system"]["recipe"]``, :attr:`solvers.PlantSystem.recipe`:
    which system of which case) builds it; its fingerprint must be the recorded one.

    Parameters
    ----------
    metadata : dict
        The model's ``metadata_`` (or a :class:`surrogate.ModelFile`'s ``metadata``).
    case : str, optional
        ``"seed"`` or a case TOML path (:func:`solvers.resolve_case`): the recipe's system of this
        case instead of the recorded one.

    Raises
    ------
    CaseError
        If the case cannot be read or gives a system of another fingerprint.
    """
    recorded = (metadata or {}).get("system") or {}
    saved_fp = recorded.get("fingerprint")
    recipe = recorded.get("recipe")
    given = None if case is None else resolve_case(case)
    if recipe is not None:
        try:
            system = system_from_recipe(recipe, given)
        except CaseError as exc:
            raise CaseError(f"the model's recorded system cannot be built ({exc}); pass --case") from None
        return _checked(system, saved_fp, repr(case) if case is not None else "its recorded recipe")
    if given is not None:  # a file without a recipe: the systems of the given case, in turn
        return _match(given, saved_fp, repr(case))
    desc = recorded.get("describe") or {}
    if desc.get("kind") != "PlantSystem" or "case" not in desc:
        return None
    try:
        rebuilt = PlantCase.from_dict(desc["case"], source="the model's recorded case")
    except CaseError as exc:
        raise CaseError(f"the model's recorded case is invalid ({exc}); pass --case") from None
    return _match(rebuilt, saved_fp, "recorded in the model")


def label_setting(metadata: dict, kind: str | None = None, horizon: float | None = None) -> tuple[str, float | None]:
    """Label kind and horizon [s] to check a model with: the given ones, else its recorded ones.

    A model labelled some other way (``"forward"``, None) is checked with ``"tlroa"`` at its
    horizon when it records one, else with ``"roa"``.

    Raises
    ------
    ValueError
        For an unknown ``kind``, a ``"tlroa"`` check without a horizon, or a bad horizon.
    """
    meta = metadata or {}
    k = kind if kind is not None else meta.get("kind")
    h = horizon if horizon is not None else meta.get("horizon")
    if k not in LABEL_KINDS:
        if kind is not None:
            raise ValueError(f"kind must be one of {LABEL_KINDS}, got {kind!r}")
        k = "tlroa" if h is not None else "roa"
    if k == "tlroa" and h is None:
        raise ValueError("the model records no horizon for its 'tlroa' labels; pass horizon=... [s] to verify")
    if h is not None and not (np.isfinite(float(h)) and float(h) > 0):
        raise ValueError(f"horizon must be positive and finite, got {h!r}")
    return k, None if h is None else float(h)


def labeller_for_model(model, system, kind: str | None = None, horizon: float | None = None, **label_options):
    """:func:`solvers.labeller` of ``system`` with the label kind and horizon ``model`` records.

    Parameters
    ----------
    model : StabilitySurrogate, ModelFile or alike
        Its ``metadata_`` (a :class:`surrogate.ModelFile`: its ``metadata``) gives the defaults of
        ``kind`` and ``horizon`` (:func:`label_setting`).
    system : ODESystem
        The system to label with.
    kind, horizon : optional
        Override the recorded label kind and horizon [s] (for ``"roa"`` the ``roa_horizon``).
    **label_options
        Passed on to :func:`solvers.label` (``ellipsoid``, ``rtol``, ...).
    """
    recorded = {"kind": getattr(model, "kind", None), "horizon": getattr(model, "horizon", None)}
    recorded.update(getattr(model, "metadata_", None) or getattr(model, "metadata", None) or {})
    k, h = label_setting(recorded, kind, horizon)
    return labeller(system, kind=k, horizon=h, **label_options)


def load_with_labeller(path, case: str | None = None, **label_options):
    """A saved model loaded with its system and the labelling it was trained on (``label_fn_``).

    The file is read once: its recipe builds the system (:func:`system_for_model`).
    ``model.predict(z, verify=True)`` then labels the unsure points with the solver.  The
    initial region is the case's (``lyapunov_ellipsoid(system, level=case.level)``, as
    ``roa train`` labels) unless ``label_options`` names an ``ellipsoid``.

    Parameters
    ----------
    path : str, path-like or ModelFile
        The model file, or the file already read (:func:`surrogate.read_model_file`).
    case : str, optional
        ``"seed"`` or a case TOML path; default the case the model records
        (:func:`system_for_model`).
    **label_options
        Passed on to :func:`labeller_for_model` (``kind``, ``horizon``, ``rtol``, ...).

    Raises
    ------
    CaseError
        If the model records no plant case and none is given, or the case does not match.
    """
    from surrogate import ModelFile, StabilitySurrogate, read_model_file

    file = path if isinstance(path, ModelFile) else read_model_file(path)
    system = system_for_model(file.metadata, case)
    if system is None:
        raise CaseError(f"the model in {file.path} records no plant case; pass the case it was trained for")
    if "ellipsoid" not in label_options:
        level = getattr(getattr(system, "case", None), "level", None)
        label_options["ellipsoid"] = lyapunov_ellipsoid(system, **({} if level is None else {"level": level}))
    return StabilitySurrogate.load(file, system=system, label_fn=labeller_for_model(file, system, **label_options))
