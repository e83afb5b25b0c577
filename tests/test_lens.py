"""cubefilt_core.lens (alpha from a camera) and the `cubefilt blur --lens/--fstop/--focus` flags."""

import math

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core.cli import main
from cubefilt_core.errors import InvalidCubeError
from cubefilt_core.imageio import read_image

# --------------------------------------------------------------------------- #
# coc_angle_deg and its inverses


def test_coc_angle_deg_worked_example():
    # 50 mm f/1.4: aperture 35.71 mm; seen from 0.5 m it subtends 2 atan(0.03571)
    assert cf.coc_angle_deg(50, 1.4, 0.5) == pytest.approx(4.0908170, abs=1e-6)
    assert cf.coc_angle_deg(50.0, 1.4, 0.25) == pytest.approx(8.1712336, abs=1e-6)


def test_coc_angle_deg_geometry():
    # the aperture edge seen from the focus point: a right triangle of legs D / 2 and s
    f_mm, n, s = 85.0, 2.0, 1.5
    radius = f_mm * 1e-3 / n / 2
    assert math.radians(cf.coc_angle_deg(f_mm, n, s)) / 2 == pytest.approx(math.atan2(radius, s), rel=1e-14)


def test_coc_angle_deg_monotonic():
    assert cf.coc_angle_deg(50, 1.4, 0.5) > cf.coc_angle_deg(50, 2.8, 0.5) > cf.coc_angle_deg(50, 2.8, 2.0)
    assert cf.coc_angle_deg(85, 2.8, 2.0) > cf.coc_angle_deg(50, 2.8, 2.0)
    # just beyond the focal length: the widest blur of f/N, 2 atan(1 / (2 N))
    assert cf.coc_angle_deg(50, 1.0, 0.050001) == pytest.approx(math.degrees(2 * math.atan(0.5)), rel=1e-4)


@pytest.mark.parametrize("f_mm, n, s", [(50, 1.4, 0.5), (24, 8.0, 10.0), (200, 2.8, 1.2), (50, 0.7, 0.06)])
def test_f_number_for_coc_is_the_inverse(f_mm, n, s):
    alpha = cf.coc_angle_deg(f_mm, n, s)
    assert cf.f_number_for_coc(alpha, f_mm, s) == pytest.approx(n, rel=1e-12)


@pytest.mark.parametrize("f_mm, n, s", [(50, 1.4, 0.5), (24, 8.0, 10.0), (200, 2.8, 1.2), (50, 0.7, 0.06)])
def test_focus_distance_for_coc_is_the_inverse(f_mm, n, s):
    alpha = cf.coc_angle_deg(f_mm, n, s)
    assert cf.focus_distance_for_coc(alpha, f_mm, n) == pytest.approx(s, rel=1e-12)


@pytest.mark.parametrize(
    "args, error, match",
    [
        ((0, 1.4, 0.5), InvalidCubeError,
         r"^focal_length_mm must be a positive finite number of millimetres; got 0\.$"),
        ((-50, 1.4, 0.5), InvalidCubeError, r"focal_length_mm .*; got -50\.$"),
        ((float("inf"), 1.4, 0.5), InvalidCubeError, r"focal_length_mm .*; got inf\.$"),
        (("50", 1.4, 0.5), TypeError, r"^focal_length_mm must be a real number of millimetres; got str\.$"),
        ((True, 1.4, 0.5), TypeError, r"focal_length_mm must be a real number .*; got bool\.$"),
        ((50, 0.0, 0.5), InvalidCubeError, r"^f_number must be a positive finite number of f-stops .*; got 0\.0\.$"),
        ((50, float("nan"), 0.5), InvalidCubeError, r"f_number .*; got nan\.$"),
        ((50, None, 0.5), TypeError, r"f_number must be a real number .*; got NoneType\.$"),
        ((50, 1.4, -1), InvalidCubeError, r"^focus_distance_m must be a positive finite number of metres; got -1\.$"),
        ((50, 1.4, 0.05), InvalidCubeError,
         r"^focus_distance_m must exceed the focal length \(0\.05 m\): a thin lens cannot focus closer"),
        ((50, 1.4, 0.03), InvalidCubeError, r"got 0\.03\.$"),
    ],
)
def test_coc_angle_deg_invalid(args, error, match):
    with pytest.raises(error, match=match):
        cf.coc_angle_deg(*args)


