"""The surrogate's file: one ``torch.save`` dict of tensors and JSON strings, nothing pickled.

Layout: ``format`` (:data:`FILE_FORMAT`), ``format_version``, ``metadata`` (JSON), ``history``
(JSON), ``checksum`` (SHA-256 over the metadata and every tensor), ``tensors`` (the
ensemble's weights, :meth:`surrogate.ensemble.MLPEnsemble.tensors`) and ``screen_tensors`` (the
screen's, empty without one; described by ``metadata["screen"]``, :mod:`surrogate.screen`).  Files are written
atomically (:func:`surrogate.files.atomic_write`) and read with ``torch.load(...,
weights_only=True)``.  :meth:`StabilitySurrogate.save` and :meth:`StabilitySurrogate.load` are
the public face of the two functions here.
"""

from __future__ import annotations

import copy
import hashlib
import importlib.metadata
import io
import json
import math
import os
import re
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .domain import n_network_inputs
from .ensemble import MLPEnsemble
from .files import atomic_write
from .cascade import Cascade
from .threshold import ThresholdResult, check_threshold
from .verify import as_margin

__all__ = ["save_model", "load_model", "read_model_file", "ModelFile", "describe_model", "package_version", "SystemMismatch", "FILE_FORMAT",
           "FILE_FORMAT_VERSION", "checksum"]

#: Value of the ``"format"`` entry that marks a saved surrogate.
FILE_FORMAT = "wpp-roa-surrogate"
#: Version 2 puts the training history inside the checksum, version 3 adds the screen (inside it too),
#: version 4 makes it a cascade of screens (:mod:`surrogate.cascade`); files of versions 1 to 3 are still read.
FILE_FORMAT_VERSION = 4
_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


class SystemMismatch(ValueError):
    """A model file trained for another system than the one given: ``saved`` and ``given`` fingerprints."""

    def __init__(self, message: str, saved: str | None, given: str | None) -> None:
        super().__init__(message)
        self.saved, self.given = saved, given


