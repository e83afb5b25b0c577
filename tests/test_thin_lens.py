"""The thin lens's background (`blur_for_camera`) against an independent quadrature over the aperture.

The reference (`cubefilt_core.tools.thin_lens_reference`) is written from the formula alone
(SPEC.md, "The camera's own lens") and shares no code with the engine: a pixel whose chief ray
meets the window plane at p sees the directions (p - u / F, 1) for u uniform over the aperture
(Cycles' own samplers), each read from the source bilinearly (`sample_equirect`, what the
renderer's Linear reads); the background is their mean. It is evaluated at output pixel centres
inside the frame.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core.camera import Camera, euler_xyz_matrix
from cubefilt_core.data import EXAMPLE_HDRI
from cubefilt_core.imageio import read_image
from cubefilt_core.thin_lens import blur_for_camera
from cubefilt_core.tools.thin_lens_reference import cubic_read, thin_lens_background
from cubefilt_core.window_grid import (
    FINEST_SPACING,
    MAX_NODES,
    MAX_READS,
    PIXEL_NODES,
    READ_SPACING,
    WIDE_NODES,
    WIDE_NODES_PER_PIXEL,
    WIDE_SPACING,
    _sample,
    grid_layout,
)

FRAME = dict(resolution_x=150, resolution_y=100)
CAMERAS = {
    "24mm round": Camera(euler_xyz_matrix((90, 0, 30)), lens_mm=24, focus_distance=0.3, fstop=1.4, **FRAME),
    "24mm 6 blades ratio 1.6": Camera(euler_xyz_matrix((90, 0, 30)), lens_mm=24, focus_distance=0.3, fstop=1.4,
                                      blades=6, blade_rotation_deg=20, ratio=1.6, **FRAME),
    "18mm 5 blades ratio 0.5 shifted": Camera(euler_xyz_matrix((100, 0, -60)), lens_mm=18, focus_distance=0.4,
                                               fstop=2, blades=5, blade_rotation_deg=-35, ratio=0.5, shift_x=0.1,
                                               **FRAME),
    "100mm 3 blades": Camera(euler_xyz_matrix((80, 0, 200)), lens_mm=100, focus_distance=1.0, fstop=2,
                             blades=3, blade_rotation_deg=90, **FRAME),
    "50mm at the nadir, vertical fit": Camera(np.eye(3), lens_mm=50, focus_distance=0.25, fstop=1.4,
                                              sensor_fit="VERTICAL", resolution_x=100, resolution_y=150),
}


@pytest.fixture(scope="module")
def forest() -> np.ndarray:
    return read_image(EXAMPLE_HDRI)[0][..., :3].astype(np.float32)


def frame_pixels(img: np.ndarray, cam: Camera, count: int, seed: int = 0):
    """`count` random output pixels whose centre lies in the frame: rows, cols, window points (count, 2)."""
    height, width = img.shape[:2]
    right, up, forward = cam.rotation[:, 0], cam.rotation[:, 1], -cam.rotation[:, 2]
    dirs = cf.equirect_directions(width, height)
    z = dirs @ forward
    x = np.where(z > 0, dirs @ right / np.where(z > 0, z, 1), np.inf)
    y = np.where(z > 0, dirs @ up / np.where(z > 0, z, 1), np.inf)
    x0, x1, y0, y1 = cam.window()
    rows, cols = np.nonzero((x > x0) & (x < x1) & (y > y0) & (y < y1))
    pick = np.random.default_rng(seed).choice(len(rows), count, replace=False)
    rows, cols = rows[pick], cols[pick]
    return rows, cols, np.stack([x[rows, cols], y[rows, cols]], axis=1)


def quadrature(img: np.ndarray, cam: Camera, points: np.ndarray, interpolation: str = "Linear") -> np.ndarray:
    """The thin lens's background at window points (K, 2): (K, C) float64 (`tools.thin_lens_reference`)."""
    return thin_lens_background(img, cam, points, n=240, interpolation=interpolation)


