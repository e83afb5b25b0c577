"""The blur's input made of an application's raw image buffer (`cubefilt_core.service.source`)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import blender_buffer

from cubefilt_core.errors import InvalidCubeError
from cubefilt_core.service.request import pixels_digest, reduce_to_width
from cubefilt_core.service.source import RawLayout, SourceInfo, copy_shape, prepare_pixels, prepare_source


def sky(height: int = 32) -> np.ndarray:
    return (np.random.default_rng(3).random((height, 2 * height, 3)) ** 3 * 50).astype(np.float32)


def layout_of(img: np.ndarray, channels: int = 4, **kwargs) -> RawLayout:
    return RawLayout("sky.exr", img.shape[1], img.shape[0], channels, **kwargs)


def test_a_blender_buffer_gives_the_image_top_down_without_alpha_and_its_digest():
    img = sky()
    raw = blender_buffer(img)
    kept = raw.copy()
    prepared = prepare_source(raw, layout_of(img))
    np.testing.assert_array_equal(prepared.pixels, img)
    assert prepared.pixels.dtype == np.float32 and prepared.pixels.flags.c_contiguous
    assert prepared.digest == pixels_digest(img) and prepared.note is None
    assert prepared.info == SourceInfo(pixels_digest(img), None)
    np.testing.assert_array_equal(raw, kept)  # the caller's buffer is not modified


@pytest.mark.parametrize("bands", [1, 2, 7])
def test_a_large_buffer_copied_in_row_bands_is_the_same_image(monkeypatch, bands):
    from cubefilt_core.service import source

    img = sky(37)  # rows that do not split evenly
    monkeypatch.setattr(source, "THREADED_COPY_VALUES", img.size // bands)
    monkeypatch.setattr(source._validate.os, "cpu_count", lambda: 8)
    layout = layout_of(img)
    copy = np.full(copy_shape(layout), np.nan, np.float32)  # a buffer made ready beforehand (a worker's)
    for given in (None, copy):
        pixels, note = prepare_pixels(blender_buffer(img), layout, given)
        np.testing.assert_array_equal(pixels, img)
        assert pixels.flags.c_contiguous and pixels.dtype == np.float32 and note is None
        assert (pixels is copy) == (given is copy)


def test_the_copy_s_shape_is_known_before_the_buffer_is_filled():
    img = sky()
    assert copy_shape(layout_of(img)) == img.shape
    assert copy_shape(layout_of(img, 3, bottom_up=False)) is None  # the buffer itself is the input
    assert copy_shape(layout_of(img, 1)) is None and copy_shape(layout_of(img, srgb=True)) is None
    wrong = np.zeros((3, 3, 3), np.float32)  # a buffer that does not fit is not used
    pixels, _ = prepare_pixels(blender_buffer(img), layout_of(img), wrong)
    np.testing.assert_array_equal(pixels, img)
    assert not np.any(wrong)


def test_a_top_down_rgb_buffer_is_taken_as_it_is():
    img = sky()
    prepared = prepare_source(img.ravel(), layout_of(img, channels=3, bottom_up=False))
    np.testing.assert_array_equal(prepared.pixels, img)


@pytest.mark.parametrize("channels", [1, 2])
def test_grey_is_repeated_into_rgb(channels):
    grey = sky()[..., 0]
    raw = np.stack([grey] * channels, axis=2)[::-1].ravel()
    prepared = prepare_source(raw, layout_of(grey, channels=channels))
    np.testing.assert_array_equal(prepared.pixels, np.repeat(grey[..., None], 3, axis=2))


def test_srgb_values_are_linearised_by_the_srgb_curve():
    encoded = np.linspace(0.0, 1.0, 16 * 32 * 3, dtype=np.float32).reshape(16, 32, 3)
    prepared = prepare_source(blender_buffer(encoded), layout_of(encoded, srgb=True))
    c = encoded.astype(np.float64)  # IEC 61966-2-1, written out here
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    np.testing.assert_allclose(prepared.pixels, linear, rtol=1e-6, atol=1e-9)
    assert prepared.pixels[0, 0, 0] == 0.0 and prepared.pixels[-1, -1, -1] == 1.0


def test_a_nan_is_found_where_the_image_shows_it_from_the_top_left():
    img = sky()
    img[10, 20, 1] = np.nan
    img[30, 3, 0] = np.inf
    with pytest.raises(InvalidCubeError, match=r"2 pixels of 'sky.exr' are .* the first at column 20, row 10"):
        prepare_source(blender_buffer(img), layout_of(img))
    prepared = prepare_source(blender_buffer(img), layout_of(img, invalid_as_black=True))
    assert np.isfinite(prepared.pixels).all()
    assert (prepared.pixels[10, 20] == 0).all() and (prepared.pixels[30, 3] == 0).all()
    assert "2 pixels" in prepared.note and "black" in prepared.note


def test_the_input_is_reduced_to_the_output_width_before_its_digest():
    img = sky(64)
    prepared = prepare_source(blender_buffer(img), layout_of(img, output_width=32))
    reduced = reduce_to_width(img, 32)
    assert prepared.pixels.shape == (16, 32, 3)
    np.testing.assert_array_equal(prepared.pixels, reduced)
    assert prepared.digest == pixels_digest(reduced) != pixels_digest(img)
    # a reduction keeps the sky's energy (its solid-angle weighted mean)
    weights = np.cos((np.arange(16) + 0.5) / 16 * np.pi - np.pi / 2)[:, None, None]
    fine = np.cos((np.arange(64) + 0.5) / 64 * np.pi - np.pi / 2)[:, None, None]
    np.testing.assert_allclose((prepared.pixels * weights).sum((0, 1)) / weights.sum() / 32,
                               (img * fine).sum((0, 1)) / fine.sum() / 128, rtol=0.02)


def test_a_buffer_of_another_size_and_impossible_layouts_are_refused():
    img = sky()
    with pytest.raises(InvalidCubeError, match="holds 8191 values; its layout says 64 x 32 x 4 = 8192"):
        prepare_source(blender_buffer(img)[:-1], layout_of(img))
    with pytest.raises(InvalidCubeError, match="channels must be 1 to 4"):
        layout_of(img, channels=5)
    with pytest.raises(InvalidCubeError, match="0 x 32 pixels"):
        RawLayout("sky.exr", 0, 32, 4)


def test_a_layout_survives_json():
    import json

    layout = layout_of(sky(), srgb=True, invalid_as_black=True, output_width=32)
    assert RawLayout.from_dict(json.loads(json.dumps(layout.to_dict()))) == layout
    info = SourceInfo("ab" * 16, "3 pixels blurred as black.")
    assert SourceInfo.from_dict(json.loads(json.dumps(info.to_dict()))) == info
