"""The surrogate's file: one ``torch.save`` dict of tensors and JSON strings, nothing pickled.

Layout: ``format`` (:data:`FILE_FORMAT`), ``format_version``, ``metadata`` (JSON), ``history``
(JSON), ``checksum`` (SHA-256 over the metadata and every tensor) and ``tensors`` (the
ensemble's weights, :meth:`surrogate.ensemble.MLPEnsemble.tensors`).  Files are written
atomically (:func:`surrogate.files.atomic_write`) and read with ``torch.load(...,
weights_only=True)``.  :meth:`StabilitySurrogate.save` and :meth:`StabilitySurrogate.load` are
the public face of the two functions here.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from .ensemble import MLPEnsemble
from .files import atomic_write
from .threshold import ThresholdResult

__all__ = ["save_model", "load_model", "describe_model", "package_version", "FILE_FORMAT", "FILE_FORMAT_VERSION"]

#: Value of the ``"format"`` entry that marks a saved surrogate.
FILE_FORMAT = "wpp-roa-surrogate"
FILE_FORMAT_VERSION = 1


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
    meta["verify_margin"] = getattr(est, "verify_margin_", None)
    meta["package_version"] = package_version()
    meta["saved_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    try:
        meta_json = json.dumps(meta, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"metadata_ must be JSON-able to save: {exc}") from None
    tensors = est.members_.tensors()
    blob = {
        "format": FILE_FORMAT,
        "format_version": FILE_FORMAT_VERSION,
        "metadata": meta_json,
        "history": json.dumps(getattr(est, "history_", {})),
        "checksum": _checksum(tensors, meta_json),
        "tensors": tensors,
    }
    atomic_write(path, lambda fh: torch.save(blob, fh), make_parents=False)
    return path


def load_model(cls, path: str | os.PathLike, system=None):
    """Read a model written by :func:`save_model` as an instance of ``cls`` (see :meth:`StabilitySurrogate.load`)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no surrogate file at {path}")
    bad = f"{path} is truncated or not a surrogate file"
    try:
        with warnings.catch_warnings():  # foreign pickles are refused below; no extra noise
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises RuntimeError, pickle.UnpicklingError, EOFError, ...
        raise ValueError(f"{bad} ({type(exc).__name__}: {exc})") from None
    if not isinstance(blob, dict) or blob.get("format") != FILE_FORMAT:
        raise ValueError(f"{bad} (no {FILE_FORMAT!r} header)")
    if blob.get("format_version", 0) > FILE_FORMAT_VERSION:
        raise ValueError(
            f"{path} has surrogate format version {blob['format_version']}, newer than this "
            f"package reads ({FILE_FORMAT_VERSION}); upgrade wpp-roa"
        )
    try:
        meta_json, tensors = blob["metadata"], blob["tensors"]
        meta = json.loads(meta_json)
        history = json.loads(blob.get("history", "{}"))
        ok = blob.get("checksum") == _checksum(tensors, meta_json)
    except Exception as exc:
        raise ValueError(f"{bad} ({type(exc).__name__}: {exc})") from None
    if not ok:
        raise ValueError(f"{bad} (checksum mismatch: the content is corrupt)")

    saved_fp = (meta.get("system") or {}).get("fingerprint")
    if system is not None:
        fp = getattr(system, "fingerprint", None)
        if saved_fp is None:
            warnings.warn(
                f"{path} records no system fingerprint; cannot check that it belongs to {system!r}",
                stacklevel=3,
            )
        elif fp != saved_fp:
            raise ValueError(
                f"{path} was trained for system fingerprint {saved_fp}, but the given system "
                f"has fingerprint {fp}"
            )
    known = cls._get_param_names()
    params = {k: v for k, v in meta["params"].items() if k in known and k != "system"}
    if system is None:  # keep the box, names and units that came from the system
        dom = meta["domain"]
        params.update(lower=dom["lower"], upper=dom["upper"], names=dom["names"], units=dom["units"])
    for k in ("hidden", "names", "units"):
        if params.get(k) is not None:
            params[k] = tuple(params[k])
    est = cls(system=system, **params)
    est._resolve_domain()
    if saved_fp is not None and system is None:
        est.fingerprint_ = saved_fp
    if est.lower_.tolist() != meta["domain"]["lower"] or est.upper_.tolist() != meta["domain"]["upper"]:
        raise ValueError(f"{path}: the domain box of the given system differs from the saved one")
    est.members_ = MLPEnsemble.from_tensors(tensors, meta["architecture"]["activation"])
    est.history_ = history
    est.metadata_ = meta
    est.n_fits_ = int(meta.get("training", {}).get("n_fits", 1))
    est.threshold_ = meta.get("threshold")
    est.verify_margin_ = meta.get("verify_margin")
    cal = meta.get("calibration")
    est.calibration_ = ThresholdResult(**cal) if cal else None
    return est


def describe_model(est) -> dict:
    """The metadata entries that describe the fitted estimator ``est`` (everything but training results)."""
    sys_ = est.system
    system = None
    if sys_ is not None:
        describe = sys_.describe() if hasattr(sys_, "describe") else None
        system = {"fingerprint": getattr(sys_, "fingerprint", None), "describe": describe}
    elif getattr(est, "metadata_", {}).get("system") is not None:
        system = est.metadata_["system"]
    params = {k: v for k, v in est.get_params(deep=False).items() if k != "system"}
    for k in ("lower", "upper"):
        if params[k] is not None:
            params[k] = np.asarray(params[k], dtype=np.float64).tolist()
    for k in ("names", "units", "hidden"):
        if params[k] is not None:
            params[k] = list(params[k])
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
            "input_scaling": "affine, domain box -> [-1, 1]",
        },
    }


def _checksum(tensors: dict[str, torch.Tensor], meta_json: str) -> str:
    h = hashlib.sha256(meta_json.encode())
    for k in sorted(tensors):
        h.update(k.encode())
        h.update(tensors[k].detach().contiguous().numpy().tobytes())
    return h.hexdigest()