def test_errors_are_value_errors_and_cubefilt_errors():
    with pytest.raises(ValueError):
        cf.coc_angle_deg(50, 1.4, 0.01)
    with pytest.raises(cf.CubefiltError):
        cf.f_number_for_coc(10.0, 50, 0.01)


@pytest.mark.parametrize("alpha, match", [(0.0, r"alpha_deg must be in \(0, 180\]"),
                                          (180.0, r"alpha_deg must be below 180 degrees"),
                                          (200, r"got 200"), ("5", r"alpha_deg must be a real number")])
def test_inverses_alpha_invalid(alpha, match):
    error = TypeError if isinstance(alpha, str) else InvalidCubeError
    with pytest.raises(error, match=match):
        cf.f_number_for_coc(alpha, 50, 1.0)
    with pytest.raises(error, match=match):
        cf.focus_distance_for_coc(alpha, 50, 1.4)


def test_focus_distance_for_coc_beyond_the_lens_invalid():
    widest = math.degrees(2 * math.atan(1 / 2.8))  # f/1.4 focused at f
    assert cf.focus_distance_for_coc(widest * 0.999, 50, 1.4) > 0.05
    with pytest.raises(
        InvalidCubeError,
        match=r"^alpha_deg must be below 39\.3076 degrees at f/1\.4: .* as close as a lens can focus; got 40\.$",
    ):
        cf.focus_distance_for_coc(40, 50, 1.4)


def test_f_number_for_coc_focus_invalid():
    with pytest.raises(InvalidCubeError, match=r"focus_distance_m must exceed the focal length"):
        cf.f_number_for_coc(5.0, 50, 0.04)


# --------------------------------------------------------------------------- #
# camera_coc_angle_deg


def test_camera_coc_angle_deg_cycles_ignores_unit_scale():
    # Cycles: aperture radius lens * 1e-3 / (2 fstop) scene units, focus distance in scene units
    expected = math.degrees(2 * math.atan(50e-3 / (2 * 1.4 * 0.5)))
    for scale in (1.0, 0.01, 3.0):
        assert cf.camera_coc_angle_deg(50, 1.4, 0.5, scale) == pytest.approx(expected, rel=1e-14)
    assert cf.camera_coc_angle_deg(50, 1.4, 0.5) == pytest.approx(cf.coc_angle_deg(50, 1.4, 0.5), rel=1e-14)


def test_camera_coc_angle_deg_physical_uses_metres():
    # 50 units of 1 cm are 0.5 m
    assert cf.camera_coc_angle_deg(50, 1.4, 50.0, 0.01, model="physical") == pytest.approx(
        cf.coc_angle_deg(50, 1.4, 0.5), rel=1e-14
    )
    # Cycles itself would blur 50 cm-units by the aperture of 50e-3 units: 100x less
    assert (
        cf.camera_coc_angle_deg(50, 1.4, 50.0, 0.01)
        < cf.camera_coc_angle_deg(50, 1.4, 50.0, 0.01, model="physical") / 90
    )


