"""The NumPy OpenEXR writer (`cubefilt_core.exr`), read back by OpenImageIO (OpenEXR's own reader): bit for bit."""

from __future__ import annotations

import os

import numpy as np
import OpenImageIO as oiio
import pytest

from cubefilt_core.errors import CubefiltError
from cubefilt_core.exr import HALF_MAX, write_exr


def read_back(path) -> tuple[np.ndarray, object]:
    image = oiio.ImageInput.open(str(path))
    assert image is not None, oiio.geterror()
    try:
        spec = image.spec()
        return image.read_image(format=oiio.FLOAT), spec
    finally:
        image.close()


def hdr_sky(shape, seed=0) -> np.ndarray:
    """A sky with a 35 000 sun, a 1e-3 night and exact zeros: the range a blurred HDRI holds."""
    rng = np.random.default_rng(seed)
    img = (rng.random(shape) ** 4 * 3).astype(np.float32)
    img[0, 0] = (35000.0, 1e-3, 0.0)
    img[-1, -1] = (np.float32(1.5e-40), 65504.0, 1e5)  # a subnormal, half's largest, past it
    return img


@pytest.mark.parametrize("shape", [(1, 1, 3), (15, 7, 3), (16, 8, 3), (17, 33, 3), (128, 256, 3)],
                         ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("compress", [True, False], ids=["zip", "raw"])
def test_written_floats_read_back_exactly(tmp_path, shape, compress):
    img = hdr_sky(shape)
    path = tmp_path / "sky.exr"
    write_exr(path, img, compress=compress)
    back, spec = read_back(path)
    assert (spec.width, spec.height, spec.nchannels) == (shape[1], shape[0], 3)
    assert list(spec.channelnames) == ["R", "G", "B"]
    assert spec.format == oiio.FLOAT
    assert spec.get_string_attribute("compression") == ("zip" if compress else "none")
    np.testing.assert_array_equal(back, img)


@pytest.mark.parametrize("fill_lines", [7, 40])
@pytest.mark.parametrize("compress", [True, False], ids=["zip", "raw"])
def test_raw_lines_written_a_buffer_fill_at_a_time_read_back_exactly(tmp_path, monkeypatch, compress, fill_lines):
    # a raw file is written from one small buffer filled again and again: fills smaller than a block of ZIP
    # lines (one block each) and of two blocks, the last fill and the last block short
    from cubefilt_core import exr

    img = hdr_sky((53, 10, 3), seed=4)
    monkeypatch.setattr(exr, "_RAW_CHUNK_VALUES", 10 * 3 * fill_lines)
    monkeypatch.setattr(exr, "_WORTH_IT", 0.0)  # nothing is worth compressing: every block raw
    write_exr(tmp_path / "sky.exr", img, compress=compress)
    np.testing.assert_array_equal(read_back(tmp_path / "sky.exr")[0], img)
    assert os.path.getsize(tmp_path / "sky.exr") < img.nbytes + 16 * len(img) + 512  # raw: floats, offsets, header


def test_smooth_images_compress_and_noise_is_stored_raw(tmp_path):
    # a blurred sky is smooth: ZIP makes it several times smaller; white noise does not compress, and such
    # blocks are kept raw (the reader tells them apart by their size), still exact
    y = np.linspace(0.0, 1.0, 64, dtype=np.float32)[:, None, None]
    x = np.linspace(0.0, 1.0, 128, dtype=np.float32)[None, :, None]
    smooth = np.broadcast_to(y * 2 + x, (64, 128, 3)).copy()
    write_exr(tmp_path / "smooth.exr", smooth)
    assert os.path.getsize(tmp_path / "smooth.exr") < smooth.nbytes / 2
    # random bit patterns with the exponent's top bit clear: finite floats, about 31 random bits each
    bits = np.random.default_rng(2).integers(0, 2**32, (64, 128, 3), dtype=np.uint64).astype(np.uint32)
    noise = (bits & np.uint32(0xBFFFFFFF)).view(np.float32)
    write_exr(tmp_path / "noise.exr", noise)
    size = os.path.getsize(tmp_path / "noise.exr")
    assert noise.nbytes < size < noise.nbytes + 1024  # every block raw: the floats plus header and offsets
    np.testing.assert_array_equal(read_back(tmp_path / "noise.exr")[0], noise)
    np.testing.assert_array_equal(read_back(tmp_path / "smooth.exr")[0], smooth)


def test_levels_and_threads_change_the_size_not_the_pixels(tmp_path):
    img = hdr_sky((40, 80, 3), seed=3)
    for level, threads in ((1, 1), (4, 2), (9, 3)):
        path = tmp_path / f"l{level}.exr"
        write_exr(path, img, level=level, threads=threads)
        np.testing.assert_array_equal(read_back(path)[0], img)


def test_other_dtypes_are_written_as_float32(tmp_path):
    img = hdr_sky((9, 18, 3)).astype(np.float64) + 1e-9  # rounds to nearest float32
    write_exr(tmp_path / "f64.exr", img)
    np.testing.assert_array_equal(read_back(tmp_path / "f64.exr")[0], img.astype(np.float32))
    half = hdr_sky((9, 18, 3)).clip(0, 60000).astype(np.float16)
    write_exr(tmp_path / "f16.exr", half)
    np.testing.assert_array_equal(read_back(tmp_path / "f16.exr")[0], half.astype(np.float32))


@pytest.mark.parametrize("shape", [(1, 1, 3), (17, 33, 3), (128, 256, 3)], ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("compress", [True, False], ids=["zip", "raw"])
def test_half_floats_read_back_as_numpy_rounds_them(tmp_path, shape, compress):
    img = hdr_sky(shape)
    img[-1, -1, 2] = 6e-8  # half's smallest subnormal, in place of the value past its range
    path = tmp_path / "sky.exr"
    write_exr(path, img, compress=compress, half=True)
    back, spec = read_back(path)
    assert spec.format == oiio.HALF and (spec.width, spec.height, spec.nchannels) == (shape[1], shape[0], 3)
    np.testing.assert_array_equal(back, img.astype(np.float16).astype(np.float32))
    assert os.path.getsize(path) < img.nbytes / 2 + 16 * len(img) + 512


def test_half_refuses_values_it_cannot_hold(tmp_path):
    for bad, shown in ((1e5, r"values up to 1e\+05"), (np.inf, "values up to inf"), (np.nan, "NaN")):
        img = np.ones((4, 8, 3), np.float32)
        img[2, 3, 1] = bad
        with pytest.raises(CubefiltError, match=rf"finite and within \+-65504.*got {shown}: write them as 32"):
            write_exr(tmp_path / "x.exr", img, half=True)
    assert os.listdir(tmp_path) == []


def test_half_auto_writes_16_bit_where_every_value_fits_else_32_bit(tmp_path):
    img = hdr_sky((8, 16, 3))
    img = img / img.max() * HALF_MAX  # the largest value half holds
    write_exr(tmp_path / "fits.exr", img, half="auto")
    back, spec = read_back(tmp_path / "fits.exr")
    assert spec.format == oiio.HALF
    np.testing.assert_array_equal(back, img.astype(np.float16).astype(np.float32))
    img[3, 5, 0] = 1e5  # a sun past it: the whole image in 32-bit floats, bit for bit
    write_exr(tmp_path / "sun.exr", img, half="auto")
    back, spec = read_back(tmp_path / "sun.exr")
    assert spec.format == oiio.FLOAT
    np.testing.assert_array_equal(back, img.astype(np.float32))
    with pytest.raises(CubefiltError, match="half must be True, False or 'auto'"):
        write_exr(tmp_path / "x.exr", img, half="16")


def test_an_existing_file_is_replaced_and_a_failure_leaves_nothing(tmp_path):
    path = tmp_path / "sky.exr"
    path.write_bytes(b"old")
    img = hdr_sky((8, 16, 3))
    write_exr(path, img)
    np.testing.assert_array_equal(read_back(path)[0], img)
    with pytest.raises(OSError):
        write_exr(tmp_path / "no such folder" / "sky.exr", img)
    assert sorted(os.listdir(tmp_path)) == ["sky.exr"]


@pytest.mark.parametrize("pixels, level, message", [
    (np.zeros((4, 8), np.float32), 4, r"\(H, W, 3\) RGB image; got shape \(4, 8\)"),
    (np.zeros((4, 8, 4), np.float32), 4, r"got shape \(4, 8, 4\)"),
    (np.zeros((0, 8, 3), np.float32), 4, r"got shape \(0, 8, 3\)"),
    (np.zeros((4, 8, 3), np.float32), 0, "level must be an integer from 1 to 9; got 0"),
    (np.zeros((4, 8, 3), np.float32), 2.5, "got 2.5"),
])
def test_bad_input_says_what_is_allowed(tmp_path, pixels, level, message):
    with pytest.raises(CubefiltError, match=message):
        write_exr(tmp_path / "x.exr", pixels, level=level)
    assert os.listdir(tmp_path) == []
