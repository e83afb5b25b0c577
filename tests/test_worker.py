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
from conftest import blender_buffer, blender_path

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


def gone(folder: Path, timeout: float = 30.0) -> bool:
    """Whether `folder` is removed within `timeout` (`worker.remove_folder` removes it in a child process)."""
    start = time.monotonic()
    while folder.exists() and time.monotonic() - start < timeout:
        time.sleep(0.02)
    return not folder.exists()


def test_a_folder_is_removed_without_waiting_for_it(tmp_path):
    from cubefilt_core.service.worker import remove_folder

    folder = tmp_path / "job"
    (folder / "deep").mkdir(parents=True)
    np.save(folder / "deep" / "input.npy", sky())
    remove_folder(folder)
    assert gone(folder) and tmp_path.exists()


def test_python_interpreter_is_found_here():
    assert python_interpreter() is not None


def test_the_child_runs_this_python_with_its_numpy_and_this_core():
    """Under every bpy (Python 3.11 or 3.13, NumPy 1 or 2) the child is the same Python, NumPy and cubefilt_core."""
    import sys

    from cubefilt_core.service.child_process import package_root

    probe = "import sys, numpy, cubefilt_core; print(sys.version_info[:2], numpy.__version__, cubefilt_core.__file__)"
    env = dict(os.environ, PYTHONPATH=package_root())
    env.pop("PYTHONHOME", None)
    out = subprocess.run([python_interpreter(), "-c", probe], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"{sys.version_info[:2]} {np.__version__} {cf.__file__}"


def test_the_child_is_pointed_at_the_folder_holding_this_core():
    # what PYTHONPATH gets: the entry that holds the package (here the repository), not the package itself;
    # an editable install or a start in the repository would hide a wrong one, an installed extension not
    from pathlib import Path

    from cubefilt_core.service.child_process import package_root

    assert Path(package_root()) / "cubefilt_core" == Path(cf.__file__).resolve().parent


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


def _unfilled_job(img: np.ndarray, stages: list[Stage] | None = None, runner: str = "process", **layout):
    """A job for an application's raw buffer (Blender's layout) the size of `img`; its input not yet made."""
    from cubefilt_core.service.job import BlurJob
    from cubefilt_core.service.source import RawLayout

    stages = stages or [Stage("final", img.shape[1], BlurOptions(20.0, "exact"))]
    return (ProcessBlurJob if runner == "process" else BlurJob)(
        None, stages, layout=RawLayout("sky.exr", img.shape[1], img.shape[0], 4, **layout))


def _fill(job, img: np.ndarray):
    """`job`'s input made a chunk a step and filled with `img` as the add-on does (`blender_buffer`); not started."""
    buffer = job.allocate_input(0.0)
    while buffer is None:
        assert 0.0 <= job.input_fraction < 1.0
        buffer = job.allocate_input(0.0)
    raw = blender_buffer(img)
    assert buffer.shape == raw.shape and buffer.dtype == np.float32 and job.input_fraction == 1.0
    assert not buffer.any()  # every page written once, with zeros
    buffer[:] = raw
    return job


def _raw_job(runner: str, img: np.ndarray, stages: list[Stage], **layout):
    """A job whose input is an application's raw buffer (RGBA, the bottom row first), filled and started."""
    return _fill(_unfilled_job(img, stages, runner, **layout), img).start()


@pytest.mark.parametrize("runner", ["process", "thread"])
def test_a_raw_buffer_is_prepared_by_the_job_which_tells_its_digest_first(runner):
    # the add-on's interactive blur hands over Blender's buffer: the job flips it, drops alpha, reduces it to
    # the blur's width, and tells the digest (the request's key) before any stage's result
    from cubefilt_core.service.request import pixels_digest
    from cubefilt_core.service.source import SourceInfo

    img = sky()
    job = _raw_job(runner, img, [Stage("preview", 32, BlurOptions(20.0, "exact")),
                                 Stage("final", 64, BlurOptions(20.0, "exact"))], output_width=64)
    results, start = {}, time.monotonic()
    while not (job.finished and job.stage == "done") and time.monotonic() - start < 60:
        for name, value in job.take_results():
            assert job.source is not None  # never a result before the digest
            results[name] = value
        time.sleep(0.01)
    results.update(job.take_results())
    reduced = reduce_to_width(img, 64)
    assert job.error is None and job.source == SourceInfo(pixels_digest(reduced), None)
    np.testing.assert_array_equal(results["final"][0], cf.blur_equirect(reduced, 20.0, "exact"))
    np.testing.assert_array_equal(results["preview"][0], cf.blur_equirect(reduce_to_width(img, 32), 20.0, "exact"))


@pytest.mark.parametrize("runner", ["process", "thread"])
def test_a_nan_in_a_raw_buffer_is_the_artists_error_or_black_with_a_note(runner):
    img = sky()
    img[5, 7] = np.nan
    job = _raw_job(runner, img, [Stage("final", 128, BlurOptions(20.0, "exact"))])
    run_to_end(job)
    assert isinstance(job.error, cf.CubefiltError) and job.source is None
    assert "1 pixel of 'sky.exr' is not a number (NaN) or infinite, the first at column 7, row 5" in str(job.error)
    job = _raw_job(runner, img, [Stage("final", 128, BlurOptions(20.0, "exact"))], invalid_as_black=True)
    results = run_to_end(job)
    assert job.error is None and "1 pixel of 'sky.exr' (NaN or infinite) blurred as black" in job.source.note
    black = img.copy()
    black[5, 7] = 0
    np.testing.assert_array_equal(results["final"][0], cf.blur_equirect(black, 20.0, "exact"))


def test_the_input_file_is_written_in_steps_before_it_is_mapped(monkeypatch):
    # its space reserved first (a full disk is an OSError, not a crash as the map is filled), a chunk per step
    from cubefilt_core.service import job as cf_job
    from cubefilt_core.service import worker
    from cubefilt_core.service.source import RawLayout

    monkeypatch.setattr(worker, "INPUT_CHUNK_BYTES", 4096)
    monkeypatch.setattr(cf_job, "INPUT_CHUNK_BYTES", 4096)
    layout = RawLayout("sky.exr", 128, 64, 4)
    job = ProcessBlurJob(None, [Stage("final", 128, BlurOptions(20.0))], layout=layout)
    sizes, fractions = [], []
    while (buffer := job.allocate_input(0.0)) is None:
        sizes.append((job._folder / "input.npy").stat().st_size)
        fractions.append(job.input_fraction)
    chunks = 4 * layout.values // 4096  # written a chunk a step, then the map touched a chunk a step
    assert len(sizes) == 2 * chunks - 1 and sizes[:chunks] == sorted(set(sizes[:chunks]))
    assert set(sizes[chunks - 1:]) == {sizes[-1]} and sizes[-1] >= 4 * layout.values
    assert fractions == sorted(fractions) and 0 < fractions[0] < fractions[-1] < 1
    assert buffer.size == layout.values and job.input_fraction == 1.0
    buffer[:] = np.arange(layout.values, dtype=np.float32)
    del buffer
    np.testing.assert_array_equal(np.load(job._folder / "input.npy"), np.arange(layout.values, dtype=np.float32))
    job.cancel()
    made = ProcessBlurJob(sky(), [Stage("final", 128, BlurOptions(20.0))], layout=layout)
    with pytest.raises(ValueError, match="has its input already"):
        made.allocate_input()
    made.cancel()


@pytest.mark.parametrize("refusal", [None, "EOPNOTSUPP", "ENOSPC"])
def test_the_input_s_space_is_reserved_or_written_and_a_full_disk_is_an_error(monkeypatch, refusal):
    # os.posix_fallocate where the file system has it, plain writes where it refuses; a full disk is an OSError
    # from allocate_input (before anything is mapped), which the add-on reports
    import errno

    from cubefilt_core.service.source import RawLayout

    if refusal is not None:
        def refuse(fd, offset, size):
            raise OSError(getattr(errno, refusal), os.strerror(getattr(errno, refusal)))
        monkeypatch.setattr(os, "posix_fallocate", refuse, raising=False)
    layout = RawLayout("sky.exr", 128, 64, 4)
    job = ProcessBlurJob(None, [Stage("final", 128, BlurOptions(20.0))], layout=layout)
    if refusal == "ENOSPC":
        with pytest.raises(OSError, match=os.strerror(errno.ENOSPC)):
            while job.allocate_input() is None:
                pass
        job.cancel()
        return
    while (buffer := job.allocate_input()) is None:
        pass
    assert buffer.size == layout.values and not buffer.any()
    buffer[:] = np.arange(layout.values, dtype=np.float32)
    del buffer
    np.testing.assert_array_equal(np.load(job._folder / "input.npy"), np.arange(layout.values, dtype=np.float32))
    job.cancel()


def test_a_job_starts_in_the_spare_child_and_its_end_starts_the_next():
    # the spare has Python, NumPy and the blur loaded before the click; one waits at a time
    from cubefilt_core.service import spare, worker

    worker.stop_spare()
    assert worker.warm_up()  # once, as the add-on does: every job's end starts the next spare from here on
    first = spare._spare
    assert first.poll() is None
    img = sky()
    job = ProcessBlurJob(img, [Stage("final", 128, BlurOptions(20.0, "exact"))]).start()
    assert job._proc is first and spare._spare is None
    results = run_to_end(job)
    assert job.error is None and first.returncode == 0
    np.testing.assert_array_equal(results["final"][0], cf.blur_equirect(img, 20.0, "exact"))
    following = spare._spare  # started as the job ended
    assert following is not None and following is not first and following.poll() is None
    assert worker.warm_up() and spare._spare is following  # one waits at a time
    following.stdin.close()  # as at the application's end: the spare reads the end of its stdin and exits
    assert following.wait(60) == 0
    worker.stop_spare()  # no more spares: a job's end starts none
    job = ProcessBlurJob(img, [Stage("final", 128, BlurOptions(20.0, "exact"))]).start()
    run_to_end(job)
    assert job.error is None and spare._spare is None


def test_a_raw_input_is_handed_to_the_spare_before_it_is_filled_and_run_only_at_start():
    # the spare makes the copy's memory ready while the parent fills the input; it runs nothing before start()
    from cubefilt_core.service import spare, worker

    worker.stop_spare()
    assert worker.warm_up()
    first, img = spare._spare, sky()
    job = _unfilled_job(img)
    job.allocate_input(0.0)  # one step: the folder is handed over at the first
    assert job._early is first and spare._spare is None
    time.sleep(0.5)
    assert first.poll() is None and not (job._folder / "status.json").exists()  # waiting for its start
    _fill(job, img).start()
    assert job._proc is first and job._early is None
    results = run_to_end(job)
    assert job.error is None and first.returncode == 0
    np.testing.assert_array_equal(results["final"][0], cf.blur_equirect(img, 20.0, "exact"))
    worker.stop_spare()


def test_a_job_cancelled_or_closed_after_handing_its_folder_ends_that_spare():
    from cubefilt_core.service import spare, worker

    for end in ("cancel", "close"):
        worker.stop_spare()
        assert worker.warm_up()
        first = spare._spare
        job = _unfilled_job(sky())
        job.allocate_input(0.0)  # one step: the folder handed over, the input not yet made
        assert job._early is first
        getattr(job, end)()
        assert first.wait(30) is not None and job._early is None and gone(job._folder)
        assert not job.finished and job.take_results() == []
    worker.stop_spare()


def test_the_child_copies_into_the_buffer_made_ready_and_drops_it(monkeypatch):
    from cubefilt_core.service import worker

    worker.stop_spare()  # the folder is not handed to a spare: this test runs the child's main itself
    img = sky()
    job = _fill(_unfilled_job(img), img)
    job._input = None
    ready = [worker._copy_buffer(job._folder)]
    assert ready[0].shape == img.shape and ready[0].dtype == np.float32
    given = []
    real = worker.prepare_pixels
    monkeypatch.setattr(worker, "prepare_pixels", lambda raw, layout, copy=None: given.append(copy) or real(
        raw, layout, copy))
    expected = ready[0]
    assert worker.main([str(job._folder)], ready) == 0
    assert given == [expected] and ready == []  # taken: the stages do not keep it alive
    from cubefilt_core.service.request import pixels_digest

    assert json.loads((job._folder / "source.json").read_text())["digest"] == pixels_digest(img)
    job.cancel()


def test_a_failure_to_tell_the_source_is_the_job_s_error_not_a_silent_end(monkeypatch):
    # the digest is made beside the blur, on a thread; the parent hands out nothing before it has it
    from cubefilt_core.service import worker

    worker.stop_spare()
    img = sky()
    job = _fill(_unfilled_job(img), img)
    job._input = None

    def full_disk(pixels):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(worker, "pixels_digest", full_disk)
    assert worker.main([str(job._folder)]) == 1
    failure = json.loads((job._folder / "error.json").read_text())
    assert failure["type"] == "OSError" and "No space left" in failure["message"]
    assert not (job._folder / "source.json").exists()
    job.cancel()


def test_a_spare_that_died_after_it_was_handed_the_folder_is_replaced_at_start():
    from cubefilt_core.service import spare, worker

    worker.stop_spare()
    assert worker.warm_up()
    first, img = spare._spare, sky()
    job = _unfilled_job(img)
    job.allocate_input(0.0)
    assert job._early is first
    first.kill()
    first.wait()
    _fill(job, img).start()
    assert job._proc is not first
    results = run_to_end(job)
    assert job.error is None
    np.testing.assert_array_equal(results["final"][0], cf.blur_equirect(img, 20.0, "exact"))
    worker.stop_spare()


def test_a_closed_job_reads_nothing_more():
    job = ProcessBlurJob(sky(), [Stage("final", 128, BlurOptions(20.0, "exact"))]).start()
    assert job.wait(60)  # its result on the disk, not taken
    job.close()  # the folder is removed by a child process: its files are there for a moment yet
    assert job.take_results() == [] and gone(job._folder)


def test_a_spare_started_for_another_core_is_not_used(monkeypatch, tmp_path):
    # started with another core on its path (an add-on updated since): a job starts a child of its own
    from cubefilt_core.service import child_process, spare, worker

    monkeypatch.setattr(child_process, "package_root", lambda: str(tmp_path))
    assert worker.warm_up()
    other = spare._spare
    monkeypatch.undo()
    assert other.poll() is None  # waiting, usable but for its environment
    img = sky()
    job = ProcessBlurJob(img, [Stage("final", 128, BlurOptions(20.0, "exact"))]).start()
    assert job._proc is not other and other.returncode is not None  # ended
    results = run_to_end(job)
    assert job.error is None
    np.testing.assert_array_equal(results["final"][0], cf.blur_equirect(img, 20.0, "exact"))


def test_a_spare_that_died_is_not_used():
    from cubefilt_core.service import spare, worker

    assert worker.warm_up()
    dead = spare._spare
    dead.kill()
    dead.wait()
    img = sky()
    job = ProcessBlurJob(img, [Stage("final", 128, BlurOptions(20.0, "exact"))]).start()
    assert job._proc is not dead
    results = run_to_end(job)
    assert job.error is None
    np.testing.assert_array_equal(results["final"][0], cf.blur_equirect(img, 20.0, "exact"))


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads the child's state from /proc (Linux)")
def test_a_spare_child_never_outlives_its_parent(tmp_path):
    # a parent that ends without any clean-up (a crash: no atexit) closes the spare's stdin; the spare exits
    script = ("import os, sys; from cubefilt_core.service import spare; assert spare.warm_up(); "
              "print(spare._spare.pid, flush=True); os._exit(0)")
    out = subprocess.run([python_interpreter(), "-c", script], capture_output=True, text=True, timeout=60,
                         env=dict(os.environ, PYTHONPATH=str(Path(cf.__file__).resolve().parents[1])))
    pid = int(out.stdout.split()[0])
    start = time.monotonic()

    def alive() -> bool:
        try:
            state = Path(f"/proc/{pid}/status").read_text()
        except OSError:
            return False
        return "State:\tZ" not in state

    while alive() and time.monotonic() - start < 30:
        time.sleep(0.05)
    assert not alive()


def test_a_job_cancelled_before_it_starts_leaves_nothing():
    from cubefilt_core.service.job import BlurJob
    from cubefilt_core.service.source import RawLayout

    layout = RawLayout("sky.exr", 128, 64, 4)
    job = ProcessBlurJob(None, [Stage("final", 128, BlurOptions(20.0))], layout=layout)
    assert job.allocate_input() is not None
    folder = job._folder
    job.cancel()
    assert gone(folder) and not job.finished and job.take_results() == []
    thread = BlurJob(None, [Stage("final", 128, BlurOptions(20.0))], layout=layout)
    thread.cancel()
    assert not thread.wait(0.1) and thread.take_results() == []


@pytest.mark.skipif(not hasattr(os, "getpriority"), reason="POSIX priorities (Windows: a priority class)")
def test_the_child_yields_the_cpu_to_the_application():
    # Blender's own thread first (its redraws under software GL stalled for 1.5 s beside an equal child)
    from cubefilt_core.service.child_process import NICENESS

    img = np.tile(sky(), (8, 8, 1))
    job = ProcessBlurJob(img, [Stage("final", 1024, BlurOptions(30.0, "angular"))]).start()
    want = min(19, os.getpriority(os.PRIO_PROCESS, 0) + NICENESS)
    start = time.monotonic()
    while os.getpriority(os.PRIO_PROCESS, job._proc.pid) != want and time.monotonic() - start < 30:
        time.sleep(0.02)
    assert os.getpriority(os.PRIO_PROCESS, job._proc.pid) == want
    job.cancel()


def test_cancel_kills_the_child_and_leaves_nothing():
    img = np.tile(sky(), (8, 8, 1))  # 512 x 1024: the cube method takes seconds
    job = ProcessBlurJob(img, [Stage("final", 1024, BlurOptions(30.0, "angular"))]).start()
    time.sleep(0.3)
    folder = job._folder
    job.cancel()
    assert job.finished and job.take_results() == [] and gone(folder)


def test_close_after_the_last_result_removes_the_folder_of_a_child_not_yet_exited():
    job = ProcessBlurJob(sky(), [Stage("final", 128, BlurOptions(20.0, "exact"))]).start()
    folder, results, start = job._folder, [], time.monotonic()
    while not results and time.monotonic() - start < 60:
        results = job.take_results()  # as the add-on: it stops polling at the result
        time.sleep(0.005)
    assert [name for name, _ in results] == ["final"]
    job.close()
    assert job.finished and gone(folder)
    job.close()  # twice: nothing more to do


def test_an_error_in_the_child_is_reported():
    job = ProcessBlurJob(sky(), [Stage("final", 128, BlurOptions(200.0, "exact"))]).start()
    run_to_end(job)
    assert gone(job._folder)  # its input and files are not left behind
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
