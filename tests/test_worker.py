"""The blur in a child process (`cubefilt_core.service.worker`): the add-on's blur without a thread in Blender."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import blender_path

import cubefilt_core as cf
from cubefilt_core.blur import BlurInfo
from cubefilt_core.region import region_from_list
from cubefilt_core.service.job import Stage
from cubefilt_core.service.request import BlurOptions, reduce_to_width
from cubefilt_core.service.worker import ProcessBlurJob, python_interpreter

pytestmark = pytest.mark.addon  # the add-on under the bpy module: make test-matrix runs it under every bpy

SESSION = Path(__file__).with_name("blender_crash_session.py")


def sky() -> np.ndarray:
    return (np.random.default_rng(0).random((64, 128, 3)) ** 4 * 5).astype(np.float32)


def run_to_end(job, timeout: float = 60.0) -> dict:
    results, start = {}, time.monotonic()
    while not (job.finished and job.stage == "done") and time.monotonic() - start < timeout:
        for name, value in job.take_results():
            results[name] = value
        if job.finished and job.error is not None:
            break
        time.sleep(0.01)
    for name, value in job.take_results():
        results[name] = value
    return results


def test_python_interpreter_is_found_here():
    assert python_interpreter() is not None


def test_the_child_runs_this_python_with_its_numpy_and_this_core():
    """Under every bpy (Python 3.11 or 3.13, NumPy 1 or 2) the child is the same Python, NumPy and cubefilt_core."""
    import sys

    from cubefilt_core.service.worker import _package_root

    probe = "import sys, numpy, cubefilt_core; print(sys.version_info[:2], numpy.__version__, cubefilt_core.__file__)"
    env = dict(os.environ, PYTHONPATH=_package_root())
    env.pop("PYTHONHOME", None)
    out = subprocess.run([python_interpreter(), "-c", probe], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"{sys.version_info[:2]} {np.__version__} {cf.__file__}"


def test_the_child_is_pointed_at_the_folder_holding_this_core():
    # what PYTHONPATH gets: the entry that holds the package (here the repository), not the package itself;
    # an editable install or a start in the repository would hide a wrong one, an installed extension not
    from pathlib import Path

    from cubefilt_core.service.worker import _package_root

    assert Path(_package_root()) / "cubefilt_core" == Path(cf.__file__).resolve().parent


def test_stages_give_what_blur_equirect_gives_in_process():
    img = sky()
    region = [[1.0, 0.0, 0.0, 40.0]]
    job = ProcessBlurJob(img, [Stage("preview", 64, BlurOptions(20.0, "exact")),
                               Stage("final", 128, BlurOptions(20.0, "auto", "bright_rim", region=region))]).start()
    results = run_to_end(job)
    assert job.error is None and set(results) == {"preview", "final"} and job.fraction == 1.0
    preview, info = results["preview"]
    np.testing.assert_array_equal(preview, cf.blur_equirect(reduce_to_width(img, 64), 20.0, "exact"))
    final, info = results["final"]
    expected, expected_info = cf.blur_equirect(img, 20.0, "auto", profile="bright_rim",
                                               where=region_from_list(region), return_info=True)
    np.testing.assert_array_equal(final, expected)
    assert info.profile == expected_info.profile and info.grid == "equirect"
    assert info.computed_fraction == expected_info.computed_fraction


@pytest.mark.parametrize("runner", ["process", "thread"])
def test_a_stage_with_a_file_is_written_by_the_job_exactly(tmp_path, runner):
    # the final's EXR is written off the caller's thread, before the result is handed over; a child process
    # hands over no second copy of the pixels
    import OpenImageIO as oiio

    from cubefilt_core.service.job import BlurJob

    img = sky()
    path = str(tmp_path / "final.exr")
    stages = [Stage("preview", 64, BlurOptions(20.0, "exact")), Stage("final", 128, BlurOptions(20.0), path)]
    job = (ProcessBlurJob if runner == "process" else BlurJob)(img, stages).start()
    results = run_to_end(job)
    assert job.error is None and set(results) == {"preview", "final"}
    assert results["preview"][0] is not None
    if runner == "process":
        assert results["final"][0] is None
    image = oiio.ImageInput.open(path)
    written = image.read_image(format=oiio.FLOAT)
    image.close()
    np.testing.assert_array_equal(written, cf.blur_equirect(img, 20.0).astype(np.float32))
    assert sorted(os.listdir(tmp_path)) == ["final.exr"]


def test_cancel_kills_the_child_and_leaves_nothing():
    img = np.tile(sky(), (8, 8, 1))  # 512 x 1024: the cube method takes seconds
    job = ProcessBlurJob(img, [Stage("final", 1024, BlurOptions(30.0, "angular"))]).start()
    time.sleep(0.3)
    folder = job._folder
    job.cancel()
    assert job.finished and job.take_results() == [] and not folder.exists()


def test_an_error_in_the_child_is_reported():
    job = ProcessBlurJob(sky(), [Stage("final", 128, BlurOptions(200.0, "exact"))]).start()
    run_to_end(job)
    # the child's CubefiltError comes back as one, with its message alone (no type name for the artist)
    assert isinstance(job.error, cf.CubefiltError)
    assert str(job.error).startswith("alpha_deg must be in (0, 180]")


def test_anything_else_the_child_raises_comes_back_as_a_bug_with_its_type():
    job = ProcessBlurJob(sky(), [Stage("final", 128, BlurOptions("twenty", "exact"))]).start()
    run_to_end(job)
    assert isinstance(job.error, RuntimeError) and not isinstance(job.error, cf.CubefiltError)
    assert str(job.error).startswith("TypeError: alpha_deg must be a real number")


def test_blur_info_survives_json():
    _, info = cf.blur_equirect(sky(), 40.0, tolerance=0.05, profile=[1.0, 2.0], return_info=True)
    assert BlurInfo.from_dict(json.loads(json.dumps(info.to_dict()))) == info


@pytest.mark.blender
@pytest.mark.ui
@pytest.mark.slow
def test_operators_with_temp_override_during_blurs_do_not_crash_blender(tmp_path):
    # Blender 3.4.1 under Xvfb: a screenshot operator every 50 ms from a timer while three blurs compute
    out = tmp_path / "crash.json"
    proc = subprocess.run(
        [shutil.which("xvfb-run"), "-a", "-s", "-screen 0 1280x800x24", blender_path(), "--factory-startup",
         "--python", str(SESSION), "--", str(out)],
        capture_output=True, text=True, timeout=400, env=dict(os.environ, HOME=str(tmp_path)),
    )
    assert proc.returncode == 0 and out.exists(), f"rc {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    log = json.loads(out.read_text())
    assert log["job"] == "ProcessBlurJob"
    assert log["blurs"] == [[10.0, "angular"], [11.0, "angular"], [12.0, "angular"]]
    assert log["shots_while_blurring"] >= 10
    print(f"\ncrash test: {log['shots_while_blurring']} screenshots with temp_override while 3 blurs ran; no crash")
