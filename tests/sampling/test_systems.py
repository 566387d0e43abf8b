"""sampling.systems: the system of a case a command trains, with the plant's engine passed through."""

import pytest

from sampling.systems import system_for_case
from solvers import seed_fault_case


@pytest.mark.parametrize("which", ["pre-fault", "post-fault"])
def test_system_for_case_passes_the_engine(which, monkeypatch):
    monkeypatch.delenv("WPP_ROA_RHS", raising=False)
    system, ell = system_for_case(seed_fault_case(), which, engine="elementwise")
    assert system.engine == "elementwise" and system.engine_rhs == system.rhs_elementwise
    default, _ = system_for_case(seed_fault_case(), which)
    assert default.engine == "fused" and default.fingerprint == system.fingerprint
    assert ell.level == seed_fault_case().level


def test_system_for_case_refuses_an_unknown_engine():
    with pytest.raises(ValueError, match=r"engine must be one of \('fused', 'elementwise', 'compiled'\)"):
        system_for_case(seed_fault_case(), engine="gpu")


def test_a_model_file_is_read_once_and_its_recipe_builds_its_system(tmp_path, monkeypatch):
    """A saved model records its system's recipe; `load_with_labeller` and `roa query` read the
    file once and build the system from it, whatever the case's name; `--case` gives another case."""
    import numpy as np
    import torch

    import surrogate.model_file as model_file
    from sampling.cli import main
    from sampling.systems import load_with_labeller, system_for_model
    from solvers import CaseError, PlantSystem, fault_scenario, save_case
    from surrogate import StabilitySurrogate

    case = seed_fault_case().with_(name="my plant")
    post = fault_scenario(case).post_fault
    z = np.random.default_rng(0).uniform(post.lower, post.upper, (300, 4))
    path = tmp_path / "m.pt"
    StabilitySurrogate(post, kind="roa", hidden=(8,), n_members=2, epochs=5, seed=0).fit(
        z, (z[:, 1] > 0)).save(path)
    reads = []
    real = torch.load
    monkeypatch.setattr(model_file.torch, "load", lambda *a, **k: reads.append(a[0]) or real(*a, **k))
    model = load_with_labeller(path)
    assert len(reads) == 1 and model.metadata_["system"]["recipe"]["system"] == "post-fault"
    assert model.system.fingerprint == post.fingerprint and model.label_fn_ is not None
    pts = tmp_path / "p.npy"
    np.save(pts, z[:5])
    assert main(["query", str(path), str(pts), "--out", str(tmp_path / "a.npy")]) == 0
    assert len(reads) == 2  # one more read for the command
    # --case: the recipe's system of the given case; another plant is refused by fingerprint
    save_case(case, tmp_path / "my.toml")
    assert system_for_model(model.metadata_, str(tmp_path / "my.toml")).fingerprint == post.fingerprint
    with pytest.raises(CaseError, match="trained for system fingerprint"):
        system_for_model(model.metadata_, "seed")
    meta = {**model.metadata_, "system": {**model.metadata_["system"], "recipe": PlantSystem(case).recipe}}
    with pytest.raises(CaseError, match="trained for system fingerprint"):
        system_for_model(meta)
