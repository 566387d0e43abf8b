"""Every bad input gets a one-line error that names it; nothing is lost; no traceback from the CLI.

One table per entry point: API rows ``(id, call, exception, message fragment)``, CLI rows
``(id, argv builder, message fragment)``.  A new entry point joins by adding rows here.
"""

import errno
import json
import pickle
import tomllib
from pathlib import Path

import numpy as np
import pytest
import torch

import solvers
import solvers.faults.clearing
from roa_cli import run_main
from solvers.plant.case import CaseError, save_case, seed_case
from surrogate import StabilitySurrogate
from surrogate.threshold import conservative_threshold


def _toy():
    return solvers.ODESystem(lambda t, x: -x, 2, [0, 0], [-1, -1], [1, 1], name="toy")


def _write_case(tmp, mutate, name="case.toml"):
    p = tmp / name
    save_case(seed_case(), p)
    d = tomllib.loads(p.read_text())
    mutate(d)
    lines = []

    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    def table(header, t):
        lines.append(f"[{header}]")
        lines.extend(f"{k} = {value(v)}" for k, v in t.items() if not isinstance(v, dict))
        for k, v in t.items():
            if isinstance(v, dict):
                table(f"{header}.{k}", v)

    def rows(v):
        return isinstance(v, list) and v and isinstance(v[0], dict)

    lines.extend(f"{k} = {value(v)}" for k, v in d.items() if not isinstance(v, dict) and not rows(v))
    for k, v in d.items():
        if isinstance(v, dict):
            table(k, v)
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines.append(f"[[{k}]]")
                lines.extend(f"{kk} = {value(vv)}" for kk, vv in item.items())
    p.write_text("\n".join(lines) + "\n")
    return p


def _set(path, value):
    def mutate(d):
        t = d
        for k in path[:-1]:
            t = t[k]
        t[path[-1]] = value
    return mutate


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    sysm = _toy()
    rng = np.random.default_rng(0)
    z = rng.uniform(-1, 1, (64, 2))
    m = StabilitySurrogate(sysm, hidden=(4,), n_members=2, epochs=1, out_of_domain="ignore").fit(z, z[:, 0] > 0)
    return m.save(tmp_path_factory.mktemp("model") / "model.pt")


def _tampered(tmp, model_file, edit):
    """A copy of the model file with ``edit(blob, meta)`` applied and the checksum recomputed."""
    from surrogate import model_file as mf

    blob = torch.load(model_file, weights_only=True)
    meta = json.loads(blob["metadata"])
    edit(blob, meta)
    blob["metadata"] = json.dumps(meta, sort_keys=True)
    if isinstance(blob.get("format_version"), int) and blob["format_version"] >= 2:
        blob["checksum"] = mf.checksum(blob["tensors"], blob["metadata"], blob["history"])
    else:
        blob["checksum"] = mf.checksum(blob["tensors"], blob["metadata"])
    p = tmp / "tampered.pt"
    torch.save(blob, p)
    return p


class _Evil:
    def __reduce__(self):
        return (print, ("pwned",))


