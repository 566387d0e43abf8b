"""Hyperplane bases and slice grids: orthonormality, nodes on the plane, exact extents, bad input."""

import itertools

import numpy as np
import pytest

from surrogate.slices import default_resolution, hyperplane_basis, plane_axis_labels, plane_grid_2d, slice_grid

CUBE = ([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0])


@pytest.mark.parametrize("d", [2, 3, 4, 6])
def test_basis_is_orthonormal_and_orthogonal_to_the_normal(d):
    rng = np.random.default_rng(d)
    for normal in [rng.normal(size=d), -np.eye(d)[d - 1] * 3, np.ones(d), np.eye(d)[0] + 1e-14]:
        basis, point = hyperplane_basis(normal, 2.5)
        assert basis.shape == (d - 1, d)
        np.testing.assert_allclose(basis @ basis.T, np.eye(d - 1), atol=1e-12)
        np.testing.assert_allclose(basis @ normal, 0, atol=1e-12)
        assert point @ normal == pytest.approx(2.5)
        # closest to the origin: the point is parallel to the normal
        np.testing.assert_allclose(np.cross(point[:3], normal[:3]) if d == 3 else 0, 0, atol=1e-12)


def test_basis_along_an_axis_is_the_other_axes():
    basis, point = hyperplane_basis([0, 0, 2], 3.0)
    np.testing.assert_allclose(np.abs(basis), [[1, 0, 0], [0, 1, 0]])
    np.testing.assert_allclose(point, [0, 0, 1.5])


def test_point_is_closest_to_the_anchor():
    n, c, a = np.array([1.0, 2.0, -1.0]), 0.7, np.array([3.0, -1.0, 2.0])
    _, p = hyperplane_basis(n, c, anchor=a)
    assert p @ n == pytest.approx(c)
    np.testing.assert_allclose(np.cross(p - a, n), 0, atol=1e-12)


@pytest.mark.parametrize("normal,intercept", [([0, 0, 1], 0.3), ([1, 1, 1], 0.5), ([1, -2, 0.5], -0.4)])
def test_nodes_lie_on_the_plane_and_the_mask_is_the_box(normal, intercept):
    lo, hi = np.array([-1.0, -2.0, 0.0]), np.array([1.0, 2.0, 1.5])
    g = slice_grid(lo, hi, normal, intercept, resolution=41)
    assert g.shape == (41, 41) and g.z.shape == (41 * 41, 3) and g.ndim == 2 and g.dim == 3
    np.testing.assert_allclose(g.z @ np.asarray(normal, float), intercept, atol=1e-12)
    inside = np.all((g.z >= lo - 1e-9) & (g.z <= hi + 1e-9), axis=1)
    np.testing.assert_array_equal(g.mask.ravel(), inside)
    assert np.all(g.z_in_domain >= lo) and np.all(g.z_in_domain <= hi)
    # the extent is tight: it is the bounding box of the polygon whose vertices are the plane's
    # crossings of the box edges
    n = np.asarray(normal, float)
    corners = np.array(list(itertools.product(*zip(lo, hi))))
    vertices = []
    for a, b in itertools.combinations(corners, 2):
        if np.sum(a != b) == 1:  # an edge of the box
            fa, fb = a @ n - intercept, b @ n - intercept
            if fa * fb <= 0 and fa != fb:
                vertices.append(a + fa / (fa - fb) * (b - a))
    s = g.project(np.array(vertices))
    np.testing.assert_allclose([g.axes[0][0], g.axes[1][0]], s.min(0), atol=1e-9)
    np.testing.assert_allclose([g.axes[0][-1], g.axes[1][-1]], s.max(0), atol=1e-9)
    assert g.cell_volume == pytest.approx(np.prod(g.spacing))
    np.testing.assert_allclose(g.lift(g.coords()), g.z, atol=1e-12)


def test_cross_section_areas():
    square = slice_grid(*CUBE, [0, 0, 1], 0.25)
    assert square.shape == (default_resolution(2),) * 2
    assert square.n_in_domain * square.cell_volume == pytest.approx(4.0, rel=0.03)
    hexagon = slice_grid(*CUBE, [1, 1, 1], 0.0)  # regular hexagon of side sqrt(2)
    assert hexagon.n_in_domain * hexagon.cell_volume == pytest.approx(3 * np.sqrt(3), rel=0.03)


def test_four_dimensional_hyperplane_and_bounds():
    lo, hi = -np.ones(4), np.ones(4)
    g = slice_grid(lo, hi, [1, 1, 1, 1], 1.0, resolution=(9, 10, 11))
    assert g.shape == (9, 10, 11) and g.basis.shape == (3, 4)
    np.testing.assert_allclose(g.z.sum(1), 1.0, atol=1e-12)
    z = slice_grid(lo, hi, [1, 1, 1, 1], 1.0, resolution=5, bounds=([-0.1] * 3, [0.1] * 3))
    assert z.mask.all() and z.axes[0][0] == pytest.approx(-0.1) and z.axes[2][-1] == pytest.approx(0.1)


def test_projection_and_nearest_node():
    g = slice_grid(*CUBE, [0, 0, 1], 0.5, resolution=21)
    s = g.project([[0.3, -0.2, 0.9]])
    np.testing.assert_allclose(g.lift(s), [[0.3, -0.2, 0.5]], atol=1e-12)
    idx = g.nearest_index(s[0])
    np.testing.assert_allclose(g.z.reshape(21, 21, 3)[idx][:2], [0.3, -0.2], atol=0.051)
    assert g.nearest_index([5.0, 0.0]) is None


