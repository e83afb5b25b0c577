"""Request keys and result names (the add-on's cache and files)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from cubefilt_core.errors import InvalidCubeError
from cubefilt_core.resample import downsample_equirect
from cubefilt_core.service import naming, setup
from cubefilt_core.service import request as rq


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
    assert naming.result_image_name("forest.exr", 15.0) == "Blurred forest 15°"
    assert naming.result_image_name("sky.HDR", 2.5) == "Blurred sky 2.5°"
    assert naming.result_image_name("sky.hdr", 2.5, "bright_rim") == "Blurred sky 2.5° bright rim"
    long = naming.result_image_name("é" * 60 + ".exr", 0.25)
    assert len(long.encode()) <= 63 and long.startswith("Blurred é") and long.endswith(" 0.25°")
    long.encode().decode()  # a valid UTF-8 cut
    path = naming.result_file_path("/data/shots/a.blend", "Blurred forest 15.5°", "0123456789abcdef")
    assert path == os.path.join("/data/shots", "cubefilt", "Blurred_forest_15.5_01234567.exr")  # no ° in the file
    with pytest.raises(ValueError, match="saved .blend"):
        naming.result_file_path("", "x", "k")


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


# -- prepare_request: every decision about a request that needs no pixels ---------------------------------------

SKY = dict(source_name="forest.exr", source_size=(256, 128))
CONE = (np.array([0.0, 1.0, 0.0]), 30.0)


def test_prepare_request_nothing_to_blur_below_a_texel():
    # a texel of a 256-px equirect is 360 / 256 = 1.41 degrees at the equator
    assert rq.prepare_request(1.0, **SKY).nothing_to_blur == (
        "a blur of 1°, less than one pixel of this 256-px HDRI: nothing to blur")
    assert rq.prepare_request(2.0, **SKY).nothing_to_blur is None
    # the output's width decides: at 128 px a texel is 2.8 degrees
    assert "of this 128-px HDRI" in rq.prepare_request(2.0, resolution=128, **SKY).nothing_to_blur
    assert rq.prepare_request(0.05, from_lens=True, **SKY).nothing_to_blur.startswith(
        "the lens blurs the sky by 0.05°")


def test_prepare_request_shape_name_and_parameters():
    req = rq.prepare_request(15.000001, profile="BRIGHT_RIM", method="EXACT", tolerance=0.0050000001,
                             scope="ALL", resolution=128, **SKY)
    assert (req.width, req.height) == (128, 64)
    assert req.alpha_deg == 15.0 and req.tolerance == 0.005, "rounded: Blender's floats are single precision"
    assert req.profile == "bright_rim" and req.method == "EXACT" and req.core_method == "exact"
    assert req.result_name == "Blurred forest 15° bright rim"
    assert req.key is None and req.region is None and req.outside == "source"


def test_prepare_request_same_key_for_the_same_request():
    base = dict(alpha_deg=15.0, method="AUTO", tolerance=0.005, scope="BACKGROUND", profile="UNIFORM")
    key = rq.prepare_request(**base, **SKY, source_digest="d", region=[CONE]).key
    assert key is not None and len(key) == 20
    assert rq.prepare_request(**base, **SKY, source_digest="d", region=[(np.array([0.0, 1.0, 0.0]), 30.0)]).key == key
    # what a key has always been made of: results saved in .blend files are found again
    assert key == rq.request_key("d", alpha=15.0, method="AUTO", tolerance=0.005, scope="BACKGROUND",
                                 profile="uniform", region=np.round([[0.0, 1.0, 0.0, 30.0]], 6))
    # what does not change the result does not change the key
    assert rq.prepare_request(**base, **SKY, source_digest="d", region=[CONE], from_lens=True).key == key
    assert rq.prepare_request(**dict(base, alpha_deg=15.00001), **SKY, source_digest="d", region=[CONE]).key == key
    exact = dict(base, method="EXACT")
    assert (rq.prepare_request(**exact, **SKY, source_digest="d").key
            == rq.prepare_request(**dict(exact, tolerance=0.02), **SKY, source_digest="d").key)


def test_prepare_request_key_changes_with_every_parameter_and_the_region():
    base = dict(alpha_deg=15.0, method="AUTO", tolerance=0.005, scope="BACKGROUND", profile="UNIFORM")
    key = rq.prepare_request(**base, **SKY, source_digest="d", region=[CONE]).key
    others = [("alpha_deg", 15.001), ("method", "EXACT"), ("tolerance", 0.001), ("profile", "BRIGHT_CENTER")]
    for name, value in others:
        assert (
            rq.prepare_request(**dict(base, **{name: value}), **SKY, source_digest="d", region=[CONE]).key != key
        ), name
    assert rq.prepare_request(**base, **SKY, source_digest="e", region=[CONE]).key != key
    assert rq.prepare_request(**dict(base, scope="ALL"), **SKY, source_digest="d").key != key
    assert rq.prepare_request(**base, **SKY, source_digest="d").key != key  # no region: the whole sky
    for region in ([(np.array([0.0, 1.0, 0.0]), 31.0)], [(np.array([1.0, 0.0, 0.0]), 30.0)],
                   [CONE, (np.array([1.0, 0.0, 0.0]), 30.0)]):
        assert rq.prepare_request(**base, **SKY, source_digest="d", region=region).key != key


def test_the_camera_s_request_follows_how_the_renderer_reads_the_source():
    from cubefilt_core.camera import Camera

    camera = Camera(np.eye(3), lens_mm=24, focus_distance=0.3, fstop=1.4, resolution_x=150, resolution_y=100)
    base = dict(alpha_deg=camera.alpha_deg, from_lens=True, **SKY, source_digest="d")
    keys = {i: rq.prepare_request(**base, camera=camera, interpolation=i) for i in ("Linear", "Cubic", "Closest")}
    assert len({r.key for r in keys.values()}) == 3
    assert keys["Cubic"].options().interpolation == "Cubic" and keys["Cubic"].plate_options().interpolation == "Cubic"
    # a Linear camera request keeps the key it had before the interpolation was part of the request
    assert keys["Linear"].key == rq.request_key("d", alpha=round(camera.alpha_deg, 4), method="AUTO", tolerance=0.005,
                                                scope="BACKGROUND", profile="uniform",
                                                region=np.round(keys["Linear"].region_list, 6),
                                                camera=camera.to_dict())
    # without a camera the disk of alpha integrates the pixels: the interpolation changes nothing
    assert (rq.prepare_request(15.0, **SKY, source_digest="d", interpolation="Cubic").key
            == rq.prepare_request(15.0, **SKY, source_digest="d").key)
    with pytest.raises(InvalidCubeError, match="interpolation must be one of 'Linear', 'Closest', 'Cubic'"):
        rq.prepare_request(15.0, **SKY, interpolation="Smart")
    # Cycles' CPU kernel: Closest and Linear as named, every other choice is its cubic B-spline
    assert [rq.renderer_interpolation(i) for i in ("Linear", "Closest", "Cubic", "Smart")] == [
        "Linear", "Closest", "Cubic", "Cubic"]


def test_a_digest_learnt_later_gives_the_key_the_request_would_have_had():
    # the interactive blur's worker tells the digest after the request is made: the same key as made with it
    from cubefilt_core.camera import Camera

    camera = Camera(np.eye(3), lens_mm=24, focus_distance=0.3, fstop=1.4, resolution_x=150, resolution_y=100)
    for kwargs in (dict(alpha_deg=15.0), dict(alpha_deg=15.0, region=[CONE], tolerance=0.02),
                   dict(alpha_deg=4.0, method="EXACT", scope="ALL", profile="BRIGHT_RIM"),
                   dict(alpha_deg=camera.alpha_deg, from_lens=True, camera=camera, interpolation="Cubic")):
        later = rq.prepare_request(**kwargs, **SKY)
        assert later.key is None
        known = rq.prepare_request(**kwargs, **SKY, source_digest="d")
        assert later.with_digest("d") == known and known.key is not None
        assert later.with_digest("e").key != known.key


def test_prepare_request_region():
    req = rq.prepare_request(15.0, **SKY, source_digest="d", region=[CONE])
    assert req.outside == "coarse" and req.region_list == [[0.0, 1.0, 0.0, 30.0]]
    # a cone of 180 degrees covers the sphere: no region, the whole sky computed
    whole = rq.prepare_request(15.0, **SKY, source_digest="d", region=[CONE, (np.array([1.0, 0.0, 0.0]), 180.0)])
    assert whole.region is None and whole.outside == "source"
    assert whole.key == rq.prepare_request(15.0, **SKY, source_digest="d").key
    # unit axes are kept bit for bit (normalising again would move their last bit: other keys, other results)
    axis = np.array([0.3, 0.4, 0.5]) / np.linalg.norm([0.3, 0.4, 0.5])
    assert rq.prepare_request(15.0, **SKY, region=[(axis, 20.0)]).region == ((tuple(axis), 20.0),)
    assert rq.prepare_request(15.0, **SKY, region=[([0.0, 0.0, 2.0], 20.0)]).region == (((0.0, 0.0, 1.0), 20.0),)


def test_prepare_request_is_plain_data():
    made = [rq.prepare_request(15.0, **SKY, source_digest="d", region=[CONE]) for _ in range(2)]
    assert made[0] == made[1] and hash(made[0]) == hash(made[1])
    assert made[0] != rq.prepare_request(16.0, **SKY, source_digest="d", region=[CONE])


@pytest.mark.parametrize("changes, error, message", [
    (dict(method="FAST"), ValueError, "method must be one of 'AUTO', 'EXACT', 'ANGULAR', 'BLOCK', 'IMITATION'"),
    (dict(scope="SKY"), ValueError, "scope must be one of 'BACKGROUND', 'ALL'; got 'SKY'"),
    (dict(profile="SQUARE"), ValueError, "profile must be one of 'uniform', 'bright_rim', 'bright_center'"),
    (dict(profile="BRIGHT_RIM", method="ANGULAR"), ValueError,
     "the Bright Rim bokeh needs the Auto or Exact method, not Angular."),
    (dict(resolution=100), ValueError, "resolution must be 0 (the source's) or the source width divided"),
    (dict(alpha_deg=0.0), ValueError, "alpha_deg must be in (0, 180]"),
    (dict(alpha_deg=200.0), ValueError, "alpha_deg must be in (0, 180]"),
    (dict(tolerance=0.0), ValueError, "tolerance must be a positive finite number"),
    (dict(source_size=(0, 0)), ValueError, "source width must be an integer >= 1; got 0"),
    (dict(scope="ALL", region=[CONE]), ValueError, "region is for scope BACKGROUND only"),
    (dict(region=CONE), TypeError, "region must be a sequence of (axis, half_deg) cones"),
    (dict(region=[(np.array([0.0, 0.0, 0.0]), 30.0)]), ValueError, "axis must be a non-zero finite 3-vector"),
])
def test_prepare_request_invalid(changes, error, message):
    kwargs = dict(dict(alpha_deg=15.0, **SKY), **changes)
    with pytest.raises(error) as caught:
        rq.prepare_request(**kwargs)
    assert message in str(caught.value)


def test_invalid_pixels_counts_pixels_and_places_the_first_in_the_full_image():
    img = np.ones((8, 16, 3), np.float32)
    assert setup.invalid_pixels(img, "sky.exr", False) == (img, None)  # all finite: the array itself, no note
    img[2, 5] = (np.nan, np.inf, 0.5)  # one pixel, two bad channels
    img[6, 1, 2] = -np.inf
    with pytest.raises(InvalidCubeError, match=r"2 pixels of 'sky.exr' are not a number \(NaN\) or infinite, "
                       r"the first at column 5, row 2 from the top left: turn on Invalid Pixels as Black"):
        setup.invalid_pixels(img, "sky.exr", False)
    clean, note = setup.invalid_pixels(img, "sky.exr", True)
    assert note == "2 pixels of 'sky.exr' (NaN or infinite) blurred as black."
    assert clean.dtype == np.float32 and np.isfinite(clean).all()
    assert (clean[2, 5] == 0).all() and (clean[6, 1] == 0).all()  # every channel of a bad pixel: black
    mask = np.ones((8, 16), bool)
    mask[2, 5] = mask[6, 1] = False
    np.testing.assert_array_equal(clean[mask], img[mask])
    assert np.isnan(img[2, 5, 0])  # the input is not modified
    one = np.ones((4, 8, 3))
    one[3, 7, 0] = np.nan
    with pytest.raises(InvalidCubeError, match="1 pixel of 'a' is not a number"):
        setup.invalid_pixels(one, "a", False)
    huge = np.full((4, 8, 3), 1e308)  # finite float64 whose sum overflows: nothing to replace
    assert setup.invalid_pixels(huge, "a", False)[1] is None


def test_setup_problems_in_an_artists_words():
    assert setup.equirect_size_problem("sky.exr", 256, 128) is None
    assert setup.equirect_size_problem("sky.exr", 300, 200) == (
        "image 'sky.exr' is 300 x 200 pixels; an equirectangular HDRI is twice as wide as high.")
    assert setup.profile_method_problem("UNIFORM", "ANGULAR") is None
    assert setup.profile_method_problem("bright_center", "EXACT") is None
    assert setup.profile_method_problem("BRIGHT_CENTER", "IMITATION") == (
        "the Bright Center bokeh needs the Auto or Exact method, not Imitation.")


def test_a_lens_too_far_out_of_focus_for_the_window_plane_asks_for_no_plate():
    # its kernel would span more than 90 degrees: the round cap everywhere (`blur_for_camera`'s note), which
    # gives no plate; asking for one anyway used to fail on the missing plate
    from cubefilt_core.camera import Camera
    from cubefilt_core.thin_lens import MAX_KERNEL_RADIUS, blur_for_camera, on_window_plane

    img = np.ones((32, 64, 3), np.float32)
    for focus, planar in ((0.06, True), (0.02, False)):  # kernel radius 0.83 and 2.5 (the limit: 1, tan 45°)
        camera = Camera(np.eye(3), lens_mm=50, focus_distance=focus, fstop=0.5, resolution_x=64, resolution_y=48)
        assert on_window_plane(camera) == (camera.kernel_radius <= MAX_KERNEL_RADIUS) == planar
        request = rq.prepare_request(camera.alpha_deg, from_lens=True, source_name="sky.exr", source_size=(64, 32),
                                     source_digest="d", camera=camera)
        assert (request.plate_options() is not None) == planar
        info = blur_for_camera(img, camera, plate=True, return_info=True)[1]
        assert (info.plate is not None) == planar and (info.path == "window") == planar