# ---------------------------------------------------------------------- API rows
API = [
    ("ODESystem f wrong shape", lambda tmp, mf: solvers.label(
        solvers.ODESystem(lambda t, x: -x[:, :1], 2, [0, 0], [-1, -1], [1, 1]), np.zeros((3, 2)), kind="roa"),
     ValueError, "must return a tensor of x's shape"),
    ("ODESystem f wrong dtype", lambda tmp, mf: solvers.label(
        solvers.ODESystem(lambda t, x: (-x).float(), 2, [0, 0], [-1, -1], [1, 1]), np.zeros((3, 2)), kind="roa"),
     ValueError, "dtype torch.float64"),
    ("ODESystem dim", lambda tmp, mf: solvers.ODESystem(lambda t, x: x, 0, [], [], []), ValueError, "dim must be"),
    ("label chunk -1", lambda tmp, mf: solvers.label(_toy(), np.zeros((3, 2)), chunk=-1), ValueError, "chunk must be a positive integer"),
    ("label chunk 0", lambda tmp, mf: solvers.label_details(_toy(), np.zeros((3, 2)), chunk=0), ValueError, "chunk"),
    ("label along text", lambda tmp, mf: solvers.label_details(_toy(), np.zeros((3, 2)), along="0.1"), ValueError,
     "along must be a sequence of times [s], got '0.1'"),
    ("surrogate lookahead 0", lambda tmp, mf: StabilitySurrogate(solvers.seed_system(), lookahead=0.0).fit(
        np.zeros((2, 4)), [True, False]), ValueError, "lookahead must be a duration [s] > 0 or None, got 0.0"),
    ("surrogate lookahead without system", lambda tmp, mf: StabilitySurrogate(
        lower=[-1, -1], upper=[1, 1], lookahead=0.3).fit(np.zeros((2, 2)), [True, False]), ValueError,
     "lookahead needs the system whose flow it follows"),
    ("lookahead duration negative", lambda tmp, mf: solvers.seed_system().lookahead_state(np.zeros((1, 4)), -0.3, 20),
     ValueError, "lookahead duration [s] must be positive, got -0.3"),
    ("lookahead steps 2.5", lambda tmp, mf: solvers.seed_system().lookahead_state(np.zeros((1, 4)), 0.3, 2.5),
     ValueError, "lookahead steps must be a positive integer, got 2.5"),
    ("learner along negative", lambda tmp, mf: __import__("sampling").ActiveLearner(_toy(), along=(0.1, -1.0)),
     ValueError, "along times [s] must be positive, got -1.0"),
    ("learner patience negative", lambda tmp, mf: __import__("sampling").ActiveLearner(_toy(), patience=-1),
     ValueError, "patience must be an integer >= 0 or None"),
    ("learner horizon text", lambda tmp, mf: __import__("sampling").ActiveLearner(_toy(), horizon="2"),
     ValueError, "horizon [s] must be a number, got '2'"),
    ("learner batch 2.5", lambda tmp, mf: __import__("sampling").ActiveLearner(_toy(), kind="roa").run(
        label_budget=100, batch_size=2.5), ValueError, "batch_size must be a positive integer, got 2.5"),
    ("label horizon text", lambda tmp, mf: solvers.label(_toy(), np.zeros((3, 2)), horizon="2"), ValueError, "horizon [s] must be a number"),
    ("label roa_horizon with tlroa", lambda tmp, mf: solvers.label(_toy(), np.zeros((3, 2)), roa_horizon=5.0), ValueError,
     "roa_horizon (5.0) is the horizon of kind 'roa'"),
    ("label roa horizons disagree", lambda tmp, mf: solvers.label(_toy(), np.zeros((3, 2)), horizon=4.0, kind="roa",
     roa_horizon=5.0), ValueError, "horizon (4.0) and roa_horizon (5.0) disagree"),
    ("label roa_horizon -1", lambda tmp, mf: solvers.label(_toy(), np.zeros((3, 2)), kind="roa", roa_horizon=-1.0), ValueError, "roa_horizon [s] must be positive"),
    ("label kind", lambda tmp, mf: solvers.label(_toy(), np.zeros((3, 2)), kind="x"), ValueError, "kind must be one of"),
    ("case kp = true", lambda tmp, mf: solvers.load_case(_write_case(tmp, lambda d: d["converter"][0].update(kp=True))),
     CaseError, "kp must be a number, got True"),
    ("case kp numeric string", lambda tmp, mf: solvers.load_case(_write_case(tmp, lambda d: d["converter"][0].update(kp="0.025"))),
     CaseError, "kp must be a number, got '0.025'"),
    ("case R entry string", lambda tmp, mf: solvers.load_case(_write_case(tmp, lambda d: d["network"]["R"][0].__setitem__(0, "1"))),
     CaseError, "network.R must be a numeric 2 x 2 matrix"),
    ("case binary file", lambda tmp, mf: (tmp / "b.toml").write_bytes(b"\xff\xfe\x00\x01" * 10) and solvers.load_case(tmp / "b.toml"),
     CaseError, "is not UTF-8 text"),
    ("case /dev/zero", lambda tmp, mf: solvers.resolve_case("/dev/zero"), CaseError, "larger than"),
    ("case one converter", lambda tmp, mf: solvers.load_case(_write_case(tmp, lambda d: d["converter"].pop())),
     CaseError, "network.R is 2 x 2 (2 ports) but 1 [[converter]]"),
    ("case missing", lambda tmp, mf: solvers.resolve_case(str(tmp / "nope.toml")), CaseError, "neither 'seed' nor an existing file"),
    ("fault retained_voltage string", lambda tmp, mf: solvers.load_case(_write_case(tmp, _set(("fault", "retained_voltage"), "0.5"))),
     CaseError, "fault.retained_voltage must be a number"),
    ("fault retained_voltage 1", lambda tmp, mf: solvers.load_case(_write_case(tmp, _set(("fault", "retained_voltage"), 1.0))),
     CaseError, "fault.retained_voltage must lie in [0, 1)"),
    ("fault frt_gain bool", lambda tmp, mf: solvers.load_case(_write_case(tmp, _set(("fault", "frt_gain"), True))),
     CaseError, "fault.frt_gain must be a number"),
    ("fault frt_gain negative", lambda tmp, mf: solvers.load_case(_write_case(tmp, _set(("fault", "frt_gain"), -1.0))),
     CaseError, "fault.frt_gain must not be negative"),
    ("fault retained_voltage with explicit network and currents",
     lambda tmp, mf: solvers.load_case(_write_case(tmp, _set(("fault", "retained_voltage"), 0.5))),
     CaseError, "fault.network, fault.id, fault.iq cannot be given with them"),
    ("fault ramp longer than the horizon", lambda tmp, mf: solvers.faults.clearing.clearing_outcomes(
        solvers.fault_scenario(solvers.load_case(_write_case(tmp, _set(("fault", "ramp_rate"), [2.0, 0.0])))), [0.1]),
     ValueError, "before the roa horizon of 10 s"),
    ("fault vector nested", lambda tmp, mf: solvers.load_case(_write_case(tmp, _set(("fault", "iq_post"), [[0.0], [1.0]]))),
     CaseError, "fault.iq_post must be a flat list of numbers, got a nested list"),
    ("clearing_windows t_max bool", lambda tmp, mf: solvers.faults.clearing.clearing_windows(seed_case(), True, 0.01),
     ValueError, "t_max must be a number [s], got True"),
    ("predict threshold 2", lambda tmp, mf: StabilitySurrogate.load(mf).predict(np.zeros((1, 2)), threshold=2.0),
     ValueError, "threshold must be a probability cut in [0, 1]"),
    ("clearing_windows grid too fine", lambda tmp, mf: solvers.faults.clearing.clearing_windows(seed_case(), 1.2, 1e-6),
     ValueError, "is 1,200,001 post-fault simulations, more than 1,000,001"),
    ("slice grid too large", lambda tmp, mf: __import__("surrogate.slices", fromlist=["x"]).slice_grid(
        np.zeros(4), np.ones(4), [1, 1, 1, 1], 2.0, resolution=100000), ValueError, "more than 10,000,000"),
    ("clearing_windows executor string", lambda tmp, mf: solvers.faults.clearing.clearing_windows(seed_case(), 0.1, 0.05,
     executor="dask=2"), TypeError, "build one with sampling.executors.open_executor('dask=2')"),
    ("clearing_windows points_per_pass string", lambda tmp, mf: solvers.faults.clearing.clearing_windows(
        seed_case(), 0.1, 0.05, points_per_pass="3"), ValueError, "points_per_pass must be a positive integer, got '3'"),
    ("load_network_case scan path", lambda tmp, mf: __import__("solvers.case_files", fromlist=["x"]).load_network_case(
        Path(__file__).resolve().parents[1] / "cases" / "seed_network.toml", scan="file.csv"), TypeError,
     "scan must be a solvers.network.scan.Scan, got str 'file.csv'"),
    ("fault-on samples too many", lambda tmp, mf: solvers.faults.clearing.fault_on_samples(seed_case(), 1e7), ValueError,
     "fault-on samples at 1 ms"),
    ("fault_scenario no fault", lambda tmp, mf: solvers.fault_scenario(seed_case().with_(fault=None)), CaseError, "has no [fault] table"),
    ("fault_scenario not a case", lambda tmp, mf: solvers.fault_scenario("seed"), TypeError, "case must be a PlantCase"),
    ("clearing_windows t_max", lambda tmp, mf: solvers.faults.clearing.clearing_windows(seed_case(), 0.0, 0.01), ValueError, "t_max must be positive"),
    ("clearing_windows resolution", lambda tmp, mf: solvers.faults.clearing.clearing_windows(seed_case(), 0.1, 0.5), ValueError, "must not exceed t_max"),
    ("clearing_windows not a case", lambda tmp, mf: solvers.faults.clearing.clearing_windows(3, 0.1, 0.01), TypeError, "clearing_windows needs a PlantCase"),
    ("load truncated", lambda tmp, mf: (tmp / "t.pt").write_bytes(Path(mf).read_bytes()[:200]) and StabilitySurrogate.load(tmp / "t.pt"),
     ValueError, "is truncated or not a surrogate file"),
    ("load pickle", lambda tmp, mf: (tmp / "p.pt").write_bytes(pickle.dumps(_Evil())) and StabilitySurrogate.load(tmp / "p.pt"),
     ValueError, "pickled Python objects, which are refused"),
    ("load threshold string", lambda tmp, mf: StabilitySurrogate.load(_tampered(tmp, mf, lambda b, m: m.update(threshold="high"))),
     ValueError, "threshold must be a number in [0, 1]"),
    ("load threshold NaN", lambda tmp, mf: StabilitySurrogate.load(_tampered(tmp, mf, lambda b, m: m.update(threshold=float("nan")))),
     ValueError, "threshold must be a number in [0, 1]"),
    ("load threshold 1.5", lambda tmp, mf: StabilitySurrogate.load(_tampered(tmp, mf, lambda b, m: m.update(threshold=1.5))),
     ValueError, "threshold must be a number in [0, 1]"),
    ("load verify_margin triple", lambda tmp, mf: StabilitySurrogate.load(_tampered(tmp, mf, lambda b, m: m.update(verify_margin=[0.1, 0.2, 0.3]))),
     ValueError, "verify_margin must be a number >= 0, a pair [below, above]"),
    ("load verify_margin negative", lambda tmp, mf: StabilitySurrogate.load(_tampered(tmp, mf, lambda b, m: m.update(verify_margin=[0.1, -0.2]))),
     ValueError, "verify_margin must be a number >= 0, a pair [below, above]"),
    ("load format_version string", lambda tmp, mf: StabilitySurrogate.load(_tampered(tmp, mf, lambda b, m: b.update(format_version="2"))),
     ValueError, "format_version must be a positive integer"),
    ("load format_version 99", lambda tmp, mf: StabilitySurrogate.load(_tampered(tmp, mf, lambda b, m: b.update(format_version=99))),
     ValueError, "newer than this package reads"),
    ("load NaN weights", lambda tmp, mf: StabilitySurrogate.load(_tampered(
        tmp, mf, lambda b, m: next(iter(b["tensors"].values())).fill_(float("nan")))), ValueError, "hold NaN"),
    ("load history edited", lambda tmp, mf: (lambda b: (b.update(history=json.dumps({"x": 1})), torch.save(b, tmp / "h.pt"),
                                                        StabilitySurrogate.load(tmp / "h.pt")))(torch.load(mf, weights_only=True)),
     ValueError, "checksum mismatch"),
    ("load calibration malformed", lambda tmp, mf: StabilitySurrogate.load(_tampered(tmp, mf, lambda b, m: m.update(calibration={"x": 1}))),
     ValueError, "a model field is missing or malformed"),
    ("load no domain", lambda tmp, mf: StabilitySurrogate.load(_tampered(tmp, mf, lambda b, m: m.pop("domain"))),
     ValueError, "metadata has no 'domain' table"),
    ("load out_of_domain", lambda tmp, mf: StabilitySurrogate.load(mf, out_of_domain="loud"), ValueError, "out_of_domain must be one of"),
    ("conservative_threshold p > 1", lambda tmp, mf: conservative_threshold([0.2, 1.5], [0, 1]), ValueError, "p must hold finite probabilities"),
    ("conservative_threshold no unstable", lambda tmp, mf: conservative_threshold([0.2, 0.9], [1, 1]), ValueError, "y has no unstable point"),
    ("conservative_threshold target", lambda tmp, mf: conservative_threshold([0.2, 0.9], [0, 1], 2.0), ValueError, "max_false_stable must lie in [0, 1]"),
    ("PlantFamily empty", lambda tmp, mf: solvers.PlantFamily([]), ValueError, "a plant family needs at least one member"),
    ("PlantFamily other system", lambda tmp, mf: solvers.PlantFamily([_toy()]), TypeError,
     "member 0: a family's members are PlantSystems, got ODESystem"),
    ("clearing_windows_many other system", lambda tmp, mf: solvers.clearing_windows_many([seed_case()], 1.2, 0.01),
     TypeError, "scenario 0: clearing_windows_many takes plant fault scenarios"),
    ("clearing_windows_many step", lambda tmp, mf: solvers.clearing_windows_many([], 1.2, 0.01, step=0), ValueError,
     "step must be positive"),
    ("study unknown field", lambda tmp, mf: solvers.study(_study(tmp, "converter.gain")),
     ValueError, "the case has no 'gain' here"),
    ("study negative gain", lambda tmp, mf: solvers.study(_study(tmp, "converter.kp", "-1.0")), ValueError,
     "point 0 (converter.kp = -1): converter 'WT'.kp must be positive"),
    ("study file /dev/zero", lambda tmp, mf: solvers.load_study("/dev/zero"), ValueError, "larger than"),
    ("RideThroughProfile voltage 1", lambda tmp, mf: solvers.RideThroughProfile(1.0, 0.1), ValueError,
     "retained_voltage must be a number in [0, 1)"),
    ("ride_through max_scale", lambda tmp, mf: solvers.ride_through(seed_case(), solvers.RideThroughProfile(0.0, 0.1),
                                                                   max_scale=-1), ValueError, "max_scale [-] must be positive"),
    ("RideThroughProfile frt_gain -2", lambda tmp, mf: solvers.RideThroughProfile(0.0, 0.1, frt_gain=-2), ValueError,
     "frt_gain [-] must not be negative (0: no reactive current), got -2"),
    ("RideThroughProfile frt_gain NaN", lambda tmp, mf: solvers.RideThroughProfile(0.0, 0.1, frt_gain=float("nan")),
     ValueError, "frt_gain [-] must be finite, got nan"),
    ("RideThroughProfile frt_gain inf", lambda tmp, mf: solvers.RideThroughProfile(0.0, 0.1, frt_gain=float("inf")),
     ValueError, "frt_gain [-] must be finite, got inf"),
    ("RideThroughProfile frt_gain text", lambda tmp, mf: solvers.RideThroughProfile(0.0, 0.1, frt_gain="2"), ValueError,
     "frt_gain [-] must be a number, got '2'"),
    ("RideThroughProfile frt_gain bool", lambda tmp, mf: solvers.RideThroughProfile(0.0, 0.1, frt_gain=True), ValueError,
     "frt_gain [-] must be a number, got True"),
    ("RideThroughProfile steps 10**9", lambda tmp, mf: solvers.RideThroughProfile(0.0, 0.1, 0.1, steps=10**9), ValueError,
     "steps must be at most 1,000 (voltage steps of 0.1 % of the pre-fault voltage at most), got 1,000,000,000"),
    ("study ride_through frt_gain text", lambda tmp, mf: solvers.load_study(_study_text(
        tmp, '[ride_through]\nretained_voltage = 0.0\nduration = 0.1\nfrt_gain = "2"\n')), ValueError,
     "[ride_through]: frt_gain [-] must be a number, got '2'"),
    ("study ride_through frt_gain -2", lambda tmp, mf: solvers.load_study(_study_text(
        tmp, '[ride_through]\nretained_voltage = 0.0\nduration = 0.1\nfrt_gain = -2\n')), ValueError,
     "[ride_through]: frt_gain [-] must not be negative"),
    ("study ride_through steps 10**9", lambda tmp, mf: solvers.load_study(_study_text(
        tmp, '[ride_through]\nretained_voltage = 0.0\nduration = 0.1\nrecovery = 0.1\nsteps = 1000000000\n')),
     ValueError, "[ride_through]: steps must be at most 1,000"),
    ("study t_max true", lambda tmp, mf: solvers.load_study(_study_text(tmp, "[clearing]\nt_max = true\n")), ValueError,
     "[clearing]: t_max must be a number [s], got True"),
    ("study t_max text", lambda tmp, mf: solvers.load_study(_study_text(tmp, '[clearing]\nt_max = "0.9"\n')), ValueError,
     "[clearing]: t_max must be a number [s], got '0.9'"),
    ("study horizon true", lambda tmp, mf: solvers.load_study(_study_text(tmp, "[clearing]\nhorizon = true\n")),
     ValueError, "[clearing]: horizon must be a number [s], got True"),
    ("study vary n = 1", lambda tmp, mf: solvers.load_study(_study_text(
        tmp, "", '[[vary]]\nfield = "converter.kp"\nfrom = 0.01\nto = 0.05\nn = 1\n')), ValueError,
     "vary[0] (converter.kp): n = 1 would keep from (0.01) alone; a range from..to needs n >= 2"),
    ("study vary from = to", lambda tmp, mf: solvers.load_study(_study_text(
        tmp, "", '[[vary]]\nfield = "converter.kp"\nfrom = 0.01\nto = 0.01\nn = 3\n')), ValueError,
     "vary[0] (converter.kp): from and to are both 0.01, so its 3 values would be one value"),
    ("study duplicate values", lambda tmp, mf: solvers.load_study(_study_text(
        tmp, "", '[[vary]]\nfield = "converter.kp"\nvalues = [0.02, 0.03, 0.02, 0.03, 0.04]\n')), ValueError,
     "vary[0] (converter.kp): values repeat (0.02, 0.03), which would give repeated rows"),
    ("study sobol n = 7", lambda tmp, mf: solvers.load_study(_study_text(
        tmp, '[design]\nkind = "sobol"\nn = 7\n', '[[vary]]\nfield = "converter.kp"\nfrom = 0.01\nto = 0.05\n')),
     ValueError, "design.n = 7 is not a power of 2, where a scrambled Sobol design is balanced: take 8 (or 4)"),
    ("study case is the study file", lambda tmp, mf: solvers.load_study(_study_text(tmp, 'case = "study.toml"\n')),
     ValueError, "case 'study.toml' points at the study file itself"),
    ("study case is another study", lambda tmp, mf: _study_text(tmp, "", name="other.toml") and solvers.load_study(
        _study_text(tmp, 'case = "other.toml"\n')), ValueError, "case 'other.toml' is a study file (it has [[vary]])"),
    ("lyapunov_ellipsoid NaN Jacobian", lambda tmp, mf: solvers.lyapunov_ellipsoid(solvers.ODESystem(
        lambda t, x: torch.stack([torch.sqrt(x[:, 0] ** 2 + x[:, 1] ** 2) - x[:, 0], -x[:, 1]], 1), 2, [0, 0], [-1, -1],
        [1, 1], name="cone")), ValueError, "cone: the Jacobian of f at the equilibrium is not finite ([0, 0] = nan"),
]