def test_plane_through_a_point_along_coordinates():
    lo, hi = np.array([-1.0, -2.0, -3.0, -4.0]), np.array([1.0, 2.0, 3.0, 4.0])
    p = np.array([0.1, 0.2, 0.3, 0.4])
    g = plane_grid_2d(p, 1, 3, lo, hi, resolution=(11, 21))
    assert g.shape == (11, 21) and g.mask.all()
    np.testing.assert_allclose(g.z[:, [0, 2]], np.broadcast_to(p[[0, 2]], (g.z.shape[0], 2)))
    np.testing.assert_allclose([g.axes[0][0] + g.offsets[0], g.axes[0][-1] + g.offsets[0]], [-2, 2])
    np.testing.assert_allclose([g.axes[1][0] + g.offsets[1], g.axes[1][-1] + g.offsets[1]], [-4, 4])
    assert g.axis_labels(["a", "b", "c", "d"], ["rad", "rad/s", "rad", "rad/s"]) == ["b [rad/s]", "d [rad/s]"]


def test_plane_with_oblique_directions_and_a_point_outside_the_box():
    g = plane_grid_2d([5.0, 0.0, 0.0], [1, 1, 0], [1, 0, 0], *CUBE, resolution=31)
    np.testing.assert_allclose(g.basis @ g.basis.T, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(g.z[:, 2], 0.0, atol=1e-12)
    assert g.n_in_domain > 0 and np.all(np.abs(g.z_in_domain) <= 1)


def test_axis_labels_of_mixed_directions():
    labels = plane_axis_labels([[0.6, 0.8, 0.0], [0.0, 0.0, -1.0]], ["x", "y", "w"], ["rad", "rad", "rad/s"])
    assert labels == ["s1 = 0.6 x +0.8 y [rad]", "-w [rad/s]"]
    assert plane_axis_labels([[0.6, 0.0, 0.8]], ["x", "y", "w"], ["rad", "rad", "rad/s"])[0].endswith("[mixed]")


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(normal=[0, 0, 0], intercept=0.0), "zero vector"),
        (dict(normal=[1, 1], intercept=0.0), "3 entries"),
        (dict(normal=[1, 1, np.nan], intercept=0.0), "finite"),
        (dict(normal=[1, 1, 1], intercept=3.5), "misses the domain box"),
        (dict(normal=[1, 1, 1], intercept=3.0), "only touches"),
        (dict(normal=[1, 1, 1], intercept=np.inf), "intercept must be finite"),
        (dict(normal=[0, 0, 1], intercept=0.0, resolution=1), "at least 2"),
        (dict(normal=[0, 0, 1], intercept=0.0, resolution=2.5), "integer"),
        (dict(normal=[0, 0, 1], intercept=0.0, resolution=(5, 5, 5)), "one per plane axis"),
        (dict(normal=[0, 0, 1], intercept=0.0, bounds=([0, 0], [0, 1])), "must exceed"),
        (dict(normal=[0, 0, 1], intercept=0.0, bounds=([5, 5], [6, 6])), "no grid node"),
    ],
)
def test_bad_slices_raise_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        slice_grid(*CUBE, **kwargs)


@pytest.mark.parametrize(
    "args,match",
    [
        (([0, 0, 0], 0, 0), "parallel"),
        (([0, 0, 0], [1, 0, 0], [2, 0, 0]), "parallel"),
        (([0, 0, 0], [0, 0, 0], 1), "dir1 must not be the zero"),
        (([0, 0, 0], 0, 7), "coordinate index"),
        (([0, 0], 0, 1), "point must have 3"),
        (([9, 9, 9], 0, 1), "misses the domain"),
    ],
)
def test_bad_planes_raise_clear_errors(args, match):
    with pytest.raises(ValueError, match=match):
        plane_grid_2d(*args, *CUBE, resolution=11)


def test_bad_box():
    with pytest.raises(ValueError, match="must exceed"):
        slice_grid([0, 0], [1, 0], [1, 1], 0.5)
    with pytest.raises(ValueError, match="at least 2 entries"):
        hyperplane_basis([1.0])


def test_plane_grid_through_a_point_in_three_directions():
    from surrogate.slices import plane_grid

    lower, upper = -np.ones(5), np.ones(5)
    point = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    g = plane_grid(point, (0, 2, np.array([0, 0, 0, 1.0, 1.0])), lower, upper, resolution=5)
    assert g.ndim == 3 and g.shape == (5, 5, 5)
    # the other states stay at the point's values, the axes are orthonormal
    np.testing.assert_allclose(g.z[:, 1], 0.2)
    np.testing.assert_allclose(g.basis @ g.basis.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(g.z[g.mask.ravel()][:, 3] - g.z[g.mask.ravel()][:, 4], -0.1, atol=1e-12)
    with pytest.raises(ValueError, match="dir3 must not be zero or parallel to the span"):
        plane_grid(point, (0, 2, np.array([1.0, 0, 1.0, 0, 0])), lower, upper)
    with pytest.raises(ValueError, match="1 to 5 directions"):
        plane_grid(point, [], lower, upper)
