"""Tests of cubefilt_core.layout: layout detection, crosses, face-file names."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from cubefilt_core.errors import InvalidCubeError
from cubefilt_core.geometry import Face, cube_pixel_angle, face_directions
from cubefilt_core.layout import (
    CROSS_CELLS,
    LAYOUTS,
    cross_to_cube,
    cube_to_cross,
    detect_layout,
    face_file_paths,
)


def _random_cube(n: int, channels: int, dtype=np.float32, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (rng.random((6, n, n, channels)) + 0.5).astype(dtype)


def _seam_angles(cross: np.ndarray, n: int, occupied: set[tuple[int, int]]) -> list[float]:
    """Largest angle (radians) between touching texel rows/columns, per touching cell pair."""
    angles = []

    def worst(a: np.ndarray, b: np.ndarray) -> float:
        cos = np.clip(np.einsum("...k,...k->...", a, b), -1.0, 1.0)
        return float(np.arccos(cos).max())

    for r, c in sorted(occupied):
        if (r, c + 1) in occupied:  # left | right
            left = cross[r * n:(r + 1) * n, (c + 1) * n - 1]
            right = cross[r * n:(r + 1) * n, (c + 1) * n]
            angles.append(worst(left, right))
        if (r + 1, c) in occupied:  # top over bottom
            top = cross[(r + 1) * n - 1, c * n:(c + 1) * n]
            bottom = cross[(r + 1) * n, c * n:(c + 1) * n]
            angles.append(worst(top, bottom))
    return angles


# --------------------------------------------------------------------------- #
# detect_layout


def test_layouts_names():
    assert LAYOUTS == ("equirect", "hcross", "vcross", "faces")


@pytest.mark.parametrize(
    "height, width, expected",
    [
        (1, 2, "equirect"),
        (512, 1024, "equirect"),
        (3, 4, "hcross"),
        (768, 1024, "hcross"),
        (4, 3, "vcross"),
        (1024, 768, "vcross"),
    ],
)
def test_detect_layout_good_shapes(height, width, expected):
    assert detect_layout(height, width) == expected


@pytest.mark.parametrize(
    "height, width",
    [(100, 100), (300, 512), (512, 1000), (0, 0), (6, 4), (-1, -2)],
)
def test_detect_layout_invalid(height, width):
    with pytest.raises(InvalidCubeError, match=rf"{width}x{height} pixels \(width x height\)") as info:
        detect_layout(height, width)
    message = str(info.value)
    for allowed in ("2:1 equirect", "4:3 horizontal cross", "3:4 vertical cross", "six face files"):
        assert allowed in message


def test_detect_layout_invalid_is_value_error():
    with pytest.raises(ValueError):
        detect_layout(10, 10)


# --------------------------------------------------------------------------- #
# cube_to_cross / cross_to_cube


@pytest.mark.parametrize("layout, shape", [("hcross", (24, 32, 3)), ("vcross", (32, 24, 3))])
def test_cube_to_cross_shape(layout, shape):
    assert cube_to_cross(_random_cube(8, 3), layout).shape == shape


def test_cube_to_cross_default_is_hcross():
    cube = _random_cube(4, 1)
    np.testing.assert_array_equal(cube_to_cross(cube), cube_to_cross(cube, "hcross"))


@pytest.mark.parametrize("layout", ["hcross", "vcross"])
@pytest.mark.parametrize("n", [1, 5, 16])
@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64, np.uint8])
def test_cube_to_cross_round_trip(layout, n, channels, dtype):
    cube = _random_cube(n, channels, np.float64) * 100
    cube = cube.astype(dtype)
    cross = cube_to_cross(cube, layout)
    assert cross.dtype == dtype
    back = cross_to_cube(cross, layout)
    assert back.dtype == dtype
    np.testing.assert_array_equal(back, cube)


@pytest.mark.parametrize("layout", ["hcross", "vcross"])
def test_cube_to_cross_empty_cells_zero(layout):
    n = 4
    cross = cube_to_cross(_random_cube(n, 3), layout)
    (rows, cols), cells = CROSS_CELLS[layout]
    occupied = {(r, c) for r, c, _ in cells}
    assert len(occupied) == 6
    for r in range(rows):
        for c in range(cols):
            cell = cross[r * n:(r + 1) * n, c * n:(c + 1) * n]
            if (r, c) in occupied:
                assert (cell > 0).all()
            else:
                assert (cell == 0).all()


@pytest.mark.parametrize(
    "layout, face, cell, turns",
    [
        ("hcross", Face.PY, (0, 1), 0),
        ("hcross", Face.NX, (1, 0), 0),
        ("hcross", Face.PZ, (1, 1), 0),
        ("hcross", Face.PX, (1, 2), 0),
        ("hcross", Face.NZ, (1, 3), 0),
        ("hcross", Face.NY, (2, 1), 0),
        ("vcross", Face.PY, (0, 1), 0),
        ("vcross", Face.NX, (1, 0), 0),
        ("vcross", Face.PZ, (1, 1), 0),
        ("vcross", Face.PX, (1, 2), 0),
        ("vcross", Face.NY, (2, 1), 0),
        ("vcross", Face.NZ, (3, 1), 2),
    ],
)
def test_cube_to_cross_cell_placement(layout, face, cell, turns):
    n = 3
    cube = _random_cube(n, 2)
    cross = cube_to_cross(cube, layout)
    r, c = cell
    np.testing.assert_array_equal(cross[r * n:(r + 1) * n, c * n:(c + 1) * n], np.rot90(cube[face], turns))


@pytest.mark.parametrize("layout", ["hcross", "vcross"])
@pytest.mark.parametrize("n", [2, 7, 32])
def test_cube_to_cross_seamless(layout, n):
    # place the unit texel directions in the cross: wherever two cells touch,
    # the touching texels must be neighbours on the sphere (about one texel apart)
    cross = cube_to_cross(face_directions(n), layout)
    occupied = {(r, c) for r, c, _ in CROSS_CELLS[layout][1]}
    angles = _seam_angles(cross, n, occupied)
    assert len(angles) == 5  # 5 shared edges in either cross
    assert max(angles) < 2.5 * cube_pixel_angle(n)


def test_cube_to_cross_seam_check_detects_unrotated_face():
    # the seam check above would catch a vertical cross with -Z not turned
    n = 8
    dirs = face_directions(n)
    cross = cube_to_cross(dirs, "vcross")
    cross[3 * n:4 * n, n:2 * n] = dirs[Face.NZ]
    occupied = {(r, c) for r, c, _ in CROSS_CELLS["vcross"][1]}
    assert max(_seam_angles(cross, n, occupied)) > 2.5 * cube_pixel_angle(n)


def test_cube_to_cross_does_not_modify_input():
    cube = _random_cube(4, 3)
    before = cube.copy()
    cross = cube_to_cross(cube, "vcross")
    cross[...] = -1
    np.testing.assert_array_equal(cube, before)


def test_cross_to_cube_returns_copy():
    cross = cube_to_cross(_random_cube(4, 3), "hcross")
    before = cross.copy()
    faces = cross_to_cube(cross, "hcross")
    faces[...] = -1
    np.testing.assert_array_equal(cross, before)


@pytest.mark.parametrize(
    "layout, shape",
    [
        ("hcross", (32, 24, 3)),
        ("vcross", (24, 32, 3)),
        ("hcross", (24, 33, 3)),
        ("hcross", (2, 3, 3)),
        ("vcross", (8, 16, 3)),
    ],
)
def test_cross_to_cube_invalid_shape(layout, shape):
    height, width = shape[:2]
    with pytest.raises(InvalidCubeError, match=rf"{width}x{height} pixels.*allowed: 2:1 equirect"):
        cross_to_cube(np.zeros(shape, np.float32), layout)


def test_cross_to_cube_invalid_ndim():
    with pytest.raises(InvalidCubeError, match=r"img must have shape \(H, W, C\); got \(24, 32\)"):
        cross_to_cube(np.zeros((24, 32), np.float32))


@pytest.mark.parametrize("func", [cube_to_cross, cross_to_cube])
def test_cube_to_cross_invalid_layout(func):
    with pytest.raises(InvalidCubeError, match=r"layout must be 'hcross' or 'vcross'; got 'equirect'"):
        func(np.zeros((6, 2, 2, 3), np.float32), "equirect")


@pytest.mark.parametrize("shape", [(5, 4, 4, 3), (6, 4, 5, 3), (6, 4, 4)])
def test_cube_to_cross_invalid_shape(shape):
    with pytest.raises(InvalidCubeError, match=r"faces must have shape \(6, N, N, C\)"):
        cube_to_cross(np.zeros(shape, np.float32))


def test_cube_to_cross_invalid_type():
    with pytest.raises(TypeError, match="faces must be a numpy.ndarray; got list"):
        cube_to_cross([[0.0]])


# --------------------------------------------------------------------------- #
# face_file_paths


def test_face_file_paths_pattern():
    assert face_file_paths("out/sky_{face}.exr") == [
        "out/sky_px.exr",
        "out/sky_nx.exr",
        "out/sky_py.exr",
        "out/sky_ny.exr",
        "out/sky_pz.exr",
        "out/sky_nz.exr",
    ]


def test_face_file_paths_pattern_in_folder_name():
    assert face_file_paths("{face}/sky.png")[3] == "ny/sky.png"


@pytest.mark.parametrize("suffix", ["px", "nx", "py", "ny", "pz", "nz"])
def test_face_file_paths_any_face_suffix(suffix):
    expected = [os.path.join("a", "b", f"sky_{s}.hdr") for s in ("px", "nx", "py", "ny", "pz", "nz")]
    assert face_file_paths(os.path.join("a", "b", f"sky_{suffix}.hdr")) == expected


def test_face_file_paths_upper_case_suffix():
    assert face_file_paths("SKY_PZ.EXR") == [
        "SKY_PX.EXR",
        "SKY_NX.EXR",
        "SKY_PY.EXR",
        "SKY_NY.EXR",
        "SKY_PZ.EXR",
        "SKY_NZ.EXR",
    ]


def test_face_file_paths_path_like(tmp_path):
    paths = face_file_paths(tmp_path / "sky_px.exr")
    assert paths[5] == str(tmp_path / "sky_nz.exr")


@pytest.mark.parametrize("path", ["sky.exr", "sky_px_blur.exr", "skypx.exr", "sky_xx.exr"])
def test_face_file_paths_invalid(path):
    with pytest.raises(InvalidCubeError, match=r"name_\{px,nx,py,ny,pz,nz\}\.ext"):
        face_file_paths(path)


# --------------------------------------------------------------------------- #
# dependencies


def test_layout_does_not_import_openimageio():
    code = (
        "import sys, cubefilt_core.layout\n"
        "assert 'OpenImageIO' not in sys.modules, 'OpenImageIO imported'\n"
        "assert 'bpy' not in sys.modules, 'bpy imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
