"""Aperture shapes and their exact cell weights, against closed forms and independent point counts.

The shapes are written here from Cycles' description (SPEC.md, "The camera's own lens"): a regular
N-gon inscribed in the unit circle with an edge's midpoint at the rotation angle, x divided by the
ratio; the disk an ellipse of semi-axes 1 / ratio and 1. Nothing is taken from `cubefilt_core.aperture`
but the function under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cubefilt_core.aperture import Disk, Polygon, aperture_from_camera, cell_weights, check_aperture
from cubefilt_core.errors import InvalidCubeError
from cubefilt_core.profiles import check_profile

SHAPES = [Disk(), Disk(1.6), Disk(0.5), Polygon(3), Polygon(4), Polygon(5, 13.0, 0.5), Polygon(6, 20.0, 1.6),
          Polygon(8, 0.0, 2.0), Polygon(4, 45.0), Polygon(7, -100.0)]


def _inside(shape, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Point-in-shape from the shape's definition (not the module's vertices)."""
    if isinstance(shape, Disk):
        return (x * shape.ratio) ** 2 + y ** 2 <= 1.0
    n, rotation = shape.blades, math.radians(shape.rotation_deg)
    xr = x * shape.ratio  # undo the squeeze: a regular polygon, edge midpoints at rotation + 2 pi k / n
    inside = np.ones(np.broadcast(x, y).shape, bool)
    for k in range(n):
        angle = rotation + 2.0 * math.pi * k / n
        inside &= xr * math.cos(angle) + y * math.sin(angle) <= math.cos(math.pi / n)
    return inside


@pytest.mark.parametrize("shape", SHAPES, ids=str)
def test_whole_shape_area_is_the_closed_form(shape):
    ratio = shape.ratio
    if isinstance(shape, Disk):
        expected = math.pi / ratio
    else:
        expected = 0.5 * shape.blades * math.sin(2 * math.pi / shape.blades) / ratio
    assert shape.area == pytest.approx(expected, rel=1e-14)
    big = np.array([10.0])
    assert shape.quadrant_area(big, big)[0, 0] == pytest.approx(expected, rel=1e-12)
    assert shape.quadrant_area(np.array([-10.0, 10.0]), np.array([-10.0]))[0].tolist() == [0.0, 0.0]


@pytest.mark.parametrize("shape", [s for s in SHAPES if isinstance(s, Disk) or s.blades % 2 == 0], ids=str)
def test_a_centrally_symmetric_shape_has_half_its_area_on_each_side(shape):
    half = shape.quadrant_area(np.array([0.0, 10.0]), np.array([10.0, 0.0]))
    assert half[0, 0] == pytest.approx(shape.area / 2, rel=1e-12)
    assert half[1, 1] == pytest.approx(shape.area / 2, rel=1e-12)


def test_the_axis_aligned_square_in_closed_form():
    # 4 blades, an edge's midpoint at 0 degrees: the square of half-side cos(45 degrees)
    s = math.sqrt(0.5)
    x = np.linspace(-1.0, 1.0, 41)
    y = np.linspace(-0.9, 0.8, 23)
    expected = (np.clip(y, -s, s) + s)[:, None] * (np.clip(x, -s, s) + s)[None, :]
    np.testing.assert_allclose(Polygon(4).quadrant_area(x, y), expected, atol=1e-14)


def test_a_half_disk_and_a_quarter_disk_in_closed_form():
    d = Disk()
    # below y: the circular segment area, arccos(-y) - (-y) sqrt(1 - y^2)
    y = np.linspace(-0.99, 0.99, 21)
    segment = np.arccos(-y) + y * np.sqrt(1 - y * y)
    np.testing.assert_allclose(d.quadrant_area(np.array([5.0]), y)[:, 0], segment, rtol=1e-12)
    assert d.quadrant_area(np.array([0.0]), np.array([0.0]))[0, 0] == pytest.approx(math.pi / 4, rel=1e-14)


