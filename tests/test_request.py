"""Request keys and result names (the add-on's cache and files)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from cubefilt_core import request as rq
from cubefilt_core.resample import downsample_equirect


def test_digest_sees_every_pixel_and_the_shape():
    img = np.zeros((8, 16, 3), np.float32)
    base = rq.pixels_digest(img)
    assert rq.pixels_digest(img.copy()) == base
    changed = img.copy()
    changed[7, 15, 2] = np.float32(1e-30)
    assert rq.pixels_digest(changed) != base
    assert rq.pixels_digest(img.reshape(16, 8, 3)) != base
    assert rq.pixels_digest(img.astype(np.float64)) != base


def test_key_changes_with_every_parameter():
    base = dict(alpha=15.0, method="AUTO", tolerance=0.005, scope="BACKGROUND", region=None)
    key = rq.request_key("d", **base)
    assert rq.request_key("d", **dict(base)) == key
    assert rq.request_key("e", **base) != key
    for name, other in [("alpha", 15.0001), ("method", "EXACT"), ("tolerance", 0.01), ("scope", "ALL"),
                        ("region", np.array([[0.0, 1.0, 0.0, 30.0]]))]:
        assert rq.request_key("d", **dict(base, **{name: other})) != key, name


def test_names():
    assert rq.result_image_name("forest.exr", 15.0) == "forest blur 15deg"
    assert rq.result_image_name("sky.HDR", 2.5) == "sky blur 2.5deg"
    assert rq.result_image_name("sky.hdr", 2.5, "bright_rim") == "sky blur 2.5deg bright rim"
    long = rq.result_image_name("é" * 60 + ".exr", 0.25)
    assert len(long.encode()) <= 63 and long.endswith(" blur 0.25deg")
    long.encode().decode()  # a valid UTF-8 cut
    path = rq.result_file_path("/data/shots/a.blend", "forest blur 15deg", "0123456789abcdef")
    assert path == os.path.join("/data/shots", "cubefilt", "forest_blur_15deg_01234567.exr")
    with pytest.raises(ValueError, match="saved .blend"):
        rq.result_file_path("", "x", "k")


def test_output_shape_and_reduction():
    assert rq.output_shape(1024, 512, 0) == (1024, 512)
    assert rq.output_shape(1024, 512, 256) == (256, 128)
    for bad in (300, 2048, 4):
        with pytest.raises(ValueError, match="power of two"):
            rq.output_shape(1024, 512, bad)
    img = np.random.default_rng(0).uniform(size=(16, 32, 3))
    reduced = rq.reduce_to_width(img, 8)
    np.testing.assert_array_equal(reduced, downsample_equirect(downsample_equirect(img)))
    assert rq.reduce_to_width(img, 32) is img