def test_camera_coc_angle_deg_cycles_allows_focus_within_the_lens():
    # Cycles renders a 50 mm camera focused at 3 cm; only the physical model refuses it
    assert cf.camera_coc_angle_deg(50, 1.4, 0.03) == pytest.approx(
        math.degrees(2 * math.atan(50e-3 / (2 * 1.4 * 0.03)))
    )
    with pytest.raises(InvalidCubeError,
                       match=r"^focus_distance \* unit_scale must exceed the focal length \(0\.05 m\)"):
        cf.camera_coc_angle_deg(50, 1.4, 0.03, model="physical")


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"lens_mm": 0}, InvalidCubeError, r"^lens_mm must be a positive finite number of millimetres; got 0\.$"),
        ({"fstop": -2}, InvalidCubeError, r"^fstop must be a positive finite number of f-stops .*; got -2\.$"),
        ({"focus_distance": 0.0}, InvalidCubeError,
         r"^focus_distance must be a positive finite number of scene units; got 0\.0\.$"),
        ({"unit_scale": 0}, InvalidCubeError,
         r"^unit_scale must be a positive finite number of metres per scene unit; got 0\.$"),
        ({"unit_scale": "1"}, TypeError, r"^unit_scale must be a real number of metres per scene unit; got str\.$"),
        ({"model": "eevee"}, InvalidCubeError, r"^model must be one of 'cycles', 'physical'; got 'eevee'\.$"),
    ],
)
def test_camera_coc_angle_deg_invalid(kwargs, error, match):
    args = {"lens_mm": 50, "fstop": 1.4, "focus_distance": 0.5, "unit_scale": 1.0, **kwargs}
    with pytest.raises(error, match=match):
        cf.camera_coc_angle_deg(**args)


def test_lens_does_not_import_bpy_or_openimageio():
    import subprocess
    import sys

    code = (
        "import sys, cubefilt_core.lens\n"
        "assert 'bpy' not in sys.modules and 'OpenImageIO' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# --------------------------------------------------------------------------- #
# the command line


def test_blur_with_lens_flags_equals_alpha(small_equirect, tmp_path, capsys):
    path, img = small_equirect
    out = tmp_path / "lens.exr"
    assert main(["blur", str(path), str(out), "--lens", "50", "--fstop", "1.4", "--focus", "0.1",
                 "--method", "angular"]) == 0
    alpha = cf.coc_angle_deg(50, 1.4, 0.1)
    result, _ = read_image(out)
    np.testing.assert_allclose(result, cf.blur_equirect(img, alpha, "angular"), rtol=1e-6)
    printed = capsys.readouterr().out
    assert f"alpha {alpha:.4g} deg: a 50 mm lens at f/1.4 focused at 0.1 m" in printed
    assert f"alpha {alpha:g} deg, method angular" in printed


def test_blur_with_lens_flags_quiet(small_equirect, tmp_path, capsys):
    path, _ = small_equirect
    args = ["blur", str(path), str(tmp_path / "o.exr"), "--lens", "35", "--fstop", "2", "--focus", "0.3",
            "--method", "imitation", "--quiet"]
    assert main(args) == 0
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize(
    "flags, text",
    [
        ([], "the following arguments are required: --alpha (or --lens, --fstop and --focus together)"),
        (["--alpha", "5", "--lens", "50"],
         "give either --alpha or --lens/--fstop/--focus, not both; got --alpha and --lens"),
        (["--alpha", "5", "--lens", "50", "--fstop", "2", "--focus", "1"],
         "not both; got --alpha and --lens, --fstop, --focus"),
        (["--lens", "50"], "--lens, --fstop and --focus go together; missing --fstop, --focus"),
        (["--fstop", "2", "--focus", "1"], "go together; missing --lens"),
        (["--lens", "50", "--fstop", "1.4", "--focus", "0.05"],
         "--focus must exceed the focal length (0.05 m): a lens cannot focus closer than its focal length; got 0.05"),
        (["--lens", "0", "--fstop", "1.4", "--focus", "1"],
         "argument --lens: must be a positive number of millimetres; got 0"),
        (["--lens", "50", "--fstop", "f/2", "--focus", "1"],
         "argument --fstop: must be a positive number of f-stops; got 'f/2'"),
        (["--lens", "50", "--fstop", "2", "--focus", "inf"],
         "argument --focus: must be a positive number of metres; got inf"),
    ],
)
def test_blur_lens_usage_errors_exit_2(flags, text, tmp_path, capsys):
    missing = tmp_path / "missing.exr"  # never read: usage errors come first
    with pytest.raises(SystemExit) as exit_info:
        main(["blur", str(missing), str(tmp_path / "o.exr"), *flags])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert text in err and "usage: cubefilt blur" in err
