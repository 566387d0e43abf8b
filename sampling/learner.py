"""The active-learning loop: label where the surrogate is unsure, retrain, repeat.

Round 0 labels an initial design: reverse-time runs from the initial region (their in-domain
samples are stable by construction, with their time-to-region) and a small uniform set labelled
by forward simulation; a validation set (uniform points and a band around the boundary) is
labelled once.  Each later round builds a candidate pool (scrambled Sobol over the domain plus
jittered points near the current decision boundary), scores it by the ensemble's uncertainty,
picks a batch that is both uncertain and spread out, labels it with the solver, adds adaptive
reverse-time runs where the boundary is covered thinly, and retrains with a warm start.  Every
finished round is checkpointed; a run started again on the same ``workdir`` resumes after the
last finished round.

Labels used counts every trajectory simulated for training: one per forward label and one
per reverse-time run.  Validation labels are counted separately.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from solvers import ODESystem, label_details, lyapunov_ellipsoid, reverse_time_tlroa
from solvers.labels import KINDS
from surrogate import StabilitySurrogate

from .acquisition import acquisition_scores, select_diverse
from .checkpoint import RoundStore
from .evaluation import TestSet, band_test_set, error_rates, uniform_test_set
from .pools import near_boundary, sobol_points, uniform_points
from .seeding import SurfaceSeeds

__all__ = ["ActiveLearner", "History", "uniform_baseline"]


def _progress(enabled: bool, total: int, desc: str, unit: str = "pt"):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, leave=False, unit=unit, dynamic_ncols=True)


@dataclass
class History:
    """Per-round record of an active-learning run (and of its uniform baseline, if any).

    Attributes
    ----------
    rounds : list of dict
        ``round``, ``labels_used``, ``n_points``, ``n_stable``, ``val_uniform`` and ``val_band``
        (accuracy and both error kinds), ``label_seconds``, ``train_seconds``,
        ``reverse_runs``.
    baseline : list of dict
        The same figures for a surrogate trained on uniform random points at the same label
        counts.
    stopped : str
        Why the loop ended.
    final_fit : bool
        Whether the longer final fit (``final_epochs``) has run; its record is the last round's.
    """

    rounds: list = field(default_factory=list)
    baseline: list = field(default_factory=list)
    stopped: str = ""
    final_fit: bool = False

    def to_dict(self) -> dict:
        return {"rounds": self.rounds, "baseline": self.baseline, "stopped": self.stopped,
                "final_fit": self.final_fit}

    @classmethod
    def from_dict(cls, d: dict) -> "History":
        return cls(list(d.get("rounds", [])), list(d.get("baseline", [])), d.get("stopped", ""),
                   bool(d.get("final_fit", False)))


class ActiveLearner:
    """Active learning of a system's stability region.

    Parameters
    ----------
    system : ODESystem
        The oracle's system (plant or user system).
    surrogate : StabilitySurrogate, optional
        An unfitted model with the hyperparameters to use (default: ``StabilitySurrogate(system)``).
    horizon : float
        TLRoA horizon T [s].
    kind : {"tlroa", "roa"}
        Which label to learn.
    seed : int
        The only source of randomness of the loop (rounds draw from ``(seed, round)``).
    workdir : path, optional
        Checkpoint directory; a run on a directory holding a checkpoint resumes from it.
    ellipsoid : solvers.Ellipsoid, optional
        Initial region (default ``lyapunov_ellipsoid(system)``).
    n_val, n_val_band : int
        Uniform and band validation points (labelled once, not counted in the budget).
    pool_size : int
        Sobol candidates per round.
    initial_fraction : float
        Share of the budget spent on the round-0 uniform design [-].
    reverse_fraction : float
        Share of the budget spent on reverse-time runs (round 0 and adaptive seeding) [-].
    acquisition : {"entropy", "mutual_information", "std"}
    patience : int
        Rounds without improvement of the band validation accuracy before stopping.
    min_improvement : float
        Smallest accuracy gain that counts as improvement [-].
    baseline : bool
        Also train a surrogate on uniform random points at the same label counts.
    baseline_every : int
        Evaluate the baseline every this many rounds (and at the last round).
    final_epochs : int, optional
        After the last round, continue training the model (warm start) for this many epochs on
        all the data; rounds use the template's ``epochs``.
    progress : bool
        Show progress bars (labelling, training).
    label_options : dict, optional
        Extra keyword arguments for :func:`solvers.label` (tolerances, method).
    """

    def __init__(
        self,
        system: ODESystem,
        surrogate: StabilitySurrogate | None = None,
        horizon: float = 2.25,
        kind: str = "tlroa",
        seed: int = 0,
        workdir=None,
        *,
        ellipsoid=None,
        n_val: int = 2000,
        n_val_band: int = 1000,
        pool_size: int = 20000,
        initial_fraction: float = 0.05,
        reverse_fraction: float = 0.0125,
        acquisition: str = "entropy",
        patience: int = 3,
        min_improvement: float = 1e-3,
        baseline: bool = False,
        baseline_every: int = 2,
        final_epochs: int | None = None,
        progress: bool = False,
        label_options: dict | None = None,
    ) -> None:
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        if not (np.isfinite(horizon) and horizon > 0):
            raise ValueError(f"horizon must be positive, got {horizon!r}")
        for nm, v in (("initial_fraction", initial_fraction), ("reverse_fraction", reverse_fraction)):
            if not 0 <= v < 1:
                raise ValueError(f"{nm} must lie in [0, 1), got {v}")
        if acquisition not in ("entropy", "mutual_information", "std"):
            raise ValueError(f"acquisition must be entropy, mutual_information or std, got {acquisition!r}")
        self.system = system
        self.template = surrogate if surrogate is not None else StabilitySurrogate(system)
        self.horizon = float(horizon)
        self.kind = kind
        self.seed = int(seed)
        self.workdir = None if workdir is None else Path(workdir)
        self.ellipsoid = ellipsoid if ellipsoid is not None else lyapunov_ellipsoid(system)
        self.n_val, self.n_val_band = int(n_val), int(n_val_band)
        self.pool_size = int(pool_size)
        self.initial_fraction = float(initial_fraction)
        self.reverse_fraction = float(reverse_fraction)
        self.acquisition = acquisition
        self.patience = int(patience)
        self.min_improvement = float(min_improvement)
        self.baseline = bool(baseline)
        if int(baseline_every) < 1:
            raise ValueError(f"baseline_every must be positive, got {baseline_every}")
        self.baseline_every = int(baseline_every)
        if final_epochs is not None and int(final_epochs) < 1:
            raise ValueError(f"final_epochs must be positive, got {final_epochs}")
        self.final_epochs = None if final_epochs is None else int(final_epochs)
        self.progress = bool(progress)
        self.label_options = dict(label_options or {})
        self.lower, self.upper = system.lower, system.upper
        self.scale = self.upper - self.lower

    # ------------------------------------------------------------------ oracle
    def _label(self, z: np.ndarray, desc: str = "labelling", show: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Solver labels and times-to-region, in chunks under a progress bar."""
        n = len(z)
        y = np.zeros(n, dtype=bool)
        s = np.full(n, np.inf)
        chunk = 5000
        with _progress(self.progress if show is None else show, n, desc) as bar:
            for a in range(0, n, chunk):
                r = label_details(self.system, z[a:a + chunk], self.horizon, self.kind,
                                  ellipsoid=self.ellipsoid, **self.label_options)
                y[a:a + chunk], s[a:a + chunk] = r.labels, r.time_to_region
                bar.update(len(r.labels))
        return y, s

    def label_fn(self, z):
        """``z -> bool labels`` with this learner's settings (for test sets and bisection; no bar)."""
        return self._label(np.asarray(z, dtype=np.float64), show=False)[0]

    def _reverse(self, s_dirs: np.ndarray, n_samples: int = 10):
        """Reverse-time runs from sphere directions.

        Returns the in-domain samples (stable by construction), the end points (NaN where a run
        has none) and, per run, its in-domain sample of largest reverse time (NaN if none): the
        point where the run last crosses the domain, where the classifier's uncertainty is read.
        """
        z_ini = self.ellipsoid.from_sphere(s_dirs)
        res = reverse_time_tlroa(self.system, self.horizon, initial=z_ini, ellipsoid=self.ellipsoid,
                                 n_samples=n_samples, seed=self.seed)
        pts = res.interior
        inside = self.system.in_domain(torch.as_tensor(pts)).numpy() if len(pts) else np.zeros(0, bool)
        dim = self.system.dim
        end = np.full((len(s_dirs), dim), np.nan)
        end[res.boundary_index] = res.boundary
        rep = np.full((len(s_dirs), dim), np.nan)
        run, s_rev = res.interior_index[inside], res.interior_time[inside]
        o = np.lexsort((s_rev, run))  # by run, then by reverse time
        last = np.r_[run[o][1:] != run[o][:-1], True] if len(o) else np.zeros(0, bool)
        rep[run[o][last]] = pts[inside][o][last]
        return pts[inside], end, rep

    def _seed_uncertainty(self, model, rep: np.ndarray) -> np.ndarray:
        """The model's uncertainty at each run's representative point (0 where it has none)."""
        unc = np.zeros(len(rep))
        ok = np.isfinite(rep).all(axis=1)
        if ok.any():
            unc[ok] = model.uncertainty(rep[ok], kind=self.acquisition, out_of_domain="ignore")
        return unc

    # ------------------------------------------------------------------ model
    def _new_model(self) -> StabilitySurrogate:
        m = StabilitySurrogate(**{**self.template.get_params(deep=False), "system": self.system,
                                  "horizon": self.horizon, "kind": self.kind})
        return m

    def _fit(self, model: StabilitySurrogate, z, y, warm: bool) -> float:
        t = time.perf_counter()
        with _progress(self.progress, 1, f"training ({len(z)} points)", unit="fit") as bar:
            model.fit(z, y, warm_start=warm)
            bar.update(1)
        return time.perf_counter() - t

    def _evaluate(self, model, sets: dict[str, TestSet]) -> dict:
        out = {}
        for name, ts in sets.items():
            out[name] = error_rates(model.predict(ts.z, threshold=0.5, out_of_domain="ignore"), ts.y)
        return out

    # ------------------------------------------------------------------ the loop
    def run(self, label_budget: int, batch_size: int = 500, max_rounds: int = 100):
        """Run (or resume) the loop until the budget is spent or validation stops improving.

        Parameters
        ----------
        label_budget : int
            Trajectories to simulate for training data (forward labels + reverse runs).
        batch_size : int
            Forward labels per round after round 0 (at most half the labels used so far, so
            the first rounds are smaller).
        max_rounds : int
            Upper bound on rounds.

        Returns
        -------
        (StabilitySurrogate, History)
        """
        label_budget, batch_size = int(label_budget), int(batch_size)
        if label_budget < 50:
            raise ValueError(f"label_budget must be at least 50, got {label_budget}")
        if batch_size < 1:
            raise ValueError(f"batch_size must be positive, got {batch_size}")
        store = RoundStore(self.workdir) if self.workdir is not None else None
        dim = self.system.dim
        seeds = SurfaceSeeds(dim, self.scale)

        if store is not None and store.exists():
            state, data, model_path = store.load()
            self._check_state(state, label_budget)
            z, y, src = data["z"], data["y"].astype(bool), data["source"]
            seeds.add(data["seed_s"], data["seed_end"], rep=data["seed_rep"])
            val = {k: TestSet(data[f"val_{k}_z"], data[f"val_{k}_y"].astype(bool), k, int(state["val_labels"][k]))
                   for k in ("uniform", "band")}
            model = StabilitySurrogate.load(model_path, system=self.system)
            model.set_params(**{k: v for k, v in self.template.get_params(deep=False).items() if k != "system"})
            model.set_params(horizon=self.horizon, kind=self.kind)
            history = History.from_dict(state["history"])
            used = int(state["labels_used"])
            rnd = int(state["round"])
            best, stale = float(state["best"]), int(state["stale"])
            base_z = data.get("base_z", np.zeros((0, dim)))
            base_y = data.get("base_y", np.zeros(0, bool)).astype(bool)
        else:
            rng = np.random.default_rng([self.seed, 0])
            # validation, labelled once
            val = {
                "uniform": uniform_test_set(self.label_fn, self.lower, self.upper, self.n_val, rng),
                "band": band_test_set(self.label_fn, self.lower, self.upper, self.n_val_band, rng),
            }
            # round 0: reverse-time runs + uniform design
            n_rev = max(8, int(self.reverse_fraction * label_budget / 2))
            n_uni = max(20, int(self.initial_fraction * label_budget))
            s_dirs = self.ellipsoid.to_sphere(self.ellipsoid.sample_surface(n_rev, seed=self.seed))
            rz, rend, rep = self._reverse(s_dirs)
            seeds.add(s_dirs, rend, rep=rep)
            uz = uniform_points(self.lower, self.upper, n_uni, rng)
            t = time.perf_counter()
            uy, _ = self._label(uz, "labelling (initial)")
            label_s = time.perf_counter() - t
            z = np.vstack([rz, uz])
            y = np.concatenate([np.ones(len(rz), bool), uy])
            src = np.concatenate([np.full(len(rz), 1, np.int8), np.zeros(len(uz), np.int8)])
            used = n_rev + n_uni
            model = self._new_model()
            train_s = self._fit(model, z, y, warm=False)
            history = History()
            base_z, base_y = np.zeros((0, dim)), np.zeros(0, bool)
            rec = self._record(0, used, z, y, model, val, label_s, train_s, n_rev)
            history.rounds.append(rec)
            rnd = 0
            best, stale = rec["val_band"]["accuracy"], 0
            if self.baseline:
                base_z, base_y = self._baseline_step(history, base_z, base_y, used, val, rnd)
            self._checkpoint(store, rnd, used, z, y, src, seeds, val, model, history, best, stale,
                             label_budget, base_z, base_y)

        while True:
            if used >= label_budget:
                history.stopped = (f"label budget of {label_budget} spent" if used == label_budget else
                                   f"the checkpoint had already used {used} labels, more than the budget of {label_budget}")
                break
            if stale >= self.patience:
                history.stopped = f"band validation accuracy did not improve for {self.patience} rounds"
                break
            if rnd >= max_rounds:
                history.stopped = f"max_rounds = {max_rounds} reached"
                break
            rnd += 1
            history.final_fit = False
            rng = np.random.default_rng([self.seed, rnd])
            left = label_budget - used
            n_seed_runs = min(left // 2, max(0, int(self.reverse_fraction * batch_size)))
            # early rounds are small: a batch never exceeds half the labels so far, so the model
            # is retrained often while it still learns a lot from each label
            n_fwd = min(left - n_seed_runs, batch_size, max(1, used // 2))
            t = time.perf_counter()
            # adaptive reverse-time seeding
            rz = np.zeros((0, dim))
            if n_seed_runs > 0 and len(seeds) >= 2:
                seeds.set_uncertainty(self._seed_uncertainty(model, seeds.rep))
                new_s = seeds.propose(n_seed_runs)
                if len(new_s):
                    rz, rend, rep = self._reverse(new_s)
                    seeds.add(new_s, rend, rep=rep)
                    n_seed_runs = len(new_s)
                else:
                    n_seed_runs = 0
            else:
                n_seed_runs = 0
            # acquisition over a fresh pool
            pool = sobol_points(self.lower, self.upper, self.pool_size, seed=int(rng.integers(2**31)))
            pool = np.vstack([pool, near_boundary(model, pool, self.pool_size // 2, rng)])
            score = acquisition_scores(model, pool, self.acquisition)
            top = np.argsort(-score)[: max(10 * n_fwd, 1)]
            zs = (pool[top] - self.lower) / self.scale * 2 - 1
            avoid = (z - self.lower) / self.scale * 2 - 1
            radius = 0.5 / max(n_fwd, 1) ** (1.0 / max(dim - 1, 1))
            pick = top[select_diverse(zs, score[top], n_fwd, radius, avoid=avoid)]
            nz = pool[pick]
            ny, _ = self._label(nz, f"labelling (round {rnd})")
            label_s = time.perf_counter() - t
            z = np.vstack([z, rz, nz])
            y = np.concatenate([y, np.ones(len(rz), bool), ny])
            src = np.concatenate([src, np.full(len(rz), 1, np.int8), np.full(len(nz), 2, np.int8)])
            used += n_seed_runs + len(nz)
            train_s = self._fit(model, z, y, warm=True)
            rec = self._record(rnd, used, z, y, model, val, label_s, train_s, n_seed_runs)
            history.rounds.append(rec)
            acc = rec["val_band"]["accuracy"]
            if acc > best + self.min_improvement:
                best, stale = acc, 0
            else:
                stale += 1
            last = used >= label_budget or stale >= self.patience or rnd >= max_rounds
            if self.baseline and (rnd % self.baseline_every == 0 or last):
                base_z, base_y = self._baseline_step(history, base_z, base_y, used, val, rnd)
            self._checkpoint(store, rnd, used, z, y, src, seeds, val, model, history, best, stale,
                             label_budget, base_z, base_y)
        if self.final_epochs is not None and not history.final_fit:
            epochs = model.epochs
            model.set_params(epochs=self.final_epochs)
            secs = self._fit(model, z, y, warm=True)
            model.set_params(epochs=epochs)
            history.final_fit = True
            rec = self._record(rnd, used, z, y, model, val, 0.0, secs, 0)
            rec["final_fit_epochs"] = self.final_epochs
            history.rounds.append(rec)
            self._checkpoint(store, rnd, used, z, y, src, seeds, val, model, history, best, stale,
                             label_budget, base_z, base_y)
        model.metadata_["active_learning"] = {"labels_used": used, "rounds": rnd, "stopped": history.stopped,
                                              "validation": history.rounds[-1]["val_uniform"],
                                              "validation_band": history.rounds[-1]["val_band"]}
        self.data_ = {"z": z, "y": y, "source": src}
        self.validation_ = val
        return model, history

    # ------------------------------------------------------------------ pieces
    def _record(self, rnd, used, z, y, model, val, label_s, train_s, n_rev) -> dict:
        ev = self._evaluate(model, val)
        return {
            "round": rnd,
            "labels_used": int(used),
            "n_points": int(len(z)),
            "n_stable": int(y.sum()),
            "val_uniform": ev["uniform"],
            "val_band": ev["band"],
            "label_seconds": round(label_s, 3),
            "train_seconds": round(train_s, 3),
            "reverse_runs": int(n_rev),
        }

    def _baseline_step(self, history, base_z, base_y, used, val, rnd):
        """Uniform random labels up to ``used``, a fresh model on them, evaluated like the learner's."""
        need = used - len(base_z)
        if need > 0:
            rng = np.random.default_rng([self.seed, rnd, 7])
            nz = uniform_points(self.lower, self.upper, need, rng)
            ny, _ = self._label(nz, "labelling (baseline)")
            base_z, base_y = np.vstack([base_z, nz]), np.concatenate([base_y, ny])
        m = self._new_model()
        self._fit(m, base_z, base_y, warm=False)
        ev = self._evaluate(m, val)
        history.baseline.append({"round": rnd, "labels_used": int(len(base_z)),
                                 "val_uniform": ev["uniform"], "val_band": ev["band"]})
        return base_z, base_y

    def _checkpoint(self, store, rnd, used, z, y, src, seeds, val, model, history, best, stale, budget,
                    base_z, base_y) -> None:
        if store is None:
            return
        data = {
            "z": z, "y": y, "source": src, "seed_s": seeds.s, "seed_end": seeds.end, "seed_rep": seeds.rep,
            "val_uniform_z": val["uniform"].z, "val_uniform_y": val["uniform"].y,
            "val_band_z": val["band"].z, "val_band_y": val["band"].y,
            "base_z": base_z, "base_y": base_y,
        }
        state = {
            "round": rnd, "labels_used": int(used), "n_points": int(len(z)), "best": best, "stale": stale,
            "label_budget": budget, "fingerprint": self.system.fingerprint, "kind": self.kind,
            "horizon": self.horizon, "seed": self.seed, "history": history.to_dict(),
            "val_labels": {k: v.labels_used for k, v in val.items()},
        }
        store.save(state, data, model)

    def _check_state(self, state: dict, budget: int) -> None:
        for key, mine in (("fingerprint", self.system.fingerprint), ("kind", self.kind),
                          ("horizon", self.horizon), ("seed", self.seed)):
            if state.get(key) != mine:
                raise ValueError(
                    f"checkpoint in {self.workdir} was made with {key} = {state.get(key)!r}, this run has {mine!r}"
                )


def uniform_baseline(learner: ActiveLearner, label_counts, val: dict[str, TestSet]) -> list[dict]:
    """Accuracy of surrogates trained on uniform random labels at the given label counts."""
    hist = History()
    bz, by = np.zeros((0, learner.system.dim)), np.zeros(0, bool)
    for r, n in enumerate(sorted(int(c) for c in label_counts)):
        bz, by = learner._baseline_step(hist, bz, by, n, val, r)
    return hist.baseline
