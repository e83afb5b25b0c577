"""Tests of cubefilt_core.imageio on real HDRIs (Blender's CC0 studio lights)."""

from __future__ import annotations

import dataclasses
import glob
import os
import re
import subprocess
import sys

import numpy as np
import OpenImageIO as oiio
import pytest

from cubefilt_core import imageio
from cubefilt_core.errors import CubefiltError, ImageIOError, InvalidCubeError
from cubefilt_core.geometry import directions_to_equirect_uv, face_directions
from cubefilt_core.imageio import (
    ImageMeta,
    image_info,
    read_environment,
    read_image,
    write_environment,
    write_image,
)
from cubefilt_core.layout import face_file_paths

EXAMPLE = os.path.join(os.path.dirname(__file__), os.pardir, "cubefilt_core", "data", "forest.exr")


# --------------------------------------------------------------------------- #
# helpers and fixtures


def _eotf(c: np.ndarray) -> np.ndarray:
    """The sRGB EOTF in closed form (IEC 61966-2-1), float64."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c < 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _oetf(v: np.ndarray) -> np.ndarray:
    """The inverse of `_eotf`, float64."""
    v = np.clip(np.asarray(v, dtype=np.float64), 0.0, 1.0)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)


def _oiio_write(path, pixels: np.ndarray, fmt: str, names=None, alpha=-1, unassociated=False) -> None:
    """Write `pixels` exactly as given with OpenImageIO (no cubefilt code involved)."""
    height, width, channels = pixels.shape
    spec = oiio.ImageSpec(width, height, channels, fmt)
    if names:
        spec.channelnames = names
        spec.alpha_channel = alpha
    if unassociated:
        spec.attribute("oiio:UnassociatedAlpha", 1)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec), out.geterror()
    assert out.write_image(np.ascontiguousarray(pixels)), out.geterror()
    out.close()


def _downsample(img: np.ndarray, k: int) -> np.ndarray:
    h, w, c = img.shape
    return img.reshape(h // k, k, w // k, k, c).mean(axis=(1, 3), dtype=np.float64).astype(np.float32)


@pytest.fixture(scope="module")
def forest() -> np.ndarray:
    """The bundled example sky, 1024x512 RGB float32, read once."""
    img, _ = read_image(EXAMPLE)
    return img


@pytest.fixture(scope="module")
def sky(forest) -> np.ndarray:
    """A real equirect HDRI, 128x64 (box-downsampled forest.exr)."""
    return _downsample(forest, 8)


@pytest.fixture(scope="module")
def cube(studio_hdri_dir) -> np.ndarray:
    """A real cube (6, 16, 16, 3): the studio HDRI sampled at the texel directions."""
    img, _ = read_image(os.path.join(studio_hdri_dir, "studio.exr"))
    u, v = directions_to_equirect_uv(face_directions(16))
    h, w = img.shape[:2]
    col = np.clip((u * w).astype(int), 0, w - 1)
    row = np.clip(((1 - v) * h).astype(int), 0, h - 1)
    return np.ascontiguousarray(img[row, col])


def _env(layout: str, sky: np.ndarray, cube: np.ndarray) -> np.ndarray:
    return sky if layout == "equirect" else cube


def _env_path(tmp_path, layout: str, ext: str) -> str:
    return str(tmp_path / (f"env_{{face}}.{ext}" if layout == "faces" else f"env.{ext}"))


def _tonemap(x: np.ndarray) -> np.ndarray:
    """Real HDR data squeezed into [0, 1) for the 8-bit formats."""
    x = np.maximum(x, 0.0)
    return (x / (1.0 + x)).astype(np.float32)


LAYOUTS = ["equirect", "hcross", "vcross", "faces"]


# --------------------------------------------------------------------------- #
# read_image


def test_read_image_example_exr(forest):
    img, meta = read_image(EXAMPLE)
    assert img.shape == (512, 1024, 3)
    assert img.dtype == np.float32
    assert meta == ImageMeta("linear", "openexr", "float", 3, None)
    assert np.isfinite(img).all() and img.max() > 1.0  # a real HDR


def test_read_image_studio_hdris(studio_hdri_dir):
    paths = sorted(glob.glob(os.path.join(studio_hdri_dir, "*.exr")))
    assert len(paths) >= 8
    for path in paths:
        img, meta = read_image(path)
        assert img.shape == (512, 1024, 3), path
        assert meta.colorspace == "linear" and meta.file_format == "openexr"
        assert np.isfinite(img).all(), path


def test_read_image_path_like(tmp_path, sky):
    write_image(tmp_path / "a.exr", sky)
    img, _ = read_image(tmp_path / "a.exr")
    np.testing.assert_array_equal(img, sky)


def test_read_image_srgb_ramp_png(tmp_path):
    codes = np.arange(256, dtype=np.uint8)
    ramp = np.repeat(codes[None, :, None], 3, axis=2)
    _oiio_write(tmp_path / "ramp.png", ramp, "uint8")
    img, meta = read_image(tmp_path / "ramp.png")
    assert meta.colorspace == "srgb" and meta.pixel_type == "uint8" and meta.file_format == "png"
    assert img.dtype == np.float32
    expected = _eotf(codes / 255.0)
    for ch in range(3):
        np.testing.assert_allclose(img[0, :, ch], expected, rtol=1e-6, atol=1e-7)


def test_read_image_srgb_ramp_16bit_png(tmp_path):
    codes = np.linspace(0, 65535, 1000).round().astype(np.uint16)
    _oiio_write(tmp_path / "ramp.png", codes.reshape(1, -1, 1), "uint16")
    img, meta = read_image(tmp_path / "ramp.png")
    assert meta.pixel_type == "uint16" and meta.colorspace == "srgb"
    np.testing.assert_allclose(img[0, :, 0], _eotf(codes / 65535.0), rtol=1e-6, atol=1e-7)


def test_read_image_untagged_uint8_tiff_is_srgb(tmp_path):
    # OpenImageIO reports no colour space for TIFF; integer data are sRGB
    codes = np.arange(256, dtype=np.uint8).reshape(1, 256, 1)
    _oiio_write(tmp_path / "ramp.tif", codes, "uint8")
    img, meta = read_image(tmp_path / "ramp.tif")
    assert meta.colorspace == "srgb" and meta.file_format == "tiff"
    np.testing.assert_allclose(img[0, :, 0], _eotf(codes[0, :, 0] / 255.0), rtol=1e-6, atol=1e-7)


def test_read_image_rgba_alpha_not_linearised(tmp_path):
    codes = np.arange(256, dtype=np.uint8)
    rgba = np.stack([codes, codes[::-1], codes, codes[::-1]], axis=-1)[None]
    _oiio_write(tmp_path / "rgba.png", rgba, "uint8", ("R", "G", "B", "A"), 3, unassociated=True)
    img, meta = read_image(tmp_path / "rgba.png")
    assert meta.channels == 4
    np.testing.assert_allclose(img[0, :, 3], codes[::-1] / 255.0, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(img[0, :, 0], _eotf(codes / 255.0), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(img[0, :, 1], _eotf(codes[::-1] / 255.0), rtol=1e-6, atol=1e-7)


def test_read_image_grey_alpha_not_linearised(tmp_path):
    codes = np.arange(256, dtype=np.uint8)
    ya = np.stack([codes, codes[::-1]], axis=-1)[None]
    _oiio_write(tmp_path / "ya.png", ya, "uint8", ("Y", "A"), 1, unassociated=True)
    img, _ = read_image(tmp_path / "ya.png")
    np.testing.assert_allclose(img[0, :, 0], _eotf(codes / 255.0), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(img[0, :, 1], codes[::-1] / 255.0, rtol=1e-6, atol=1e-7)


def test_read_image_float_exr_not_linearised(tmp_path):
    values = np.linspace(0, 1, 64, dtype=np.float32).reshape(1, 64, 1).repeat(3, axis=2)
    _oiio_write(tmp_path / "lin.exr", values, "float")
    img, meta = read_image(tmp_path / "lin.exr")
    assert meta.colorspace == "linear"
    np.testing.assert_array_equal(img, values)


def test_read_image_half_exr_pixel_type(tmp_path, sky):
    _oiio_write(tmp_path / "h.exr", sky, "half")
    img, meta = read_image(tmp_path / "h.exr")
    assert meta.pixel_type == "half"
    np.testing.assert_array_equal(img, sky.astype(np.float16).astype(np.float32))


def test_read_image_missing_file(tmp_path):
    path = tmp_path / "nope.exr"
    with pytest.raises(ImageIOError, match=re.escape(str(path)) + ".*no such file"):
        read_image(path)


def test_read_image_non_image_file(tmp_path):
    path = tmp_path / "x.exr"
    path.write_text("this is not an image\n")
    with pytest.raises(ImageIOError, match=re.escape(str(path)) + ".*not an OpenEXR file"):
        read_image(path)


def test_read_image_truncated_exr(tmp_path):
    path = tmp_path / "cut.exr"
    with open(EXAMPLE, "rb") as f:
        path.write_bytes(f.read(100))
    with pytest.raises(ImageIOError, match=re.escape(str(path))):
        read_image(path)


def test_read_image_exr_cut_in_pixel_data(tmp_path):
    # header intact, pixel data cut off: OpenImageIO opens it, reading fails
    path = tmp_path / "cut.exr"
    with open(EXAMPLE, "rb") as f:
        path.write_bytes(f.read(20000))
    with pytest.raises(ImageIOError, match=re.escape(str(path)) + ".*damaged or truncated"):
        read_image(path)


def test_read_image_folder(tmp_path):
    with pytest.raises(ImageIOError, match="it is a folder"):
        read_image(tmp_path)


def test_read_image_errors_are_cubefilt_and_os_errors(tmp_path):
    with pytest.raises(CubefiltError):
        read_image(tmp_path / "nope.exr")
    with pytest.raises(OSError):
        read_image(tmp_path / "nope.exr")


# --------------------------------------------------------------------------- #
# write_image / read_image round trips


def test_write_image_exr_float_exact(tmp_path, forest):
    write_image(tmp_path / "a.exr", forest)
    img, meta = read_image(tmp_path / "a.exr")
    assert meta.pixel_type == "float"
    np.testing.assert_array_equal(img, forest)


def test_write_image_exr_half_from_meta(tmp_path, sky):
    write_image(tmp_path / "a.exr", sky, ImageMeta(pixel_type="half"))
    img, meta = read_image(tmp_path / "a.exr")
    assert meta.pixel_type == "half"
    np.testing.assert_array_equal(img, sky.astype(np.float16).astype(np.float32))


def test_write_image_exr_uint8_meta_stays_float(tmp_path, sky):
    write_image(tmp_path / "a.exr", sky, ImageMeta(colorspace="srgb", file_format="png", pixel_type="uint8"))
    img, meta = read_image(tmp_path / "a.exr")
    assert (meta.pixel_type, meta.colorspace) == ("float", "linear")
    np.testing.assert_array_equal(img, sky)


def test_write_image_tiff_float_exact(tmp_path, sky):
    write_image(tmp_path / "a.tif", sky)
    img, meta = read_image(tmp_path / "a.tif")
    assert (meta.file_format, meta.pixel_type, meta.colorspace) == ("tiff", "float", "linear")
    np.testing.assert_array_equal(img, sky)


def test_write_image_tiff_uint16_from_meta(tmp_path, sky):
    data = _tonemap(sky)
    write_image(tmp_path / "a.tiff", data, ImageMeta(colorspace="srgb", pixel_type="uint16"))
    img, meta = read_image(tmp_path / "a.tiff")
    assert (meta.pixel_type, meta.colorspace) == ("uint16", "srgb")
    assert np.abs(_oetf(img) - _oetf(data)).max() <= 0.5 / 65535 + 1e-6


def test_write_image_hdr_within_rgbe_precision(tmp_path, sky):
    write_image(tmp_path / "a.hdr", sky)
    img, meta = read_image(tmp_path / "a.hdr")
    assert (meta.file_format, meta.colorspace) == ("hdr", "linear")
    expected = np.maximum(sky, 0.0)
    # RGBE: 8-bit mantissas sharing the exponent of the pixel's largest channel
    bound = 0.01 * expected.max(axis=-1, keepdims=True) + 1e-30
    assert (np.abs(img - expected) <= bound).all()


def test_write_image_hdr_clamps_negative(tmp_path):
    # OpenImageIO's RGBE writer garbles a pixel with a negative channel
    pixels = np.array([[[0.1, 0.2, -0.001], [1.0, -5.0, 2.0]]], np.float32)
    write_image(tmp_path / "a.hdr", pixels)
    img, _ = read_image(tmp_path / "a.hdr")
    np.testing.assert_allclose(img, np.maximum(pixels, 0), rtol=0.01, atol=1e-6)


def test_write_image_hdr_grey_repeated_to_rgb(tmp_path, sky):
    grey = sky[..., :1]
    write_image(tmp_path / "g.hdr", grey)
    img, meta = read_image(tmp_path / "g.hdr")
    assert img.shape == sky.shape[:2] + (3,) and meta.channels == 3
    np.testing.assert_allclose(img, np.repeat(np.maximum(grey, 0), 3, axis=2), rtol=0.01, atol=1e-6)


def test_write_image_hdr_drops_alpha(tmp_path, sky):
    rgba = np.concatenate([sky, np.full(sky.shape[:2] + (1,), 0.5, np.float32)], axis=-1)
    write_image(tmp_path / "a.hdr", rgba)
    img, _ = read_image(tmp_path / "a.hdr")
    assert img.shape == sky.shape


def test_write_image_png_within_quantisation(tmp_path, sky):
    data = _tonemap(sky)
    write_image(tmp_path / "a.png", data)
    img, meta = read_image(tmp_path / "a.png")
    assert (meta.file_format, meta.pixel_type, meta.colorspace) == ("png", "uint8", "srgb")
    # linear -> sRGB -> 8 bit -> linear: off by at most half a code in sRGB
    assert np.abs(_oetf(img) - _oetf(data)).max() <= 0.5 / 255 + 1e-6


def test_write_image_png_stores_srgb_codes(tmp_path):
    values = _eotf(np.arange(256) / 255.0).astype(np.float32).reshape(1, 256, 1)
    write_image(tmp_path / "a.png", values)
    inp = oiio.ImageInput.open(str(tmp_path / "a.png"))
    codes = inp.read_image(oiio.UINT8)
    inp.close()
    np.testing.assert_array_equal(codes.ravel(), np.arange(256))


def test_write_image_png16_from_meta(tmp_path, sky):
    data = _tonemap(sky)
    write_image(tmp_path / "a.png", data, ImageMeta(colorspace="srgb", file_format="png", pixel_type="uint16"))
    img, meta = read_image(tmp_path / "a.png")
    assert (meta.pixel_type, meta.colorspace) == ("uint16", "srgb")
    assert np.abs(_oetf(img) - _oetf(data)).max() <= 0.5 / 65535 + 1e-6


def test_write_image_png16_linear_meta_stays_linear(tmp_path, sky):
    data = _tonemap(sky)
    write_image(tmp_path / "a.png", data, ImageMeta(colorspace="linear", pixel_type="uint16"))
    img, meta = read_image(tmp_path / "a.png")
    assert (meta.pixel_type, meta.colorspace) == ("uint16", "linear")
    assert np.abs(img - data).max() <= 0.5 / 65535 + 1e-6


def test_write_image_png8_linear_meta_encodes_srgb(tmp_path, sky):
    data = _tonemap(sky)
    write_image(tmp_path / "a.png", data, ImageMeta(colorspace="linear", pixel_type="uint8"))
    img, meta = read_image(tmp_path / "a.png")
    assert meta.colorspace == "srgb"
    assert np.abs(_oetf(img) - _oetf(data)).max() <= 0.5 / 255 + 1e-6


def test_write_image_png_alpha_kept_linear(tmp_path, sky):
    alpha = np.linspace(0, 1, sky.shape[1], dtype=np.float32)[None, :, None].repeat(sky.shape[0], axis=0)
    rgba = np.concatenate([_tonemap(sky), alpha], axis=-1)
    write_image(tmp_path / "a.png", rgba)
    img, meta = read_image(tmp_path / "a.png")
    assert meta.channels == 4
    assert np.abs(img[..., 3] - alpha[..., 0]).max() <= 0.5 / 255 + 1e-6
    assert np.abs(_oetf(img[..., :3]) - _oetf(rgba[..., :3])).max() <= 0.5 / 255 + 1e-6


def test_write_image_png_clips_and_zeroes_nan(tmp_path):
    pixels = np.array([[[-1.0, 0.5, 7.0], [np.nan, np.inf, -np.inf]]], np.float32)
    write_image(tmp_path / "a.png", pixels)
    img, _ = read_image(tmp_path / "a.png")
    expected = np.array([[[0.0, 0.5, 1.0], [0.0, 1.0, 0.0]]])
    assert np.abs(_oetf(img) - _oetf(expected)).max() <= 0.5 / 255 + 1e-6


def test_write_image_jpeg_loosely(tmp_path, sky):
    data = _tonemap(sky)
    write_image(tmp_path / "a.jpg", data)
    img, meta = read_image(tmp_path / "a.jpg")
    assert (meta.file_format, meta.pixel_type, meta.colorspace) == ("jpeg", "uint8", "srgb")
    diff = np.abs(_oetf(img) - _oetf(data))
    assert diff.mean() < 0.01
    assert np.percentile(diff, 99) < 0.05


def test_write_image_jpeg_drops_alpha(tmp_path, sky):
    rgba = np.concatenate([_tonemap(sky), np.ones(sky.shape[:2] + (1,), np.float32)], axis=-1)
    write_image(tmp_path / "a.jpeg", rgba)
    img, meta = read_image(tmp_path / "a.jpeg")
    assert img.shape == sky.shape and meta.channels == 3


def test_write_image_grey_2d_array(tmp_path, sky):
    write_image(tmp_path / "g.exr", sky[..., 0])
    img, meta = read_image(tmp_path / "g.exr")
    assert img.shape == sky.shape[:2] + (1,) and meta.channels == 1
    np.testing.assert_array_equal(img[..., 0], sky[..., 0])


def test_write_image_float64_input(tmp_path, sky):
    write_image(tmp_path / "a.exr", sky.astype(np.float64))
    img, _ = read_image(tmp_path / "a.exr")
    np.testing.assert_array_equal(img, sky)


@pytest.mark.parametrize("ext", ["exr", "hdr", "png", "jpg", "tif"])
def test_write_image_does_not_modify_pixels(tmp_path, sky, ext):
    pixels = np.concatenate([sky * 3 - 0.5, sky[..., :1]], axis=-1)  # negatives, >1, alpha
    pixels[0, 0, 0] = np.nan
    before = pixels.copy()
    write_image(tmp_path / f"a.{ext}", pixels)
    np.testing.assert_array_equal(pixels, before)  # NaN == NaN for assert_array_equal


# --------------------------------------------------------------------------- #
# write_image: safety


def test_write_image_leaves_no_temp_files(tmp_path, sky):
    for ext in ("exr", "hdr", "png", "jpg", "tif"):
        write_image(tmp_path / f"a.{ext}", sky)
    write_image(tmp_path / "a.exr", sky * 2)  # overwrite
    assert sorted(os.listdir(tmp_path)) == ["a.exr", "a.hdr", "a.jpg", "a.png", "a.tif"]


def test_write_image_overwrites_atomically(tmp_path, sky):
    write_image(tmp_path / "a.exr", sky)
    write_image(tmp_path / "a.exr", sky * 2)
    img, _ = read_image(tmp_path / "a.exr")
    np.testing.assert_array_equal(img, sky * 2)


def test_write_image_failure_leaves_nothing(tmp_path, sky, monkeypatch):
    def fail(src, dst):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(imageio.os, "replace", fail)
    with pytest.raises(ImageIOError, match=re.escape(str(tmp_path / "a.exr"))):
        write_image(tmp_path / "a.exr", sky)
    assert os.listdir(tmp_path) == []


def test_write_image_failure_keeps_old_file(tmp_path, sky, monkeypatch):
    write_image(tmp_path / "a.exr", sky)
    before = (tmp_path / "a.exr").read_bytes()

    def fail(*args, **kwargs):
        raise ImageIOError("simulated OpenImageIO failure")

    monkeypatch.setattr(imageio, "_encode", fail)
    with pytest.raises(ImageIOError, match="simulated"):
        write_image(tmp_path / "a.exr", sky * 2)
    assert os.listdir(tmp_path) == ["a.exr"]
    assert (tmp_path / "a.exr").read_bytes() == before


def test_write_image_output_folder_missing(tmp_path, sky):
    path = tmp_path / "no" / "such" / "a.exr"
    with pytest.raises(ImageIOError, match=r"output folder .* does not exist"):
        write_image(path, sky)


def test_write_image_output_folder_is_a_file(tmp_path, sky):
    (tmp_path / "blocker").write_text("a regular file where the folder should be")
    with pytest.raises(ImageIOError, match=r"is not a folder"):
        write_image(tmp_path / "blocker" / "a.exr", sky)


def test_write_image_output_folder_not_writable(tmp_path, sky, monkeypatch):
    # chmod does not stop root (the tests may run as root): simulate the answer
    real_access = os.access
    monkeypatch.setattr(imageio.os, "access",
                        lambda p, mode: False if os.path.samefile(p, tmp_path) else real_access(p, mode))
    with pytest.raises(ImageIOError, match=r"output folder .* is not writable"):
        write_image(tmp_path / "a.exr", sky)
    assert os.listdir(tmp_path) == []


def test_write_image_target_is_a_folder(tmp_path, sky):
    (tmp_path / "a.exr").mkdir()
    with pytest.raises(ImageIOError, match="it is a folder"):
        write_image(tmp_path / "a.exr", sky)


def test_write_image_invalid_extension(tmp_path, sky):
    with pytest.raises(ImageIOError, match=r"extension must be one of .exr, .hdr, .png.*got '.bmp'"):
        write_image(tmp_path / "a.bmp", sky)


def test_write_image_invalid_dtype(tmp_path):
    with pytest.raises(TypeError, match="pixels must have dtype float16, float32 or float64; got uint8"):
        write_image(tmp_path / "a.png", np.zeros((4, 8, 3), np.uint8))


@pytest.mark.parametrize("shape", [(4, 8, 5), (4, 8, 0), (2, 4, 8, 3)])
def test_write_image_invalid_shape(tmp_path, shape):
    with pytest.raises(InvalidCubeError, match="pixels must"):
        write_image(tmp_path / "a.exr", np.zeros(shape, np.float32))


def test_write_image_protect_same_path(tmp_path, sky):
    src = tmp_path / "in.exr"
    write_image(src, sky)
    before = src.read_bytes()
    with pytest.raises(ImageIOError, match=r"refusing to overwrite the input"):
        write_image(src, sky * 2, protect=[src])
    assert src.read_bytes() == before


def test_write_image_protect_relative_spelling(tmp_path, sky, monkeypatch):
    (tmp_path / "sub").mkdir()
    src = tmp_path / "in.exr"
    write_image(src, sky)
    monkeypatch.chdir(tmp_path / "sub")
    with pytest.raises(ImageIOError, match=r"refusing to overwrite the input"):
        write_image(str(tmp_path / "sub" / ".." / "in.exr"), sky, protect=["../in.exr"])
    with pytest.raises(ImageIOError, match=r"refusing to overwrite the input"):
        write_image("./../in.exr", sky, protect=[str(src)])


def test_write_image_protect_symlink(tmp_path, sky):
    src = tmp_path / "in.exr"
    write_image(src, sky)
    before = src.read_bytes()
    (tmp_path / "link.exr").symlink_to(src)
    with pytest.raises(ImageIOError, match=r"refusing to overwrite the input"):
        write_image(tmp_path / "link.exr", sky * 2, protect=[src])
    assert src.read_bytes() == before


def test_write_image_protect_hardlink(tmp_path, sky):
    src = tmp_path / "in.exr"
    write_image(src, sky)
    os.link(src, tmp_path / "hard.exr")
    with pytest.raises(ImageIOError, match=r"refusing to overwrite the input"):
        write_image(tmp_path / "hard.exr", sky, protect=[src])


def test_write_image_protect_other_file_allowed(tmp_path, sky):
    src = tmp_path / "in.exr"
    write_image(src, sky)
    write_image(tmp_path / "out.exr", sky, protect=[src])
    assert (tmp_path / "out.exr").exists()


# --------------------------------------------------------------------------- #
# read_environment / write_environment


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("ext", ["exr", "tif"])
def test_write_environment_float_round_trip_exact(tmp_path, sky, cube, layout, ext):
    env = _env(layout, sky, cube)
    path = _env_path(tmp_path, layout, ext)
    write_environment(path, env, None, layout)
    back, meta = read_environment(path)
    assert meta.layout == layout and meta.pixel_type == "float"
    assert back.dtype == np.float32
    np.testing.assert_array_equal(back, env)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_write_environment_hdr_round_trip(tmp_path, sky, cube, layout):
    env = np.maximum(_env(layout, sky, cube), 0.0)
    path = _env_path(tmp_path, layout, "hdr")
    write_environment(path, env, None, layout)
    back, meta = read_environment(path)
    assert meta.layout == layout and meta.file_format == "hdr"
    assert back.shape == env.shape
    assert (np.abs(back - env) <= 0.01 * env.max(axis=-1, keepdims=True) + 1e-30).all()


@pytest.mark.parametrize("layout", LAYOUTS)
def test_write_environment_png_round_trip(tmp_path, sky, cube, layout):
    env = _tonemap(_env(layout, sky, cube))
    path = _env_path(tmp_path, layout, "png")
    write_environment(path, env, None, layout)
    back, meta = read_environment(path)
    assert meta.layout == layout and meta.colorspace == "srgb"
    assert back.shape == env.shape
    assert np.abs(_oetf(back) - _oetf(env)).max() <= 0.5 / 255 + 1e-6


@pytest.mark.parametrize("layout", LAYOUTS)
def test_write_environment_jpeg_round_trip(tmp_path, sky, cube, layout):
    env = _tonemap(_env(layout, sky, cube))
    path = _env_path(tmp_path, layout, "jpg")
    write_environment(path, env, None, layout)
    back, meta = read_environment(path)
    assert meta.layout == layout and meta.file_format == "jpeg"
    assert back.shape == env.shape
    assert np.abs(_oetf(back) - _oetf(env)).mean() < 0.02


@pytest.mark.parametrize("layout", ["hcross", "vcross"])
def test_write_environment_cross_file_shape(tmp_path, cube, layout):
    write_environment(tmp_path / "c.exr", cube, None, layout)
    img, _ = read_image(tmp_path / "c.exr")
    assert img.shape == ((48, 64, 3) if layout == "hcross" else (64, 48, 3))


def test_write_environment_faces_file_names(tmp_path, cube):
    write_environment(tmp_path / "sky_{face}.exr", cube, None, "faces")
    assert sorted(os.listdir(tmp_path)) == sorted(f"sky_{s}.exr" for s in ("px", "nx", "py", "ny", "pz", "nz"))
    img, _ = read_image(tmp_path / "sky_py.exr")
    np.testing.assert_array_equal(img, cube[2])


def test_write_environment_keeps_meta_pixel_type(tmp_path, cube):
    write_environment(tmp_path / "c.exr", cube, ImageMeta(pixel_type="half"), "vcross")
    _, meta = read_environment(tmp_path / "c.exr")
    assert meta.pixel_type == "half" and meta.layout == "vcross"


def test_write_environment_faces_atomic_on_failure(tmp_path, cube, monkeypatch):
    real = imageio._write_temp
    calls = []

    def flaky(path, pixels, meta):
        calls.append(path)
        if len(calls) == 4:
            raise ImageIOError("simulated failure on the fourth face")
        return real(path, pixels, meta)

    monkeypatch.setattr(imageio, "_write_temp", flaky)
    with pytest.raises(ImageIOError, match="fourth face"):
        write_environment(tmp_path / "sky_{face}.exr", cube, None, "faces")
    assert os.listdir(tmp_path) == []


def test_write_environment_faces_protect(tmp_path, cube):
    write_environment(tmp_path / "sky_{face}.exr", cube, None, "faces")
    with pytest.raises(ImageIOError, match=r"refusing to overwrite the input .*sky_nz\.exr"):
        write_environment(tmp_path / "sky_{face}.exr", cube * 2, None, "faces", protect=[tmp_path / "sky_nz.exr"])
    img, _ = read_image(tmp_path / "sky_px.exr")
    np.testing.assert_array_equal(img, cube[0])  # nothing was overwritten


def test_write_environment_protect_cross(tmp_path, cube):
    write_environment(tmp_path / "c.exr", cube, None, "hcross")
    with pytest.raises(ImageIOError, match=r"refusing to overwrite the input"):
        write_environment(tmp_path / "c.exr", cube, None, "hcross", protect=[tmp_path / "c.exr"])


def test_write_environment_does_not_modify_pixels(tmp_path, cube):
    before = cube.copy()
    for layout in ("hcross", "vcross", "faces"):
        write_environment(_env_path(tmp_path, layout, "png"), cube, None, layout)
    np.testing.assert_array_equal(cube, before)


def test_write_environment_invalid_shape(tmp_path, sky, cube):
    with pytest.raises(InvalidCubeError, match=r"pixels must be cube faces of shape \(6, N, N, C\)"):
        write_environment(tmp_path / "c.exr", sky, None, "hcross")
    with pytest.raises(InvalidCubeError, match=r"pixels must be an equirect image"):
        write_environment(tmp_path / "c.exr", cube, None, "equirect")


def test_write_environment_invalid_layout(tmp_path, sky):
    with pytest.raises(InvalidCubeError,
                       match=r"layout must be one of 'equirect', 'hcross', 'vcross', 'faces'; got 'auto'"):
        write_environment(tmp_path / "c.exr", sky, None, "auto")


def test_read_environment_equirect_real_file():
    env, meta = read_environment(EXAMPLE)
    assert env.shape == (512, 1024, 3) and meta.layout == "equirect"


def test_read_environment_faces_by_face_name(tmp_path, cube):
    write_environment(tmp_path / "sky_{face}.exr", cube, None, "faces")
    env, meta = read_environment(tmp_path / "sky_pz.exr")
    assert meta.layout == "faces"
    np.testing.assert_array_equal(env, cube)


def test_read_environment_explicit_layout(tmp_path, cube):
    write_environment(tmp_path / "c.exr", cube, None, "vcross")
    env, meta = read_environment(tmp_path / "c.exr", layout="vcross")
    assert meta.layout == "vcross"
    np.testing.assert_array_equal(env, cube)


def test_read_environment_explicit_layout_mismatch(tmp_path, sky):
    write_image(tmp_path / "e.exr", sky)
    with pytest.raises(InvalidCubeError,
                       match=r"given as layout 'hcross'.*W = 4N, H = 3N.*got 128x64 pixels.*'equirect'"):
        read_environment(tmp_path / "e.exr", layout="hcross")


def test_read_environment_explicit_layout_no_fit(tmp_path):
    write_image(tmp_path / "sq.exr", np.ones((10, 10, 3), np.float32))
    with pytest.raises(InvalidCubeError, match=r"given as layout 'equirect'.*fits no layout"):
        read_environment(tmp_path / "sq.exr", layout="equirect")


def test_read_environment_invalid_shape(tmp_path):
    path = tmp_path / "sq.exr"
    write_image(path, np.ones((10, 12, 3), np.float32))
    with pytest.raises(InvalidCubeError, match=re.escape(str(path)) + r".*12x10 pixels.*2:1 equirect.*six face files"):
        read_environment(path)


def test_read_environment_invalid_layout(tmp_path):
    with pytest.raises(InvalidCubeError, match=r"layout must be one of 'auto', 'equirect'"):
        read_environment(tmp_path / "x.exr", layout="cubemap")


def test_read_environment_faces_missing_file(tmp_path, cube):
    write_environment(tmp_path / "sky_{face}.exr", cube, None, "faces")
    os.remove(tmp_path / "sky_ny.exr")
    with pytest.raises(ImageIOError, match=r"missing '.*sky_ny\.exr'.*need all of sky_px\.exr, sky_nx\.exr"):
        read_environment(tmp_path / "sky_{face}.exr")


def test_read_environment_faces_size_mismatch(tmp_path, cube):
    write_environment(tmp_path / "sky_{face}.exr", cube, None, "faces")
    write_image(tmp_path / "sky_pz.exr", cube[4, :8, :8])
    with pytest.raises(InvalidCubeError, match=r"sky_pz\.exr' is 8x8 pixels but .*sky_px\.exr' is 16x16"):
        read_environment(tmp_path / "sky_{face}.exr")


def test_read_environment_faces_not_square(tmp_path, cube):
    write_environment(tmp_path / "sky_{face}.exr", cube, None, "faces")
    write_image(tmp_path / "sky_nx.exr", cube[1, :, :8])
    with pytest.raises(InvalidCubeError, match=r"sky_nx\.exr' must be square; got 8x16"):
        read_environment(tmp_path / "sky_{face}.exr")


def test_read_environment_faces_channel_mismatch(tmp_path, cube):
    write_environment(tmp_path / "sky_{face}.exr", cube, None, "faces")
    write_image(tmp_path / "sky_nz.exr", cube[5, ..., :1])
    with pytest.raises(InvalidCubeError, match=r"sky_nz\.exr' has 1 channels"):
        read_environment(tmp_path / "sky_{face}.exr")


def test_read_environment_faces_bad_name(tmp_path):
    with pytest.raises(InvalidCubeError, match=r"name_\{px,nx,py,ny,pz,nz\}\.ext"):
        read_environment(tmp_path / "sky.exr", layout="faces")


# --------------------------------------------------------------------------- #
# image_info


def test_image_info_example():
    info = image_info(EXAMPLE)
    assert info.layout == "equirect"
    assert (info.width, info.height, info.channels) == (1024, 512, 3)
    assert info.face_size is None
    assert (info.pixel_type, info.colorspace) == ("float", "linear")
    assert info.max > 1.0 and info.min <= info.mean <= info.max
    assert info.dynamic_range > 1000
    assert info.nonfinite == 0 and info.first_nonfinite is None


def test_image_info_keys(tmp_path, sky):
    write_image(tmp_path / "a.exr", sky)
    assert {f.name for f in dataclasses.fields(image_info(tmp_path / "a.exr"))} >= {
        "path", "layout", "width", "height", "face_size", "channels", "pixel_type",
        "colorspace", "min", "max", "mean", "dynamic_range", "nonfinite", "first_nonfinite",
    }


def test_image_info_statistics(tmp_path):
    pixels = np.array([[[0.5, 2.0, 4.0], [0.0, 1.0, 8.0]]], np.float32)  # 2x1 equirect
    write_image(tmp_path / "a.exr", pixels)
    info = image_info(tmp_path / "a.exr")
    assert info.min == 0.0 and info.max == 8.0
    assert info.mean == pytest.approx(15.5 / 6)
    assert info.dynamic_range == pytest.approx(16.0)


def test_image_info_counts_nonfinite(tmp_path, sky):
    pixels = sky.copy()
    pixels[5, 7, 1] = np.nan
    pixels[9, 2, 0] = np.inf
    pixels[9, 2, 2] = -np.inf
    pixels[40, 100, 0] = np.nan
    write_image(tmp_path / "nan.exr", pixels)
    info = image_info(tmp_path / "nan.exr")
    assert info.nonfinite == 4
    assert info.first_nonfinite == (5, 7)
    assert info.first_nonfinite_file == str(tmp_path / "nan.exr")
    finite = pixels[np.isfinite(pixels)]
    assert info.max == pytest.approx(float(finite.max()))
    assert info.mean == pytest.approx(float(finite.mean(dtype=np.float64)), rel=1e-6)


def test_image_info_cross_ignores_empty_cells(tmp_path, cube):
    write_environment(tmp_path / "c.exr", cube + 1.0, None, "hcross")
    info = image_info(tmp_path / "c.exr")
    assert info.layout == "hcross" and info.face_size == 16
    assert (info.width, info.height) == (64, 48)
    assert info.min == pytest.approx(float(cube.min()) + 1.0)  # the 0-filled cells are not data


def test_image_info_cross_first_nonfinite_in_file_coordinates(tmp_path, cube):
    faces = cube.copy()
    faces[0, 3, 4, 1] = np.nan  # +X sits in cell (1, 2) of the horizontal cross
    write_environment(tmp_path / "c.exr", faces, None, "hcross")
    info = image_info(tmp_path / "c.exr")
    assert info.nonfinite == 1
    assert info.first_nonfinite == (16 + 3, 32 + 4)


def test_image_info_faces(tmp_path, cube):
    faces = cube.copy()
    faces[3, 2, 6, 0] = np.inf
    write_environment(tmp_path / "sky_{face}.exr", faces, None, "faces")
    info = image_info(tmp_path / "sky_{face}.exr")
    assert info.layout == "faces" and info.face_size == 16
    assert (info.width, info.height) == (16, 16)
    assert info.nonfinite == 1 and info.first_nonfinite == (2, 6)
    assert info.first_nonfinite_file == face_file_paths(str(tmp_path / "sky_{face}.exr"))[3]


def test_image_info_srgb_file(tmp_path, sky):
    write_image(tmp_path / "a.png", _tonemap(sky))
    info = image_info(tmp_path / "a.png")
    assert (info.pixel_type, info.colorspace) == ("uint8", "srgb")
    assert 0.0 <= info.min and info.max <= 1.0


def test_image_info_no_positive_values(tmp_path):
    write_image(tmp_path / "z.exr", np.zeros((4, 8, 3), np.float32))
    info = image_info(tmp_path / "z.exr")
    assert info.dynamic_range is None and info.max == 0.0


# --------------------------------------------------------------------------- #
# ImageMeta and the lazy import


def test_image_meta_frozen():
    meta = ImageMeta()
    with pytest.raises(AttributeError):
        meta.colorspace = "srgb"


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"colorspace": "rec2020"}, r"colorspace must be one of 'linear', 'srgb'; got 'rec2020'"),
        ({"pixel_type": "uint32"}, r"pixel_type must be one of 'uint8', 'uint16', 'half', 'float'"),
        ({"channels": 0}, r"channels must be an integer >= 1; got 0"),
        ({"layout": "cube"}, r"layout must be one of 'equirect', 'hcross', 'vcross', 'faces'"),
    ],
)
def test_image_meta_invalid(kwargs, message):
    with pytest.raises(InvalidCubeError, match=message):
        ImageMeta(**kwargs)


def test_imageio_import_is_lazy():
    code = (
        "import sys, cubefilt_core.imageio, cubefilt_core.layout\n"
        "assert 'OpenImageIO' not in sys.modules, 'OpenImageIO imported at import time'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_imageio_missing_openimageio_gives_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "OpenImageIO", None)  # import now raises ImportError
    with pytest.raises(ImageIOError, match=r"pip install OpenImageIO"):
        read_image(EXAMPLE)


@pytest.mark.parametrize(
    "tag, is_integer, expected",
    [
        ("sRGB", True, "srgb"),
        ("sRGB", False, "srgb"),  # a float file OpenImageIO calls sRGB is decoded too
        ("srgb_tx", False, "srgb"),
        ("lin_rec709", False, "linear"),
        ("lin_srgb", True, "linear"),  # linear values, sRGB primaries
        ("linear", True, "linear"),
        ("scene_linear", False, "linear"),
        ("ACEScg", False, "linear"),
        ("", True, "srgb"),  # untagged integer (TIFF): sRGB
        ("", False, "linear"),  # untagged float: linear
        ("Gamma2.2", True, "srgb"),
    ],
)
def test_read_image_colorspace_from_tag(tag, is_integer, expected):
    assert imageio._file_colorspace(tag, is_integer) == expected


def test_read_image_float_tiff_tagged_srgb_linearised(tmp_path):
    values = np.linspace(0, 1, 101, dtype=np.float32).reshape(1, 101, 1)
    height, width, _ = values.shape
    spec = oiio.ImageSpec(width, height, 1, "float")
    spec.attribute("oiio:ColorSpace", "sRGB")
    out = oiio.ImageOutput.create(str(tmp_path / "s.tif"))
    assert out.open(str(tmp_path / "s.tif"), spec)
    out.write_image(values)
    out.close()
    img, meta = read_image(tmp_path / "s.tif")
    assert (meta.pixel_type, meta.colorspace) == ("float", "srgb")
    np.testing.assert_allclose(img[0, :, 0], _eotf(values[0, :, 0]), rtol=1e-6, atol=1e-7)