@pytest.mark.slow
@pytest.mark.parametrize("name", CAMERAS)
def test_the_frame_matches_a_quadrature_over_the_aperture(forest, name):
    cam = CAMERAS[name]
    rows, cols, points = frame_pixels(forest, cam, 60)
    reference = quadrature(forest, cam, points)
    out = blur_for_camera(forest, cam)
    error = np.abs(out[rows, cols] - reference).sum() / np.abs(reference).sum()
    assert error < 0.006, f"{name}: relative L1 {error:.4g} against the quadrature"
    # against the disk of the on-axis angle (today's path) the difference is many times larger
    cap = cf.blur_equirect(forest, cam.alpha_deg, "exact")
    cap_error = np.abs(cap[rows, cols] - reference).sum() / np.abs(reference).sum()
    print(f"{name}: {error:.4g} (the cap of alpha: {cap_error:.4g})")
    assert cap_error > 1.5 * error


@pytest.mark.slow
def test_cubic_matches_a_quadrature_through_the_b_spline(forest):
    cam = CAMERAS["24mm 6 blades ratio 1.6"]
    rows, cols, points = frame_pixels(forest, cam, 60, seed=7)
    reference = quadrature(forest, cam, points, "Cubic")
    out = blur_for_camera(forest, cam, interpolation="Cubic", outside="source")
    error = np.abs(out[rows, cols] - reference).sum() / np.abs(reference).sum()
    assert error < 0.006, f"relative L1 {error:.4g} against the quadrature"
    # Cycles' Cubic smooths the source: read as Linear, the same points are measurably farther off
    linear = blur_for_camera(forest, cam, outside="source")
    assert np.abs(linear[rows, cols] - reference).sum() / np.abs(reference).sum() > 5 * error


