"""The equirect auto self-check's sample (`cubefilt_core.auto`): unbiased, steadier than uniform, in the region."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import ref_hdri_path

import cubefilt_core as cf
from cubefilt_core.auto import equirect_check_sample
from cubefilt_core.filters._equirect import equirect_exact_filter
from cubefilt_core.imageio import read_image
from cubefilt_core.metrics import relative_l1
from cubefilt_core.resample import downsample_equirect, upsample_equirect


def suns(height: int = 64) -> np.ndarray:
    rng = np.random.default_rng(3)
    img = np.full((height, 2 * height, 3), 1e-2)
    img[rng.integers(0, height, 6), rng.integers(0, 2 * height, 6)] = 3e3
    return img


def test_weights_estimate_the_solid_angle_of_the_sphere():
    coarse = equirect_exact_filter(downsample_equirect(suns()), 40.0)
    totals = [equirect_check_sample(coarse, 128, 64, 400, seed=s).weights.sum() / 400 for s in range(40)]
    assert abs(np.mean(totals) / (4 * math.pi) - 1) < 0.05


@pytest.mark.parametrize("name", ["city", "forest"])
def test_the_estimate_is_close_to_the_whole_image_error_and_steadier_than_uniform(name):
    # a studio HDRI halved to 512 x 256, alpha 40, worked at 256 x 128: the error sits on the sun's bokeh rim
    img = downsample_equirect(np.maximum(read_image(ref_hdri_path(name))[0], 0.0)).astype(np.float64)
    full = equirect_exact_filter(img, 40.0)
    coarse = equirect_exact_filter(downsample_equirect(img), 40.0)
    up = upsample_equirect(coarse, 512, 256)
    omega = cf.equirect_solid_angles(512, 256)
    truth = relative_l1(up, full, np.broadcast_to(omega[:, None], (256, 512)))
    mixed, uniform = [], []
    rng = np.random.default_rng(0)
    for seed in range(30):
        s = equirect_check_sample(coarse, 512, 256, 200, seed=seed)
        mixed.append(relative_l1(up[s.rows, s.cols], full[s.rows, s.cols], s.weights))
        r, c = rng.integers(0, 256, 200), rng.integers(0, 512, 200)
        uniform.append(relative_l1(up[r, c], full[r, c], omega[r]))
    assert abs(np.mean(mixed) / truth - 1) < 0.2
    assert np.std(mixed) < 0.5 * np.std(uniform)


def test_the_sample_stays_in_the_region_and_is_reproducible():
    coarse = equirect_exact_filter(downsample_equirect(suns()), 30.0)
    inside = np.zeros((64, 128), bool)
    inside[10:20, 30:60] = True
    a = equirect_check_sample(coarse, 128, 64, 300, inside=inside, seed=5)
    b = equirect_check_sample(coarse, 128, 64, 300, inside=inside, seed=5)
    assert inside[a.rows, a.cols].all() and (np.diff(a.rows) >= 0).all()
    np.testing.assert_array_equal(a.rows, b.rows)
    np.testing.assert_array_equal(a.cols, b.cols)
    empty = equirect_check_sample(coarse, 128, 64, 300, inside=np.zeros((64, 128), bool))
    assert empty.rows.size == 0 and relative_l1(np.zeros((0, 3)), np.zeros((0, 3)), empty.weights) == 0.0
