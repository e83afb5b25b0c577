"""Hostile files for the CLI and `cubefilt_core.imageio`: a one-line error, the input untouched, nothing left behind.

The tests run as root in CI, where a chmod'ed read-only folder is still
writable: write failures are provoked another way there (a path under a
regular file, /proc, and a file-size limit that makes the write itself fail
half way).
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys

import numpy as np
import pytest

from cubefilt_core.cli import main
from cubefilt_core.errors import ImageIOError, InsufficientMemoryError
from cubefilt_core.imageio import ImageMeta, read_environment, read_image, write_environment, write_image


def _snapshot(folder) -> dict:
    """name -> (bytes, mtime_ns) of every file in a folder, hidden ones included."""
    out = {}
    for name in sorted(os.listdir(folder)):
        path = os.path.join(folder, name)
        if os.path.isfile(path):
            with open(path, "rb") as handle:
                out[name] = (handle.read(), os.stat(path).st_mtime_ns)
    return out


@pytest.fixture
def sky(tmp_path):
    img = np.random.default_rng(0).random((16, 32, 3)).astype(np.float32) + 0.1
    path = tmp_path / "sky.exr"
    write_image(path, img)
    return path


def _blur(capsys, *args) -> tuple[int, str]:
    code = main(["blur", *map(str, args)])
    err = capsys.readouterr().err
    return code, err


def _one_line_error(err: str, text: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("cubefilt: error: "), err
    assert text in lines[0], lines[0]


BAD_INPUTS = {
    "missing": (None, "no such file"),
    "truncated": ("truncate", "damaged or truncated"),
    "not an image": (b"this is not an image\n" * 10, "cannot read"),
    "empty": (b"", "cannot read"),
    "wrong extension": ("png-bytes", "cannot read"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_file(case, sky, tmp_path, capsys):
    content, text = BAD_INPUTS[case]
    path = tmp_path / "in.exr"
    if content == "truncate":
        data = sky.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    elif content == "png-bytes":
        write_image(tmp_path / "real.png", np.full((8, 16, 3), 0.5, np.float32))
        path.write_bytes((tmp_path / "real.png").read_bytes()[:40])
    elif content is not None:
        path.write_bytes(content)
    before = _snapshot(tmp_path)
    code, err = _blur(capsys, path, tmp_path / "out.exr", "--alpha", "10")
    assert code == 1
    _one_line_error(err, text)
    assert _snapshot(tmp_path) == before  # no output, no temporary file, input untouched


def test_unsupported_layout_and_layout_mismatch(tmp_path, capsys):
    write_image(tmp_path / "odd.exr", np.ones((10, 30, 3), np.float32))
    before = _snapshot(tmp_path)
    code, err = _blur(capsys, tmp_path / "odd.exr", tmp_path / "out.exr", "--alpha", "10")
    assert code == 1
    _one_line_error(err, "30x10 pixels (width x height) is not a supported environment layout")
    write_image(tmp_path / "eq.exr", np.ones((8, 16, 3), np.float32))
    before = _snapshot(tmp_path)
    code, err = _blur(capsys, tmp_path / "eq.exr", tmp_path / "out.exr", "--alpha", "10", "--layout", "hcross")
    assert code == 1
    _one_line_error(err, "was given as layout 'hcross'")
    assert _snapshot(tmp_path) == before


def test_nan_pixels_in_a_file(tmp_path, capsys):
    img = np.ones((8, 16, 3), np.float32)
    img[2, 5, 1] = np.nan
    write_image(tmp_path / "nan.exr", img)
    before = _snapshot(tmp_path)
    code, err = _blur(capsys, tmp_path / "nan.exr", tmp_path / "out.exr", "--alpha", "10", "--method", "angular")
    assert code == 1
    _one_line_error(err, "got 1 NaN/Inf value, the first (nan) at row 2, col 5, channel 1")
    assert "--nonfinite zero" in err
    assert _snapshot(tmp_path) == before
    code, _ = _blur(capsys, tmp_path / "nan.exr", tmp_path / "out.exr", "--alpha", "10", "--method", "angular",
                    "--nonfinite", "zero", "--quiet")
    assert code == 0 and np.isfinite(read_image(tmp_path / "out.exr")[0]).all()


def test_output_in_a_missing_folder_or_under_a_file(sky, tmp_path, capsys):
    before = _snapshot(tmp_path)
    code, err = _blur(capsys, sky, tmp_path / "nowhere" / "out.exr", "--alpha", "10")
    assert code == 1
    _one_line_error(err, "does not exist")
    code, err = _blur(capsys, sky, tmp_path / "sky.exr" / "out.exr", "--alpha", "10")
    assert code == 1
    _one_line_error(err, "is not a folder")
    code, err = _blur(capsys, sky, tmp_path / "out.xyz", "--alpha", "10")
    assert code == 1
    _one_line_error(err, "the extension must be one of")
    assert _snapshot(tmp_path) == before


def test_output_in_a_read_only_folder(sky, tmp_path, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        if not os.access(folder, os.W_OK):  # an ordinary user: the folder check refuses
            code, err = _blur(capsys, sky, folder / "out.exr", "--alpha", "10", "--method", "angular")
            assert code == 1
            _one_line_error(err, "is not writable")
        else:  # root writes anyway: a folder the kernel refuses to create files in
            code, err = _blur(capsys, sky, "/proc/cubefilt_out.exr", "--alpha", "10", "--method", "angular")
            assert code == 1
            _one_line_error(err, "cannot write '/proc/cubefilt_out.exr'")
            assert not os.path.exists("/proc/cubefilt_out.exr")
        assert os.listdir(folder) == [] and not any(n.startswith(".") for n in os.listdir("/proc") if "tmp-" in n)
    finally:
        folder.chmod(0o755)


def test_a_write_that_fails_half_way_leaves_nothing(tmp_path):
    # RLIMIT_FSIZE makes write() fail with EFBIG once the file reaches 4 kB (SIGXFSZ
    # ignored): a real I/O failure in the middle of OpenImageIO's write, even as root
    img = np.random.default_rng(1).random((64, 128, 3)).astype(np.float32)
    src = tmp_path / "big.exr"
    write_image(src, img)
    out_dir = tmp_path / "out"
    out_dir.mkdir()

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))

    before = _snapshot(tmp_path)
    run = subprocess.run(
        [sys.executable, "-B", "-m", "cubefilt_core", "blur", str(src), str(out_dir / "blurred.exr"),
         "--alpha", "20", "--method", "imitation", "--quiet"],
        capture_output=True, text=True, preexec_fn=limit, timeout=120,
    )
    assert run.returncode == 1, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cubefilt: error: cannot write"), run.stderr
    assert os.listdir(out_dir) == [], "partial output or temporary file left behind"
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("spelling", ["same", "dot", "symlink", "hardlink"])
def test_output_equal_to_input_is_refused(spelling, sky, tmp_path, capsys):
    target = {"same": sky, "dot": tmp_path / "." / "sky.exr", "symlink": tmp_path / "link.exr",
              "hardlink": tmp_path / "hard.exr"}[spelling]
    if spelling == "symlink":
        os.symlink(sky, target)
    elif spelling == "hardlink":
        os.link(sky, target)
    before = _snapshot(tmp_path)
    code, err = _blur(capsys, sky, target, "--alpha", "10")
    assert code == 1
    _one_line_error(err, "refusing to overwrite the input")
    assert _snapshot(tmp_path) == before


def test_six_face_output_equal_to_input_is_refused(tmp_path, capsys):
    faces = np.random.default_rng(3).random((6, 8, 8, 3)).astype(np.float32)
    write_environment(tmp_path / "sky_{face}.exr", faces, ImageMeta(), "faces")
    before = _snapshot(tmp_path)
    code, err = _blur(capsys, tmp_path / "sky_px.exr", tmp_path / "sky_{face}.exr", "--alpha", "10")
    assert code == 1
    _one_line_error(err, "refusing to overwrite the input")
    assert _snapshot(tmp_path) == before
    read_environment(tmp_path / "sky_px.exr")  # still a valid cube


def test_a_job_too_big_for_memory_is_refused_before_reading_or_writing(sky, tmp_path, capsys, monkeypatch):
    before = _snapshot(tmp_path)
    monkeypatch.setenv("CUBEFILT_MEMORY_LIMIT", "200k")
    code, err = _blur(capsys, sky, tmp_path / "out.exr", "--alpha", "10", "--method", "exact")
    assert code == 1
    _one_line_error(err, "needs about")
    assert "use method 'auto'" in err
    monkeypatch.setenv("CUBEFILT_MEMORY_LIMIT", "1k")
    code, err = _blur(capsys, sky, tmp_path / "out.exr", "--alpha", "10")
    assert code == 1
    _one_line_error(err, f"reading '{sky}' (32x16, 3 channels) needs about")
    assert _snapshot(tmp_path) == before


def test_imageio_write_failures_raise_imageio_errors_and_leave_nothing(tmp_path):
    img = np.ones((8, 16, 3), np.float32)
    with pytest.raises(ImageIOError, match=r"cannot write '/proc/x.exr'"):
        write_image("/proc/x.exr", img)
    write_image(tmp_path / "f.exr", img)
    with pytest.raises(ImageIOError, match="is not a folder"):
        write_image(tmp_path / "f.exr" / "g.exr", img)
    assert os.listdir(tmp_path) == ["f.exr"]


def test_imageio_forged_huge_header_is_refused_without_reading(tmp_path, monkeypatch):
    # an EXR whose header claims 20000 x 10000 float RGB (2.4 GB): refused from the header
    import struct

    path = tmp_path / "small.exr"
    write_image(path, np.ones((16, 32, 3), np.float32), ImageMeta())
    data = bytearray(path.read_bytes())
    for name in (b"dataWindow\0", b"displayWindow\0"):
        at = data.find(name) + len(name)
        at = data.find(b"\0", at) + 5  # past the type name and the size
        data[at : at + 16] = struct.pack("<4i", 0, 0, 19999, 9999)
    forged = tmp_path / "forged.exr"
    forged.write_bytes(bytes(data))
    monkeypatch.setenv("CUBEFILT_MEMORY_LIMIT", "1G")
    with pytest.raises(InsufficientMemoryError,
                       match=r"reading .*forged.exr' \(20000x10000, 3 channels\) needs about 2.4 GB"):
        read_image(forged)
