"""A :class:`~surrogate.basin_model.BasinSurrogate` as one file: its weights and a JSON record.

The stability surrogate's file form (:mod:`surrogate.model_file`) with a header of its own: a dict of
tensors and JSON strings written atomically with ``torch.save`` and read with
``torch.load(..., weights_only=True)``, its contents checked by a SHA-256 checksum
(:func:`surrogate.model_file.checksum`).  The record holds the classes, the domain, the
parameters, the verification confidence, the training figures and the package version.
"""

from __future__ import annotations

import copy
import io
import json
import os
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from .domain import n_network_inputs
from .ensemble import MLPEnsemble
from .files import atomic_write
from .model_file import SystemMismatch, checksum, package_version

__all__ = ["save_basin_model", "load_basin_model", "is_basin_file", "BASIN_FORMAT"]

#: The header of a basin model file.
BASIN_FORMAT = "wpp-roa-basin-surrogate"
BASIN_FORMAT_VERSION = 1


def save_basin_model(est, path: str | os.PathLike) -> Path:
    """Write the fitted ``est`` to ``path`` (its directory must exist), atomically."""
    est._check_fitted()
    path = Path(path)
    params = {k: v for k, v in est.get_params(deep=False).items() if k != "system"}
    params["hidden"] = list(params["hidden"])
    for k in ("names", "units", "classes"):
        params[k] = None if params[k] is None else list(params[k])
    params["periodic"] = {str(k): float(v) for k, v in est.periodic_.items()}
    params["lower"], params["upper"] = est.lower_.tolist(), est.upper_.tolist()
    meta = {
        "classes": list(est.classes_),
        "domain": {"lower": est.lower_.tolist(), "upper": est.upper_.tolist(), "names": list(est.names_),
                   "units": list(est.units_)},
        "fingerprint": est.fingerprint_,
        "params": params,
        "activation": est.activation,
        "verify_confidence": est.verify_confidence_,
        "record": est.metadata_,
        "n_fits": est.n_fits_,
        "package_version": package_version(),
        "saved_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    try:
        meta_json = json.dumps(meta, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"metadata_ must be JSON-able to save: {exc}") from None
    tensors = est.members_.tensors()
    history_json = json.dumps(est.history_)
    blob = {"format": BASIN_FORMAT, "format_version": BASIN_FORMAT_VERSION, "metadata": meta_json,
            "history": history_json, "checksum": checksum(tensors, meta_json, history_json), "tensors": tensors}
    buf = io.BytesIO()
    torch.save(blob, buf)
    data = buf.getvalue()
    atomic_write(path, lambda fh: fh.write(data), make_parents=False)
    return path


def is_basin_file(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a file with a basin model's header (its contents unchecked)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            blob = torch.load(Path(path), map_location="cpu", weights_only=True)
    except Exception:
        return False
    return isinstance(blob, dict) and blob.get("format") == BASIN_FORMAT


def load_basin_model(cls, path: str | os.PathLike, system=None, out_of_domain: str = "warn"):
    """The model of class ``cls`` in ``path``; see :meth:`BasinSurrogate.load`.

    Raises
    ------
    FileNotFoundError
        If there is no file.
    ValueError
        If the file is truncated, corrupt or not a basin model; :class:`SystemMismatch` if ``system``
        is not the one it was trained for.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no basin model file at {path}")
    bad = f"{path} is truncated or not a basin model file"
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ValueError(f"{bad} ({type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc) else ''})") from None
    if not isinstance(blob, dict) or blob.get("format") != BASIN_FORMAT:
        raise ValueError(f"{bad} (no {BASIN_FORMAT!r} header)")
    if blob.get("format_version") != BASIN_FORMAT_VERSION:
        raise ValueError(f"{path} has basin model format version {blob.get('format_version')!r}; this package "
                         f"reads {BASIN_FORMAT_VERSION}")
    try:
        meta_json, history_json, tensors = blob["metadata"], blob["history"], blob["tensors"]
        ok = blob.get("checksum") == checksum(tensors, meta_json, history_json)
        meta, history = json.loads(meta_json), json.loads(history_json)
    except Exception as exc:
        raise ValueError(f"{bad} ({type(exc).__name__}: {exc})") from None
    if not ok:
        raise ValueError(f"{bad} (checksum mismatch: the content is corrupt)")
    saved = meta.get("fingerprint")
    if system is not None and saved is not None and getattr(system, "fingerprint", None) != saved:
        raise SystemMismatch(f"{path} was trained for system fingerprint {saved}, but the given system has "
                             f"fingerprint {getattr(system, 'fingerprint', None)}", saved,
                             getattr(system, "fingerprint", None))
    try:
        params = dict(meta["params"], out_of_domain=out_of_domain)
        params["hidden"] = tuple(params["hidden"])
        est = cls(system=system, **params)
        est._check_params()
        est._resolve_domain()
        est.fingerprint_ = saved
        if est.lower_.tolist() != meta["domain"]["lower"] or est.upper_.tolist() != meta["domain"]["upper"]:
            raise ValueError(f"{path}: the domain box of the given system differs from the saved one")
        est.classes_ = tuple(meta["classes"])
        est.members_ = MLPEnsemble.from_tensors(tensors, meta["activation"])
        n_in = n_network_inputs(est.n_features_in_, len(est.periodic_), est.fourier_)
        if est.members_.n_in != n_in or est.members_.n_out != len(est.classes_):
            raise ValueError(f"{path}: the networks take {est.members_.n_in} inputs and give {est.members_.n_out} "
                             f"classes, where the model records {n_in} and {len(est.classes_)}")
        c = meta["verify_confidence"]
        est.verify_confidence_ = None if c is None else float(np.float64(c))
        est.metadata_ = copy.deepcopy(meta["record"])
        est.history_ = history
        est.n_fits_ = int(meta["n_fits"])
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{path}: a model field is missing or malformed ({type(exc).__name__}: {exc})") from None
    return est