@pytest.mark.parametrize("shape", SHAPES, ids=str)
def test_cell_weights_are_the_shares_an_independent_point_count_finds(shape):
    radius = 1.7
    edges_x = np.linspace(-2.0 * radius / shape.ratio, 2.0 * radius / shape.ratio, 10) + 0.013
    edges_y = np.linspace(-2.1 * radius, 1.9 * radius, 9)
    weights = cell_weights(shape, radius, edges_x, edges_y)
    assert weights.min() >= 0.0 and weights.sum() == pytest.approx(1.0, abs=1e-12)
    # midpoints of a fine grid of sub-cells, counted in each cell
    sub = 400
    counts = np.zeros_like(weights)
    for j in range(len(edges_y) - 1):
        ys = edges_y[j] + (np.arange(sub) + 0.5) / sub * (edges_y[j + 1] - edges_y[j])
        for i in range(len(edges_x) - 1):
            xs = edges_x[i] + (np.arange(sub) + 0.5) / sub * (edges_x[i + 1] - edges_x[i])
            counts[j, i] = _inside(shape, xs[None, :] / radius, ys[:, None] / radius).mean() * (
                (edges_x[i + 1] - edges_x[i]) * (edges_y[j + 1] - edges_y[j]))
    counts /= shape.area * radius * radius
    np.testing.assert_allclose(weights, counts, atol=2e-4)


def test_cycles_polygon_samples_fall_in_the_cells_in_proportion():
    # Cycles' regular_polygon_sample (kernel/sample/mapping.h), written from its description:
    # a corner's triangle chosen by u, a uniform point in it, turned to that corner; x / ratio after.
    shape = Polygon(5, 30.0, 1.6)
    rng = np.random.default_rng(1)
    u, v = rng.random(2_000_000), rng.random(2_000_000)
    corner = np.floor(u * 5)
    u = np.sqrt(u * 5 - corner)
    v = v * u
    u = 1 - u
    angle = math.pi / 5
    px, py = (u + v) * math.cos(angle), (u - v) * math.sin(angle)
    rotation = math.radians(30.0) + corner * 2 * angle
    x = (np.cos(rotation) * px - np.sin(rotation) * py) / 1.6
    y = np.sin(rotation) * px + np.cos(rotation) * py
    edges = np.linspace(-1.0, 1.0, 9)
    histogram = np.histogram2d(y, x, bins=[edges, edges])[0] / len(x)
    np.testing.assert_allclose(cell_weights(shape, 1.0, edges, edges), histogram, atol=1.5e-3)


def test_a_profile_weights_each_ring_of_nested_shapes():
    shape = Polygon(6, 10.0)
    profile = check_profile("bright_rim")
    edges = np.linspace(-1.05, 1.05, 15)
    weights = cell_weights(shape, 1.0, edges, edges, profile)
    sub = 300
    expected = np.zeros_like(weights)
    k = profile.rings
    for j in range(len(edges) - 1):
        ys = edges[j] + (np.arange(sub) + 0.5) / sub * (edges[1] - edges[0])
        for i in range(len(edges) - 1):
            xs = edges[i] + (np.arange(sub) + 0.5) / sub * (edges[1] - edges[0])
            ring = np.full((sub, sub), -1)
            for r in range(k, 0, -1):  # the innermost shape that holds the point gives its ring
                ring = np.where(_inside(shape, xs[None, :] * k / r, ys[:, None] * k / r), r - 1, ring)
            w = np.where(ring >= 0, np.asarray(profile.weights)[ring], 0.0)
            expected[j, i] = w.mean()
    np.testing.assert_allclose(weights, expected / expected.sum(), atol=3e-4)


def test_camera_values_make_the_shape_cycles_draws():
    assert aperture_from_camera(0) == Disk() and aperture_from_camera(2, 30.0, 1.5) == Disk(1.5)
    assert aperture_from_camera(6, 20.0, 1.6) == Polygon(6, 20.0, 1.6)
    assert check_aperture(Disk()) == Disk()


@pytest.mark.parametrize("make, words", [
    (lambda: Polygon(2), "integer >= 3"),
    (lambda: Polygon(True), "integer >= 3"),
    (lambda: Polygon(5, float("nan")), "finite angle"),
    (lambda: Disk(0.0), "ratio"),
    (lambda: Disk(-1.0), "ratio"),
    (lambda: aperture_from_camera(-1), "blades must be an integer >= 0"),
    (lambda: check_aperture("round"), "Disk or Polygon"),
])
def test_bad_apertures_say_what_is_allowed(make, words):
    with pytest.raises((InvalidCubeError, TypeError), match=words):
        make()