def _study(tmp, field, values="0.02"):
    p = tmp / "study.toml"
    p.write_text(f'[[vary]]\nfield = "{field}"\nvalues = [{values}]\n')
    return p


def _study_text(tmp, head, vary='[[vary]]\nfield = "converter.kp"\nvalues = [0.02]\n', name="study.toml"):
    """A study file of the top-level keys and tables ``head`` and the ``[[vary]]`` tables ``vary``."""
    p = tmp / name
    p.write_text(head + vary)
    return p


@pytest.mark.parametrize("name, call, exc, fragment", API, ids=[r[0] for r in API])
def test_api_bad_input(name, call, exc, fragment, tmp_path, model_file):
    with pytest.raises(exc) as info:
        call(tmp_path, model_file)
    msg = str(info.value)
    assert fragment in msg, msg
    assert "\n" not in msg and "\x1b" not in msg, repr(msg)


# ---------------------------------------------------------------------- CLI rows
def _csv(tmp, text, name="p.csv", encoding="utf-8"):
    p = tmp / name
    p.write_bytes(text.encode(encoding))
    return p


def _npz_as_npy(tmp):
    np.savez(tmp / "a.npz", a=np.zeros((2, 2)))
    return (tmp / "a.npz").rename(tmp / "a.npy")


def _npy(tmp, arr):
    p = tmp / "p.npy"
    np.save(p, arr)
    return p