def _window_points(cam: Camera, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random window-plane coordinates inside the frame: xs (count,), ys (count,)."""
    x0, x1, y0, y1 = cam.window()
    rng = np.random.default_rng(seed)
    return rng.uniform(x0, x1, count), rng.uniform(y0, y1, count)


@pytest.mark.parametrize("name", ["24mm round", "50mm at the nadir, vertical fit"])
def test_the_grid_reads_the_source_as_the_independent_b_spline_does(forest, name):
    cam = CAMERAS[name]  # the nadir camera's frame takes taps past the pole
    xs, ys = _window_points(cam, 400, seed=2)
    got = np.concatenate([_sample(forest, cam, xs[i:i + 1], ys[i:i + 1], "Cubic") for i in range(0, 400, 40)])
    right, up, forward = cam.rotation[:, 0], cam.rotation[:, 1], -cam.rotation[:, 2]
    dirs = xs[::40, None] * right + ys[::40, None] * up + forward
    want = cubic_read(forest, dirs)
    np.testing.assert_allclose(got.reshape(-1, 3), want, rtol=2e-5, atol=1e-6 * np.abs(forest).max())


def test_the_b_spline_reads_across_the_pole_as_the_independent_one_does(forest):
    cam = CAMERAS["50mm at the nadir, vertical fit"]  # looking straight down: (0, 0) is the nadir
    near = np.random.default_rng(6).uniform(-0.008, 0.008, (20, 2))  # within about a texel and a half of it
    got = np.concatenate([_sample(forest, cam, p[:1], p[1:], "Cubic")[0] for p in near])
    right, up, forward = cam.rotation[:, 0], cam.rotation[:, 1], -cam.rotation[:, 2]
    want = cubic_read(forest, near[:, :1] * right + near[:, 1:] * up + forward)
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=1e-6 * np.abs(forest).max())


@pytest.mark.parametrize("height", [1, 2, 3])
@pytest.mark.parametrize("interpolation", ["Linear", "Cubic"])
def test_the_smallest_equirects_are_read_past_both_poles(height, interpolation):
    img = np.random.default_rng(height).random((height, 2 * height, 3)).astype(np.float32)
    cam = CAMERAS["50mm at the nadir, vertical fit"]
    xs, ys = _window_points(cam, 5, seed=1)
    out = _sample(img, cam, xs, ys, interpolation)
    assert out.shape == (5, 5, 3) and np.isfinite(out).all()
    assert img.min() - 1e-6 <= out.min() and out.max() <= img.max() + 1e-6  # both are weighted means


def test_the_b_spline_keeps_a_constant_and_a_ramp():
    """The cubic B-spline is a partition of unity and reproduces linear functions (of the column here)."""
    height, width = 64, 128
    ramp = np.broadcast_to(np.arange(width, dtype=np.float32)[None, :, None], (height, width, 3)).copy()
    flat = np.full((height, width, 3), 0.37, np.float32)
    cam = CAMERAS["24mm round"]
    xs, ys = _window_points(cam, 50, seed=4)
    right, up, forward = cam.rotation[:, 0], cam.rotation[:, 1], -cam.rotation[:, 2]
    dirs = xs[:, None] * right + ys[0] * up + forward  # one row of window points: _sample's grid is xs x ys
    col = (0.5 - np.arctan2(dirs[:, 1], dirs[:, 0]) / (2 * np.pi)) * width - 0.5  # fractional column
    inner = (col > 2) & (col < width - 3)  # away from the seam, where the ramp jumps
    assert inner.sum() > 10
    np.testing.assert_allclose(_sample(flat, cam, xs, ys[:1], "Cubic")[0], 0.37, rtol=1e-6)
    np.testing.assert_allclose(cubic_read(flat, dirs), float(flat[0, 0, 0]), rtol=1e-12)
    np.testing.assert_allclose(_sample(ramp, cam, xs, ys[:1], "Cubic")[0][inner, 0], col[inner], rtol=1e-5)
    np.testing.assert_allclose(cubic_read(ramp, dirs)[inner, 0], col[inner], rtol=1e-9)


@pytest.mark.slow
def test_a_finer_grid_comes_closer(forest):
    cam = CAMERAS["24mm 6 blades ratio 1.6"]
    rows, cols, points = frame_pixels(forest, cam, 60, seed=3)
    reference = quadrature(forest, cam, points)
    errors = [np.abs(blur_for_camera(forest, cam, radius_nodes=n, outside="source")[rows, cols] - reference).sum()
              / np.abs(reference).sum() for n in (8.0, 16.0)]
    assert errors[0] > 2.5 * errors[1], errors  # the spacing halved: the error about a quarter


@pytest.mark.parametrize("name", CAMERAS)
def test_the_grid_is_as_fine_as_the_frame_shows(name):
    """A render pixel spans PIXEL_NODES nodes or more, down to an eighth of a texel; reads stay a texel apart."""
    small = CAMERAS[name]
    large = dataclasses.replace(small, resolution_x=10 * small.resolution_x, resolution_y=10 * small.resolution_y)
    layouts = {}
    for cam in (small, large):
        for width in (1024, 8192):
            layout = layouts[cam.resolution_x, width] = grid_layout(cam, width)
            texel = 2 * np.pi / width
            wanted = max(cam.pixel_size() / PIXEL_NODES, texel * FINEST_SPACING)
            assert texel * FINEST_SPACING * (1 - 1e-12) <= layout.asked
            assert layout.asked <= max(wanted, texel * WIDE_SPACING) * (1 + 1e-12)
            # coarser than a render pixel / PIXEL_NODES and the finest only for a grid of WIDE_NODES or more,
            # and WIDE_NODES_PER_PIXEL nodes a render pixel
            budget = max(WIDE_NODES, WIDE_NODES_PER_PIXEL * cam.resolution_x * cam.resolution_y)
            assert layout.asked <= wanted * (1 + 1e-12) or layout.nodes >= budget * (1 - 1e-3)
            # coarser than asked only at the cap on nodes
            assert layout.spacing == layout.asked or layout.nodes == pytest.approx(MAX_NODES, rel=0.02)
            assert layout.spacing / layout.subsamples <= texel * READ_SPACING * (1 + 1e-12)
    width = small.resolution_x
    # a small render cannot show what a ten times larger one does: a coarser grid, fewer nodes
    assert layouts[width, 1024].nodes < layouts[10 * width, 1024].nodes
    # an 8K source seen through a small frame: the frame's grid, each node the mean of several reads
    assert layouts[width, 8192].spacing == pytest.approx(layouts[width, 1024].spacing, rel=0.26)
    assert layouts[width, 8192].subsamples >= 2


def test_a_large_render_of_a_wide_lens_keeps_its_grid_near_its_pixels():
    # 3840 x 2160 at 24 mm over a 1 K sky: an eighth of a texel would be two render pixels, too coarse for
    # small bokeh (docs/camera.md); the grid takes the nodes its pixels ask for, up to MAX_NODES
    cam = dataclasses.replace(CAMERAS["24mm round"], resolution_x=3840, resolution_y=2160)
    layout = grid_layout(cam, 1024)
    assert layout.nodes == pytest.approx(MAX_NODES, rel=0.02)
    assert layout.spacing < 0.6 * WIDE_SPACING * 2 * np.pi / 1024 and layout.spacing < 1.2 * cam.pixel_size()


@pytest.mark.slow
def test_a_source_finer_than_the_frame_is_read_as_cell_means(forest, monkeypatch):
    """4096 wide, each of the forest's pixels 4 x 4 times (sharp texel edges): the frame's grid is ~2 of these
    texels apart, and each node the mean over its cell. One read a node would alias the texels."""
    import cubefilt_core.window_grid as window_grid

    big = np.repeat(np.repeat(forest, 4, axis=0), 4, axis=1)
    cam = CAMERAS["24mm round"]
    assert grid_layout(cam, big.shape[1]).subsamples >= 2
    rows, cols, points = frame_pixels(big, cam, 60, seed=7)
    reference = quadrature(big, cam, points)
    errors = []
    for spacing in (READ_SPACING, 1e9):  # reads a texel apart at most, then one read a node
        monkeypatch.setattr(window_grid, "READ_SPACING", spacing)
        out = blur_for_camera(big, cam, outside="source")
        errors.append(np.abs(out[rows, cols] - reference).sum() / np.abs(reference).sum())
    assert errors[0] < 0.006 and errors[1] > 1.4 * errors[0], errors


@pytest.mark.parametrize("interpolation", ["Linear", "Cubic", "Closest"])
@pytest.mark.parametrize("name", ["24mm 6 blades ratio 1.6", "50mm at the nadir, vertical fit"])
def test_a_constant_sky_stays_constant_everywhere(name, interpolation):
    sky = np.full((64, 128, 3), 0.37, np.float32)
    out = blur_for_camera(sky, CAMERAS[name], interpolation=interpolation)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, 0.37, rtol=1e-6)


def test_a_sun_beside_a_dark_sky_gives_no_negative_and_no_nan():
    sky = np.full((128, 256, 3), 1e-3, np.float32)
    cam = CAMERAS["24mm round"]
    rows, cols, _ = frame_pixels(sky, cam, 1, seed=5)
    sky[rows[0], cols[0]] = 1e5
    out = blur_for_camera(sky, cam)
    assert np.isfinite(out).all() and out.min() >= 0.0
    assert out.max() > 1.0  # the sun is spread, not lost


def test_outside_the_frame_is_the_cap_or_the_source(forest):
    cam = CAMERAS["100mm 3 blades"]
    out, info = blur_for_camera(forest, cam, outside="source", return_info=True)
    changed = np.any(out != forest, axis=-1)
    assert 0 < changed.mean() <= info.window_fraction < 0.05  # a 100 mm frame is a small part of the sphere
    exact = blur_for_camera(forest, cam, outside="exact")
    cap = cf.blur_equirect(forest, cam.alpha_deg, "exact")
    untouched = ~changed
    np.testing.assert_array_equal(exact[untouched], cap[untouched])


def test_a_panoramic_camera_is_the_cap_of_its_angle(forest):
    import dataclasses

    cam = dataclasses.replace(CAMERAS["24mm round"], type="PANO")
    small = forest[::4, ::4].copy()
    out, info = blur_for_camera(small, cam, return_info=True)
    assert info.path == "cap" and not info.notes
    np.testing.assert_array_equal(out, cf.blur_equirect(small, cam.alpha_deg))
    bladed = dataclasses.replace(cam, blades=6)
    _, info = blur_for_camera(small, bladed, return_info=True)
    assert info.alpha_deg < cam.alpha_deg and "round blur of the same area" in info.notes[0]


def test_bad_arguments_are_named(forest):
    cam = CAMERAS["24mm round"]
    with pytest.raises(TypeError, match="Camera"):
        blur_for_camera(forest, {"lens_mm": 50})
    with pytest.raises(cf.InvalidCubeError, match="interpolation"):
        blur_for_camera(forest, cam, interpolation="Smart")
    with pytest.raises(cf.InvalidCubeError, match="outside"):
        blur_for_camera(forest, cam, outside="coarse preview")
    with pytest.raises(cf.InvalidCubeError, match="radius_nodes"):
        blur_for_camera(forest, cam, radius_nodes=0)
    for threads in (0, 2.5, True):
        with pytest.raises(cf.InvalidCubeError, match="threads"):
            blur_for_camera(forest, cam, threads=threads)
    before = forest.copy()
    out = blur_for_camera(forest, cam)
    np.testing.assert_array_equal(forest, before)  # the input is not modified
    np.testing.assert_array_equal(blur_for_camera(forest, cam, threads=1), out)  # nor the result by the threads


@pytest.mark.parametrize("name", list(CAMERAS) + ["straight up", "across the seam"])
def test_the_pixels_read_back_are_all_the_window_holds(name):
    # every output pixel whose centre is in the window takes the window's value: found here by brute force
    from cubefilt_core.window_grid import pixel_span, widened_window

    extra = {"straight up": Camera(euler_xyz_matrix((180, 0, 0)), lens_mm=18, **FRAME),
             "across the seam": Camera(euler_xyz_matrix((90, 0, 90)), lens_mm=35, **FRAME)}
    cam = CAMERAS.get(name) or extra[name]
    width, height = 512, 256
    bounds = widened_window(cam, width)
    right, up, forward = cam.rotation[:, 0], cam.rotation[:, 1], -cam.rotation[:, 2]
    dirs = cf.equirect_directions(width, height)
    z = dirs @ forward
    x = np.where(z > 0, dirs @ right / np.where(z > 0, z, 1), np.inf)
    y = np.where(z > 0, dirs @ up / np.where(z > 0, z, 1), np.inf)
    inside = (x >= bounds[0]) & (x <= bounds[1]) & (y >= bounds[2]) & (y <= bounds[3])
    rows, cols = pixel_span(cam, bounds, width, height)
    spanned = np.zeros_like(inside)
    spanned[np.ix_(rows, cols)] = True
    assert inside.any() and not (inside & ~spanned).any()
    assert spanned.sum() < 0.5 * inside.size or name == "straight up"


def test_a_lens_focused_at_the_camera_gets_the_cap_of_its_angle():
    import dataclasses

    sky = np.random.default_rng(2).random((32, 64, 3)).astype(np.float32)
    cam = dataclasses.replace(CAMERAS["24mm round"], focus_distance=1e-4)  # a blur of about 180 degrees
    out, info = blur_for_camera(sky, cam, return_info=True)
    assert info.path == "cap" and "far out of focus" in info.notes[0]
    np.testing.assert_array_equal(out, cf.blur_equirect(sky, cam.alpha_deg))


def test_the_plate_holds_the_background_at_its_pixel_centres(forest):
    # a plate pixel's centre, from the plate's bounds (row 0 at the top), is a window point: its value
    # is the quadrature's there; outside the plate's bounds nothing is claimed
    cam = CAMERAS["24mm 6 blades ratio 1.6"]
    _, info = blur_for_camera(forest, cam, plate=True, return_info=True)
    plate = info.plate
    rows, cols = plate.pixels.shape[:2]
    x0, x1, y0, y1 = plate.bounds
    wx0, wx1, wy0, wy1 = cam.window()
    assert x0 < wx0 and x1 > wx1 and y0 < wy0 and y1 > wy1  # the frame and its margin
    np.testing.assert_allclose([plate.right, plate.up, plate.forward],
                               [cam.rotation[:, 0], cam.rotation[:, 1], -cam.rotation[:, 2]])
    rng = np.random.default_rng(4)
    r, c = rng.integers(0, rows, 40), rng.integers(0, cols, 40)
    points = np.stack([x0 + (c + 0.5) * (x1 - x0) / cols, y1 - (r + 0.5) * (y1 - y0) / rows], axis=1)
    reference = quadrature(forest, cam, points)
    error = np.abs(plate.pixels[r, c] - reference).sum() / np.abs(reference).sum()
    assert error < 0.003, error


def test_a_frame_too_wide_for_the_grid_says_so(monkeypatch):
    import cubefilt_core.window_grid as window_grid

    sky = np.random.default_rng(3).random((128, 256, 3)).astype(np.float32)
    _, info = blur_for_camera(sky, CAMERAS["100mm 3 blades"], return_info=True)
    assert not info.notes
    # capped, but still finer than a render pixel and read closer than a texel: nothing to say
    monkeypatch.setattr(window_grid, "MAX_NODES", 80_000)
    fifty = Camera(euler_xyz_matrix((90, 0, 0)), lens_mm=50, focus_distance=0.3, fstop=1.4, **FRAME)
    layout = grid_layout(fifty, 256)
    assert layout.spacing > 1.4 * layout.asked and layout.spacing < fifty.pixel_size()
    _, info = blur_for_camera(sky, fifty, return_info=True)
    assert not info.notes
    # an 8 mm frame's grid, capped to render pixels apart: said
    monkeypatch.setattr(window_grid, "MAX_NODES", 2_000)
    out, info = blur_for_camera(sky, Camera(euler_xyz_matrix((90, 0, 0)), lens_mm=8, **FRAME), return_info=True)
    assert np.isfinite(out).all() and "capped at 2,000 nodes" in info.notes[0]


def test_a_very_wide_lens_on_a_large_source_keeps_to_the_reads_allowed():
    """Each node holds the mean of s x s reads; past `MAX_READS` in all, a node takes fewer."""
    for lens, width in ((2, 8192), (1, 16384), (24, 16384)):
        cam = Camera(euler_xyz_matrix((90, 0, 30)), lens_mm=lens, focus_distance=0.5, fstop=1.4,
                     resolution_x=1920, resolution_y=1080)
        layout = grid_layout(cam, width)
        assert layout.nodes <= 1.01 * MAX_NODES and layout.subsamples >= 1
        assert layout.nodes * layout.subsamples ** 2 <= MAX_READS


def test_the_same_request_twice_reuses_its_grid(forest, monkeypatch):
    import cubefilt_core.window_grid as window_grid

    cam = CAMERAS["100mm 3 blades"]
    _, info = blur_for_camera(forest, cam, plate=True, return_info=True)
    compute, calls = window_grid._compute_grid, []
    monkeypatch.setattr(window_grid, "_compute_grid", lambda *a: calls.append(1) or compute(*a))
    _, again = blur_for_camera(forest, cam, plate=True, outside="source", return_info=True)
    np.testing.assert_array_equal(again.plate.pixels, info.plate.pixels)
    assert calls == []  # the plate of the same request: no second grid
    changed = forest.copy()
    changed[200, 300, 1] += 1.0  # one value differs: computed again
    blur_for_camera(changed, cam)
    blur_for_camera(forest, dataclasses.replace(cam, blades=4))
    assert calls == [1, 1]
