"""Slice figures: they are written as non-empty PNGs with named, unit-carrying axes."""

import numpy as np
import pytest

from surrogate import find_islands
from surrogate.plots import plot_plane_cut_3d, plot_slice, plot_slice_proba, plt

LO, HI = np.array([-1.5, -1.5, -3.5]), np.array([1.5, 1.5, 3.5])
NAMES, UNITS = ("x1", "x2", "x3"), ("rad", "rad", "rad/s")


def cup(z):
    """Closed-form cup-shaped stable set: the unit ball bent by x3 -> x3 + 2 (x1^2 + x2^2)."""
    z = np.atleast_2d(z)
    u3 = z[:, 2] - 2.0 * (z[:, 0] ** 2 + z[:, 1] ** 2)
    return z[:, 0] ** 2 + z[:, 1] ** 2 + u3**2 < 1


class CupModel:
    lower_, upper_, names_, units_ = LO, HI, NAMES, UNITS
    threshold_ = None

    def stable_proba(self, z):
        z = np.atleast_2d(z)
        u3 = z[:, 2] - 2.0 * (z[:, 0] ** 2 + z[:, 1] ** 2)
        return 1 / (1 + np.exp(np.minimum(20 * (z[:, 0] ** 2 + z[:, 1] ** 2 + u3**2 - 1), 50)))

    def predict(self, z):
        return self.stable_proba(z) >= 0.5


@pytest.fixture(scope="module")
def ring_report():
    return find_islands(CupModel(), [0, 0, 1], 1.5, resolution=81, verify=False, equilibrium=np.zeros(3))


def _axis_labels(fig):
    labels = []
    for ax in fig.axes:
        labels += [ax.get_xlabel(), ax.get_ylabel()]
        if hasattr(ax, "get_zlabel"):
            labels.append(ax.get_zlabel())
    return [s for s in labels if s]


def _save(fig, tmp_path, name):
    path = tmp_path / name
    fig.savefig(path, dpi=50)
    plt.close(fig)
    assert path.stat().st_size > 5000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return path


def test_slice_projections(ring_report, tmp_path):
    fig = plot_slice(ring_report, max_points=2000)
    labels = _axis_labels(fig)
    assert {"x1 [rad]", "x2 [rad]", "x3 [rad/s]"} <= set(labels)
    assert "1 hole(s)" in fig.get_suptitle()
    _save(fig, tmp_path, "slice.png")


def test_slice_projections_of_a_four_dimensional_model(tmp_path):
    class Ball4:
        lower_, upper_ = -np.ones(4), np.ones(4)
        names_, units_ = ("t1", "w1", "t2", "w2"), ("rad", "rad/s", "rad", "rad/s")

        def predict(self, z):
            return np.linalg.norm(np.atleast_2d(z), axis=1) < 0.8

    report = find_islands(Ball4(), [1, 1, 1, 1], 0.5, resolution=15, verify=False)
    fig = plot_slice(report)
    flat = [a for a in fig.axes if a.get_visible() and not hasattr(a, "get_zlabel")]
    solid = [a for a in fig.axes if hasattr(a, "get_zlabel")]
    assert len(flat) == 6 and len(solid) == 1          # six projections and the 3-D cross-section (Fig. 7)
    assert solid[0].get_zlabel().startswith("s3")
    assert "w2 [rad/s]" in _axis_labels(fig)
    assert "not checked with the solver" in fig.get_suptitle()
    assert fig.legends and not any(a.get_legend() for a in flat)   # the legend outside the panels
    _save(fig, tmp_path, "slice4.png")


def test_cup_figure_with_and_without_a_report(ring_report, tmp_path):
    pts = np.random.default_rng(0).uniform(LO, HI, (20000, 3))
    pts = pts[cup(pts)]
    fig = plot_plane_cut_3d(pts, [0, 0, 1], 1.5, report=ring_report)
    labels = _axis_labels(fig)
    assert "x3 [rad/s]" in labels and "x1 [rad]" in labels
    assert "1 hole(s)" in fig.axes[-1].get_title()
    _save(fig, tmp_path, "cup.png")
    fig = plot_plane_cut_3d(pts, [1, 1, 1], 0.5, names=NAMES, units=UNITS)
    assert any(s.startswith("s1 = ") and s.endswith("[mixed]") for s in _axis_labels(fig))
    _save(fig, tmp_path, "cup_tilted.png")
    with pytest.raises(ValueError, match="shape"):
        plot_plane_cut_3d(pts[:, :2], [0, 0, 1], 1.5)


def test_probability_on_a_plane_with_boundary_points(tmp_path):
    rng = np.random.default_rng(1)
    d = rng.normal(size=(400, 3))
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    boundary = u.copy()
    boundary[:, 2] += 2.0 * (u[:, 0] ** 2 + u[:, 1] ** 2)  # the closed-form boundary
    fig = plot_slice_proba(CupModel(), [0, 0, 0], 0, 2, boundary=boundary, max_distance=0.05, resolution=61)
    assert fig.axes[0].get_xlabel() == "x1 [rad]" and fig.axes[0].get_ylabel() == "x3 [rad/s]"
    assert "P(stable) [-]" in _axis_labels(fig)
    _save(fig, tmp_path, "proba.png")
    with pytest.raises(ValueError, match="point is required"):
        plot_slice_proba(CupModel())