def package_version() -> str:
    """Installed version of ``wpp-roa``, or ``"unknown"`` when it is not installed."""
    try:
        return importlib.metadata.version("wpp-roa")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def save_model(est, path: str | os.PathLike) -> Path:
    """Write the fitted estimator ``est`` to ``path`` (its directory must exist), atomically."""
    est._check_fitted()
    path = Path(path)
    meta = dict(est.metadata_)
    meta["threshold"] = getattr(est, "threshold_", None)
    margin = getattr(est, "verify_margin_", None)
    meta["verify_margin"] = None if margin is None else list(as_margin(margin, "verify_margin_"))
    screen = getattr(est, "screen_", None)
    meta["screen"] = None if screen is None else screen.to_dict()
    meta["package_version"] = package_version()
    meta["saved_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    try:
        meta_json = json.dumps(meta, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"metadata_ must be JSON-able to save: {exc}") from None
    tensors = est.members_.tensors()
    screen_tensors = {} if screen is None else screen.tensors()
    history_json = json.dumps(getattr(est, "history_", {}))
    blob = {
        "format": FILE_FORMAT,
        "format_version": FILE_FORMAT_VERSION,
        "metadata": meta_json,
        "history": history_json,
        "checksum": checksum(tensors, meta_json, history_json, screen_tensors),
        "tensors": tensors,
        "screen_tensors": screen_tensors,
    }
    buf = io.BytesIO()  # serialise first: a full disk then fails in a plain write, an OSError naming the file
    torch.save(blob, buf)
    data = buf.getvalue()
    atomic_write(path, lambda fh: fh.write(data), make_parents=False)
    return path


@dataclass(frozen=True)
class ModelFile:
    """A model file read and checked (:func:`read_model_file`), not yet made a model.

    Attributes
    ----------
    path : Path
    metadata : dict
        What the model records: its system (``metadata["system"]``: fingerprint, description,
        recipe), domain, parameters, threshold, training results.
    tensors, screen_tensors : dict of str to Tensor
        The ensemble's and the screen's weights.
    history : dict
        The training history.
    """

    path: Path
    metadata: dict
    tensors: dict
    screen_tensors: dict
    history: dict


def read_model_file(path: str | os.PathLike) -> ModelFile:
    """Read and check a model file written by :func:`save_model`: header, version, checksum, fields.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the file is truncated, corrupt, not a surrogate file or of a newer format.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no surrogate file at {path}")
    bad = f"{path} is truncated or not a surrogate file"
    try:
        with warnings.catch_warnings():  # foreign pickles are refused below; no extra noise
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises RuntimeError, pickle.UnpicklingError, EOFError, ...
        if "weights_only" in str(exc) or "Unsupported global" in str(exc):
            raise ValueError(f"{bad} (it holds pickled Python objects, which are refused: only tensors are read)") from None
        first = _ANSI.sub("", str(exc)).strip().splitlines()
        raise ValueError(f"{bad} ({type(exc).__name__}: {first[0] if first else ''})") from None
    if not isinstance(blob, dict) or blob.get("format") != FILE_FORMAT:
        raise ValueError(f"{bad} (no {FILE_FORMAT!r} header)")
    version = blob.get("format_version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise ValueError(f"{bad} (format_version must be a positive integer, got {version!r})")
    if version > FILE_FORMAT_VERSION:
        raise ValueError(
            f"{path} has surrogate format version {version}, newer than this "
            f"package reads ({FILE_FORMAT_VERSION}); upgrade wpp-roa"
        )
    try:
        meta_json, tensors, history_json = blob["metadata"], blob["tensors"], blob.get("history", "{}")
        screen_tensors = blob["screen_tensors"] if version >= 3 else {}
        for name, d in (("tensors", tensors), ("screen_tensors", screen_tensors)):
            if not isinstance(d, dict) or not all(isinstance(t, torch.Tensor) for t in d.values()):
                raise TypeError(f"{name} must be a dict of tensors")
        meta = json.loads(meta_json)
        history = json.loads(history_json)
        ok = blob.get("checksum") == (checksum(tensors, meta_json, history_json, screen_tensors)
                                      if version >= 2 else checksum(tensors, meta_json))
    except Exception as exc:
        raise ValueError(f"{bad} ({type(exc).__name__}: {exc})") from None
    if not ok:
        raise ValueError(f"{bad} (checksum mismatch: the content is corrupt)")
    _check_fields(path, meta, _all_tensors(tensors, screen_tensors))
    return ModelFile(path, meta, tensors, screen_tensors, history)


def load_model(cls, source: str | os.PathLike | ModelFile, system=None, out_of_domain: str = "warn"):
    """A model of class ``cls`` from a file written by :func:`save_model`, or from one already read
    (:func:`read_model_file`); see :meth:`StabilitySurrogate.load`.

    The saved ``out_of_domain`` setting is not restored: a loaded model uses ``out_of_domain``
    (default the class default, "warn") unless the caller says otherwise.
    """
    if out_of_domain not in ("warn", "raise", "ignore"):
        raise ValueError(f"out_of_domain must be one of ('warn', 'raise', 'ignore'), got {out_of_domain!r}")
    file = source if isinstance(source, ModelFile) else read_model_file(source)
    path, tensors, screen_tensors = file.path, file.tensors, file.screen_tensors
    meta, history = copy.deepcopy(file.metadata), copy.deepcopy(file.history)  # the record stays as read

    saved_fp = (meta.get("system") or {}).get("fingerprint")
    if system is not None:
        fp = getattr(system, "fingerprint", None)
        if saved_fp is None:
            warnings.warn(
                f"{path} records no system fingerprint; cannot check that it belongs to {system!r}",
                stacklevel=3,
            )
        elif fp != saved_fp:
            raise SystemMismatch(
                f"{path} was trained for system fingerprint {saved_fp}, but the given system "
                f"has fingerprint {fp}", saved_fp, fp
            )
    try:
        known = cls._get_param_names()
        params = {k: v for k, v in meta["params"].items() if k in known and k not in ("system", "out_of_domain")}
        params["out_of_domain"] = out_of_domain
        if system is None:  # keep the box, names and units that came from the system
            dom = meta["domain"]
            params.update(lower=dom["lower"], upper=dom["upper"], names=dom["names"], units=dom["units"])
        for k in ("hidden", "names", "units"):
            if params.get(k) is not None:
                params[k] = tuple(params[k])
        est = cls(system=system, **params)
        est._check_params()
        est._resolve_domain()
        if saved_fp is not None and system is None:
            est.fingerprint_ = saved_fp
        if est.lower_.tolist() != meta["domain"]["lower"] or est.upper_.tolist() != meta["domain"]["upper"]:
            raise ValueError(f"{path}: the domain box of the given system differs from the saved one")
        est.members_ = MLPEnsemble.from_tensors(tensors, meta["architecture"]["activation"])
        n_in = n_network_inputs(est.n_inputs_, len(est.periodic_), est.fourier_)
        if est.members_.n_in != n_in:  # files without "fourier" have none, as their networks
            raise ValueError(f"{path}: the networks take {est.members_.n_in} inputs, but the domain, periodic "
                             f"coordinates and Fourier octaves ({est.fourier_}) make {n_in}")
        est.history_ = history
        est.metadata_ = meta
        est.n_fits_ = int(meta.get("training", {}).get("n_fits", 1))
        est.threshold_ = meta.get("threshold")
        margin = meta.get("verify_margin")  # a number in files written before the two sides
        est.verify_margin_ = None if margin is None else as_margin(margin)
        cal = meta.get("calibration")
        est.calibration_ = ThresholdResult(**cal) if cal else None
        est.screen_ = _screen(path, meta.get("screen"), screen_tensors, est)
    except (KeyError, TypeError) as exc:  # a field of the right checksum but the wrong shape
        raise ValueError(f"{path}: a model field is missing or malformed ({type(exc).__name__}: {exc})") from None
    return est


def _check_fields(path, meta, tensors) -> None:
    """Every field a model needs, checked after the checksum: a consistent file may still be wrong."""
    where = f"{path}:"
    if not isinstance(meta, dict):
        raise ValueError(f"{where} metadata must be a JSON object")
    for key in ("params", "domain", "architecture"):
        if not isinstance(meta.get(key), dict):
            raise ValueError(f"{where} metadata has no {key!r} table")
    dom = meta["domain"]
    for key in ("lower", "upper"):
        v = dom.get(key)
        if not isinstance(v, list) or not v or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v):
            raise ValueError(f"{where} domain.{key} must be a list of finite numbers, got {v!r}")
    if len(dom["lower"]) != len(dom["upper"]) or any(a >= b for a, b in zip(dom["lower"], dom["upper"])):
        raise ValueError(f"{where} domain.lower must lie below domain.upper, entry by entry")
    for key, check, what in (
            ("threshold", check_threshold, "a number in [0, 1] (or just above 1: nothing stable)"),
            ("verify_margin", as_margin, "a number >= 0, a pair [below, above] of them")):
        v = meta.get(key)
        if v is not None:
            try:
                check(v)
            except ValueError:
                raise ValueError(f"{where} {key} must be {what} or null, got {v!r}") from None
    for name, t in tensors.items():
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise ValueError(f"{where} weights {name!r} hold NaN or infinite values")


def describe_model(est) -> dict:
    """The metadata entries that describe the fitted estimator ``est`` (everything but training results)."""
    sys_ = est.system
    system = None
    if sys_ is not None:
        describe = sys_.describe() if hasattr(sys_, "describe") else None
        system = {"fingerprint": getattr(sys_, "fingerprint", None), "describe": describe,
                  "recipe": getattr(sys_, "recipe", None)}
    elif getattr(est, "metadata_", {}).get("system") is not None:
        system = est.metadata_["system"]
    params = {k: v for k, v in est.get_params(deep=False).items() if k != "system"}
    for k in ("lower", "upper"):
        if params[k] is not None:
            params[k] = np.asarray(params[k], dtype=np.float64).tolist()
    for k in ("names", "units", "hidden"):
        if params[k] is not None:
            params[k] = list(params[k])
    if params.get("periodic") is not None:  # JSON keys are strings: the checked form, {"index": period}
        params["periodic"] = {str(k): v for k, v in est.periodic_.items()}
    params["fourier"] = int(getattr(est, "fourier_", 0))  # what the networks were built for
    ens = est.members_
    return {
        "package_version": package_version(),
        "system": system,
        "domain": {
            "names": list(est.names_),
            "units": list(est.units_),
            "lower": est.lower_.tolist(),
            "upper": est.upper_.tolist(),
        },
        "horizon": est.horizon,
        "kind": est.kind,
        "params": params,
        "architecture": {
            "n_in": ens.n_in,
            "hidden": list(ens.hidden),
            "n_members": ens.n_members,
            "activation": ens.activation,
            "n_parameters": sum(p.numel() for p in ens.parameters()),
            "input_scaling": "affine, domain box -> [-1, 1]" + (
                f"; periodic coordinates {sorted(est.periodic_)} as sine and cosine of their phase"
                if getattr(est, "periodic_", None) else "") + (
                f"; the system's integration state after a {est.lookahead_[0]:g} s look ahead "
                f"({est.lookahead_[1]} RK4 steps) in place of the point"
                if getattr(est, "lookahead_", None) else "") + (
                f"; Fourier features, {est.fourier_} octaves" if getattr(est, "fourier_", 0) else ""),
        },
    }


def _all_tensors(tensors: dict, screen_tensors: dict) -> dict:
    """The ensemble's and the screen's tensors under one set of names (the screen's prefixed)."""
    return {**tensors, **{f"screen.{k}": v for k, v in screen_tensors.items()}}


def _screen(path, meta, tensors: dict, est) -> Cascade | None:
    """The saved cascade of screens, None where the file has none (a lone screen of a version-3 file is a
    cascade of it); a screen of 0 steps must take the plain point's inputs, a later one the model's
    look-ahead state, short of the whole look ahead (checked where the system is given)."""
    if meta is None:
        if tensors:
            raise ValueError(f"{path}: screen weights without a screen description")
        return None
    try:
        cascade = Cascade.from_parts(meta, tensors)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: the screen is malformed ({type(exc).__name__}: {exc})") from None
    plain = n_network_inputs(est.n_features_in_, len(est.periodic_))
    total = est._inputs().total if est.lookahead_ is not None and est.system is not None else None
    for scr in cascade.screens:
        if scr.steps and est.lookahead_ is None:
            raise ValueError(f"{path}: a screen reads the state after {scr.steps} look-ahead steps, but the model "
                             "has no look ahead")
        n_in = plain if not scr.steps else est.n_inputs_
        if scr.members.n_in != n_in:
            raise ValueError(f"{path}: the screen of {scr.steps} look-ahead steps takes {scr.members.n_in} inputs, "
                             f"but its inputs give {n_in}")
        if scr.steps and total is not None and scr.steps >= total:
            raise ValueError(f"{path}: a screen reads the state after {scr.steps} look-ahead steps, not short of the "
                             f"model's {total}")
    return cascade


def checksum(tensors: dict[str, torch.Tensor], meta_json: str, history_json: str | None = None,
             screen_tensors: dict[str, torch.Tensor] | None = None) -> str:
    """The SHA-256 a model file records of its contents (its metadata JSON, its history JSON where it has
    one, and every tensor by name), which :func:`load_model` checks: a file changed by hand and given
    this checksum again is read as the changed model.

    ``screen_tensors`` are a file's screens' tensors (``blob["screen_tensors"]``), summed with the
    ensemble's under their names in the cascade."""
    if screen_tensors:
        tensors = _all_tensors(tensors, screen_tensors)
    h = hashlib.sha256(meta_json.encode())
    if history_json is not None:
        h.update(b"\0history\0" + history_json.encode())
    for k in sorted(tensors):
        h.update(k.encode())
        h.update(tensors[k].detach().contiguous().numpy().tobytes())
    return h.hexdigest()
