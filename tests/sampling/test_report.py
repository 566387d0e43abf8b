"""The lines ``roa train`` prints (sampling/report.py)."""

from types import SimpleNamespace

from sampling.report import summary_lines


def _metrics(threshold, margin):
    at = {"accuracy": 0.999, "n": 2000, "false_stable_rate": 0.001, "false_unstable_rate": 0.0}
    ver = {"accuracy": 1.0, "fraction_verified": 1.0}
    return {"case": "seed", "labels_used": 7580, "rounds": 8, "along_s": [], "label_outcomes": {}, "undecided_labels": 0,
            "test": {"uniform": {"at_0.5": at, "verified": ver}, "band": {"at_0.5": at, "verified": ver},
                     "band_width": 0.02},
            "threshold": {"threshold": threshold}, "verify_margin": list(margin), "seconds": 72.0}


def test_the_verified_line_says_where_the_solver_answers_and_when_it_answers_everywhere():
    history = SimpleNamespace(stopped="patience", baseline=[])
    line = next(x for x in summary_lines(_metrics(0.5, (0.464, 0.459)), history) if x.startswith("verified"))
    assert line.startswith("verified queries (solver where 0.036 < p < 0.959): band accuracy 100.00 % with 100.0 %")
    # a margin over the whole of (0, 1), as a held-out error at P = 0 and one at P = 1 leave it (roa train --seed 1)
    everywhere = _metrics(0.9999908208847047, (0.9999908208847048, 9.179115295299136e-06))
    line = next(x for x in summary_lines(everywhere, history) if x.startswith("verified"))
    assert line.startswith("verified queries (solver at every point: the margin covers (0, 1)): band accuracy")
