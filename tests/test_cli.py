"""The `cubefilt` command line: exit codes, messages, outputs."""

import subprocess
import sys

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core.cli import main
from cubefilt_core.imageio import read_environment, read_image, write_environment, write_image


@pytest.mark.parametrize("command", [[], ["blur"], ["info"], ["demo"], ["bench"]])
def test_help_on_every_command(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(command + ["--help"])
    assert exit_info.value.code == 0
    assert "usage: cubefilt" in capsys.readouterr().out


def test_blur_writes_the_blurred_equirect(small_equirect, tmp_path, capsys):
    path, img = small_equirect
    out = tmp_path / "out.exr"
    assert main(["blur", str(path), str(out), "--alpha", "30", "--method", "angular"]) == 0
    result, meta = read_image(out)
    np.testing.assert_allclose(result, cf.blur_equirect(img, 30.0, "angular"), rtol=1e-6)
    assert "method angular" in capsys.readouterr().out


def test_blur_keeps_a_cube_layout(tmp_path):
    faces = np.random.default_rng(1).random((6, 8, 8, 3)).astype(np.float32)
    src = tmp_path / "cube.exr"
    from cubefilt_core.imageio import ImageMeta

    write_environment(src, faces, ImageMeta(), "hcross")
    out = tmp_path / "cube_blur.exr"
    assert main(["blur", str(src), str(out), "--alpha", "40", "--method", "block", "--quiet"]) == 0
    result, meta = read_environment(out)
    assert meta.layout == "hcross"
    np.testing.assert_allclose(result, cf.blur_cube(faces, 40.0, "block"), rtol=1e-6)


@pytest.mark.parametrize(
    "args, text",
    [
        (["blur", "a.exr", "b.exr"], "the following arguments are required: --alpha"),
        (["blur", "a.exr", "b.exr", "--alpha", "0"], "must be in (0, 180] degrees; got 0"),
        (["blur", "a.exr", "b.exr", "--alpha", "wide"], "must be a number of degrees; got 'wide'"),
        (["blur", "a.exr", "b.exr", "--alpha", "10", "--method", "fast"], "invalid choice: 'fast'"),
        (["blur", "a.exr", "b.exr", "--alpha", "10", "--size", "-3"], "must be a positive integer; got -3"),
    ],
)
def test_usage_errors_exit_2(args, text, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(args)
    assert exit_info.value.code == 2
    assert text in capsys.readouterr().err


def test_processing_error_is_one_line_exit_1(tmp_path, capsys):
    code = main(["blur", str(tmp_path / "missing.exr"), str(tmp_path / "o.exr"), "--alpha", "10"])
    err = capsys.readouterr().err
    assert code == 1
    assert err.startswith("cubefilt: error: ") and "missing.exr" in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_blur_refuses_to_overwrite_its_input(small_equirect, capsys):
    path, img = small_equirect
    before = path.read_bytes()
    assert main(["blur", str(path), str(path), "--alpha", "10"]) == 1
    assert "input" in capsys.readouterr().err
    assert path.read_bytes() == before


def test_blur_size_with_cube_input_is_an_error(tmp_path, capsys):
    from cubefilt_core.imageio import ImageMeta

    src = tmp_path / "cube.exr"
    write_environment(src, np.ones((6, 4, 4, 3), np.float32), ImageMeta(), "vcross")
    assert main(["blur", str(src), str(tmp_path / "o.exr"), "--alpha", "10", "--size", "8"]) == 1
    assert "--size applies to equirect input" in capsys.readouterr().err


def test_info_reports_layout_and_nonfinite(tmp_path, capsys):
    img = np.ones((16, 32, 3), np.float32)
    img[3, 5, 1] = np.nan
    path = tmp_path / "nan.exr"
    write_image(path, img)
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "layout: equirect" in out and "nonfinite: 1" in out


def test_demo_writes_three_files(tmp_path):
    out = tmp_path / "demo"
    result = subprocess.run(
        [sys.executable, "-m", "cubefilt_core", "demo", "--out", str(out), "--alpha", "20"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    last = result.stdout.strip().splitlines()[-1]  # where the pictures are, and how to open the add-on
    assert str(out / "forest_before_after.png") in last and "World > Depth of Field Blur" in last
    assert "on the equirect grid at 1024 x 512" in result.stdout
    names = sorted(p.name for p in out.iterdir())
    assert names == ["forest_before_after.png", "forest_blur20.exr", "forest_blur20_preview.png"]
    blurred, _ = read_image(out / "forest_blur20.exr")
    assert blurred.shape == (512, 1024, 3) and np.isfinite(blurred).all()
    sheet, _ = read_image(out / "forest_before_after.png")
    assert sheet.shape == (2 * 512 + 8, 1024, 3)


def test_blur_for_a_camera_file_writes_its_frame_and_its_plate(small_equirect, tmp_path, capsys):
    import json

    from cubefilt_core.camera import Camera, euler_xyz_matrix
    from cubefilt_core.thin_lens import blur_for_camera

    path, img = small_equirect
    values = {"rotation_euler_deg": [90, 0, 30], "lens_mm": 24, "fstop": 1.4, "focus_distance": 0.05,
              "blades": 5, "blade_rotation_deg": 10, "ratio": 1.6, "resolution_x": 60, "resolution_y": 40}
    camera_file = tmp_path / "camera.json"
    camera_file.write_text(json.dumps(values))
    out, plate = tmp_path / "out.exr", tmp_path / "plate.exr"
    assert main(["blur", str(path), str(out), "--camera", str(camera_file), "--plate", str(plate)]) == 0
    assert "24 mm f/1.4, 5 blades, ratio 1.6" in capsys.readouterr().out
    camera = Camera(euler_xyz_matrix((90, 0, 30)), lens_mm=24, fstop=1.4, focus_distance=0.05, blades=5,
                    blade_rotation_deg=10, ratio=1.6, resolution_x=60, resolution_y=40)
    expected, info = blur_for_camera(img, camera, plate=True, return_info=True)
    np.testing.assert_allclose(read_image(out)[0], expected, rtol=1e-6)
    np.testing.assert_allclose(read_image(plate)[0], info.plate.pixels, rtol=1e-6)
    geometry = json.loads((tmp_path / "plate.exr.json").read_text())
    np.testing.assert_allclose(geometry["bounds"], info.plate.bounds)
    np.testing.assert_allclose(geometry["forward"], info.plate.forward)
    # a world texture read as Cubic: the frame as the cubic B-spline reads the source
    cubic = tmp_path / "cubic.exr"
    assert main(["blur", str(path), str(cubic), "--camera", str(camera_file), "--interpolation", "Cubic",
                 "--quiet"]) == 0
    np.testing.assert_allclose(read_image(cubic)[0], blur_for_camera(img, camera, interpolation="Cubic"), rtol=1e-6)
    assert np.abs(read_image(cubic)[0] - expected).max() > 1e-3 * np.abs(expected).max()


@pytest.mark.parametrize("extra, text", [
    (["--alpha", "3"], "--camera takes the lens from its file; drop --alpha"),
    (["--method", "exact"], "drop --method"),
])
def test_camera_file_usage_errors(small_equirect, tmp_path, capsys, extra, text):
    path, _ = small_equirect
    camera_file = tmp_path / "camera.json"
    camera_file.write_text('{"rotation_euler_deg": [90, 0, 0]}')
    with pytest.raises(SystemExit) as exit_info:
        main(["blur", str(path), str(tmp_path / "o.exr"), "--camera", str(camera_file), *extra])
    assert exit_info.value.code == 2 and text in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["blur", str(path), str(tmp_path / "o.exr"), "--alpha", "3", "--plate", str(tmp_path / "p.exr")])
    assert "--plate goes with --camera" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["blur", str(path), str(tmp_path / "o.exr"), "--alpha", "3", "--interpolation", "Cubic"])
    assert "--interpolation goes with --camera" in capsys.readouterr().err