def _store(tmp):
    """A labelled-data store of one tlroa run (T = 2.25 s) of the seed case, as roa train writes it."""
    from sampling.store import LabelStore
    from sampling.systems import system_for_case

    system, _ = system_for_case(seed_case(), "pre-fault")
    rng = np.random.default_rng(0)
    with LabelStore(tmp / "labels.zarr", "run", fingerprint=system.fingerprint, dim=4,
                    attrs={"case": "seed", "system": "pre-fault", "kind": "tlroa", "horizon": 2.25}) as st:
        st.append(rng.uniform(-1, 1, (20, 4)), np.arange(20) % 2 == 0, kind="tlroa", horizon=2.25, source="uniform")
    return tmp / "labels.zarr"


CLI = [
    ("tlroa /dev/zero", lambda tmp, mf: ["tlroa", "--case", "/dev/zero", "--out", tmp / "o"], "larger than"),
    ("tlroa binary case", lambda tmp, mf: (tmp / "b.toml").write_bytes(b"\x00\xff" * 8) and ["tlroa", "--case", tmp / "b.toml", "--out", tmp / "o"],
     "is not UTF-8 text"),
    ("tlroa --seed -1", lambda tmp, mf: ["tlroa", "--seed", "-1", "--out", tmp / "o"], "--seed must be a non-negative integer"),
    ("tlroa --n-initial 0", lambda tmp, mf: ["tlroa", "--n-initial", "0", "--out", tmp / "o"], "--n-initial must be a positive integer"),
    ("tlroa --horizon 0", lambda tmp, mf: ["tlroa", "--horizon", "0", "--out", tmp / "o"], "--horizon must be a positive number"),
    ("train --test-points 0", lambda tmp, mf: ["train", "--test-points", "0", "--out", tmp / "o"], "--test-points must be a positive integer"),
    ("train --seed -1", lambda tmp, mf: ["train", "--seed", "-1", "--out", tmp / "o"], "--seed must be a non-negative integer"),
    ("train --out ''", lambda tmp, mf: ["train", "--out", ""], "--out must name a directory"),
    ("train --budget 0", lambda tmp, mf: ["train", "--budget", "0", "--out", tmp / "o"], "--budget must be a positive integer"),
    ("train kp = true", lambda tmp, mf: ["train", "--case", _write_case(tmp, lambda d: d["converter"][0].update(kp=True)), "--out", tmp / "o"],
     "kp must be a number, got True"),
    ("query BOM and a typo in row 1", lambda tmp, mf: ["query", mf, _csv(tmp, "\ufeff0.1,0.2\n0.3,O.4\n", encoding="utf-8")], "'O.4' is not a number"),
    ("query typo in the first row", lambda tmp, mf: ["query", mf, _csv(tmp, "0.1,0.2x\n0.3,0.4\n")], "line 1: '0.2x' is not a number"),
    ("query all-typo first row", lambda tmp, mf: ["query", mf, _csv(tmp, "O.1,O.2\n0.3,0.4\n")],
     "line 1: 'O.1,O.2' is neither numbers nor the header x1,x2"),
    ("query empty csv", lambda tmp, mf: ["query", mf, _csv(tmp, "")], "holds no points (empty or a header only)"),
    ("query header-only csv", lambda tmp, mf: ["query", mf, _csv(tmp, "x1,x2\n")], "holds no points"),
    ("query ; separated", lambda tmp, mf: ["query", mf, _csv(tmp, "0.1;0.2\n0.3;0.4\n")], "must be separated by commas"),
    ("query csv of 3 columns", lambda tmp, mf: ["query", mf, _csv(tmp, "0.1,0.2,0.3\n0.3,0.4,0.5\n")],
     "p.csv' has 3 columns (shape (2, 3)); the model's points have 2 (x1,x2)"),
    ("query 1_0", lambda tmp, mf: ["query", mf, _csv(tmp, "0.1,0.2\n1_0,0.4\n")], "line 2: '1_0' is not a number"),
    ("query ragged csv", lambda tmp, mf: ["query", mf, _csv(tmp, "0.1,0.2\n0.3\n")], "line 2 has 1 values"),
    ("query structured npy", lambda tmp, mf: ["query", mf, _npy(tmp, np.zeros(3, dtype=[("a", "f8"), ("b", "f8")]))], "plain numeric array"),
    ("query npy wrong dim", lambda tmp, mf: ["query", mf, _npy(tmp, np.zeros((3, 5)))], "5"),
    ("query --margin three", lambda tmp, mf: ["query", mf, _csv(tmp, "0,0\n"), "--verify", "--margin", "0.1", "0.2", "0.3"],
     "--margin takes one or two numbers >= 0"),
    ("query --margin negative", lambda tmp, mf: ["query", mf, _csv(tmp, "0,0\n"), "--verify", "--margin", "0.1", "-0.2"],
     "--margin takes one or two numbers >= 0"),
    ("query tampered model", lambda tmp, mf: ["query", _tampered(tmp, mf, lambda b, m: m.update(threshold="x")), _csv(tmp, "0,0\n")],
     "threshold must be a number"),
    ("query pickle model", lambda tmp, mf: (tmp / "e.pt").write_bytes(pickle.dumps(_Evil())) and ["query", tmp / "e.pt", _csv(tmp, "0,0\n")],
     "pickled Python objects"),
    ("query complex npy", lambda tmp, mf: ["query", mf, _npy(tmp, np.zeros((3, 2), complex))], "holds complex numbers"),
    ("query npz named npy", lambda tmp, mf: ["query", mf, _npz_as_npy(tmp)], "is an .npz archive"),
    ("train --roa-horizon with tlroa", lambda tmp, mf: ["train", "--roa-horizon", "5", "--out", tmp / "o"],
     "--roa-horizon is the label horizon of --kind roa"),
    ("train --roa-horizon 0", lambda tmp, mf: ["train", "--kind", "roa", "--roa-horizon", "0", "--out", tmp / "o"],
     "--roa-horizon must be a positive number of seconds"),
    ("train --run ''", lambda tmp, mf: ["train", "--run", "", "--out", tmp / "o"], "run name must be a plain non-empty name"),
    ("train --along -0.1", lambda tmp, mf: ["train", "--along=-0.1", "--out", tmp / "o"],
     "--along times must be positive and finite seconds"),
    ("train --along 25ms", lambda tmp, mf: ["train", "--along", "25ms", "--out", tmp / "o"],
     "--along must be 'auto', 'none' or comma-separated times in seconds"),
    ("train --batch-size 0", lambda tmp, mf: ["train", "--batch-size", "0", "--out", tmp / "o"],
     "--batch-size must be a positive integer"),
    ("train --replay 0", lambda tmp, mf: ["train", "--replay", "0", "--out", tmp / "o"], "--replay must be a positive number"),
    ("train --along 1e9", lambda tmp, mf: ["train", "--along", "0.1,1e9", "--out", tmp / "o"],
     "--along times must not exceed the label horizon (2.25 s, --horizon), got 1e+09 s"),
    ("train --along past --roa-horizon", lambda tmp, mf: ["train", "--kind", "roa", "--roa-horizon", "3", "--along", "4",
                                                        "--out", tmp / "o"],
     "--along times must not exceed the label horizon (3 s, --roa-horizon), got 4 s"),
    ("train --lookahead 1e9", lambda tmp, mf: ["train", "--lookahead", "1e9", "--out", tmp / "o"],
     "--lookahead must not exceed the label horizon (2.25 s, --horizon), got 1e+09 s"),
    ("train --lookahead past --horizon", lambda tmp, mf: ["train", "--horizon", "1", "--lookahead", "1.5", "--out", tmp / "o"],
     "--lookahead must not exceed the label horizon (1 s, --horizon), got 1.5 s"),
    ("train --replay 1e9", lambda tmp, mf: ["train", "--replay", "1e9", "--out", tmp / "o"],
     "--replay must not exceed --budget (20000), got 1e+09"),
    ("fit --lookahead soon", lambda tmp, mf: ["fit", tmp / "none.zarr", "--lookahead", "soon", "--out", tmp / "o"],
     "--lookahead must be 'auto', 'none' or a duration in seconds, got 'soon'"),
    ("fit --lookahead -1", lambda tmp, mf: ["fit", tmp / "none.zarr", "--lookahead=-1", "--out", tmp / "o"],
     "--lookahead must be a positive, finite duration in seconds, got '-1'"),
    ("fit --lookahead 1e9", lambda tmp, mf: ["fit", _store(tmp), "--lookahead", "1e9", "--out", tmp / "o"],
     "--lookahead must not exceed the label horizon (2.25 s, the run's tlroa labels), got 1e+09 s"),
    ("network /dev/zero", lambda tmp, mf: ["network", "/dev/zero", "--out", tmp / "n"], "larger than"),
    ("network --scan /dev/zero", lambda tmp, mf: ["network", Path(__file__).resolve().parents[1] / "cases" / "seed_network.toml",
                                                  "--scan", "/dev/zero", "--out", tmp / "n"], "scan file /dev/zero is larger than"),
    ("train --executor dask=tls", lambda tmp, mf: ["train", "--executor", "dask=tls://127.0.0.1:1", "--out", tmp / "o"],
     "needs TLS certificates"),
    ("train --store a file", lambda tmp, mf: (tmp / "f").write_text("x") and ["train", "--store", tmp / "f", "--out", tmp / "o"],
     "is a file, not a labelled-data store"),
    ("slice --resolution 100000", lambda tmp, mf: ["slice", mf, "--normal", "1,1", "--intercept", "0", "--resolution", "100000000",
                                                   "--no-verify", "--out", tmp / "s.png"], "more than 10,000,000"),
    ("slice --normal", lambda tmp, mf: ["slice", mf, "--normal", "a,b", "--intercept", "0", "--out", tmp / "s.png"], "--normal must be comma-separated"),
    ("slice --n-verify 0", lambda tmp, mf: ["slice", mf, "--normal", "1,1", "--intercept", "0", "--n-verify", "0", "--out", tmp / "s.png"],
     "--n-verify must be positive"),
    ("study missing file", lambda tmp, mf: ["study", tmp / "none.toml", "--out", tmp / "o"], "cannot read study file"),
    ("study unknown field", lambda tmp, mf: ["study", _study(tmp, "fault.ramp_rate"), "--out", tmp / "o"],
     "field 'fault.ramp_rate' holds 2 values: name one (fault.ramp_rate.WT)"),
]


@pytest.mark.parametrize("name, argv, fragment", CLI, ids=[r[0] for r in CLI])
def test_cli_bad_input(name, argv, fragment, tmp_path, model_file):
    rc, _, err = run_main(argv(tmp_path, model_file))
    assert rc == 2, err
    assert err.startswith("roa: error:") and err.strip().count("\n") == 0 and "Traceback" not in err, err
    assert fragment in err, err
    assert "\x1b" not in err


@pytest.mark.parametrize("value, seconds", [("none", None), ("auto", 0.3), ("0.5", 0.5)])
def test_fit_lookahead_values(tmp_path, value, seconds):
    """``roa fit --lookahead``: none, auto (roa train's 0.3 s) or a duration, recorded."""
    rc, _, err = run_main(["fit", _store(tmp_path), "--lookahead", value, "--epochs", "1", "--out", tmp_path / "m"])
    assert rc == 0, err
    assert json.loads((tmp_path / "m" / "metrics.json").read_text())["lookahead_s"] == seconds
    got = StabilitySurrogate.load(tmp_path / "m" / "model.pt", system=solvers.seed_system()).lookahead_
    assert (got if got is None else got[0]) == seconds
