"""An animated lens in the core (`cubefilt_core.service.animation`): per-frame alpha, grouping, regions, files."""

from __future__ import annotations

import os

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core.data import EXAMPLE_HDRI
from cubefilt_core.errors import InvalidCubeError
from cubefilt_core.geometry import equirect_solid_angles
from cubefilt_core.imageio import read_image
from cubefilt_core.metrics import relative_l1
from cubefilt_core.region import region_contains
from cubefilt_core.service.animation import (
    FrameLens,
    frame_alphas,
    group_frames,
    group_region,
    parse_frames,
    place_frames,
    relative_alpha_spread,
    sequence_path,
)


def _focus_pull(frames=range(1, 25), near=0.4, far=6.0):
    """A 50 mm f/1.4 lens pulling focus from `near` to `far` metres (log-spaced), camera looking along +X."""
    corners = np.array([[1.0, 0.3, 0.2], [1.0, -0.3, 0.2], [1.0, -0.3, -0.2], [1.0, 0.3, -0.2]])
    distances = np.geomspace(near, far, len(frames))
    return [FrameLens(f, 50.0, 1.4, float(d), corners) for f, d in zip(frames, distances)]


def test_frame_alphas_follow_the_thin_lens():
    lenses = _focus_pull()
    alphas = frame_alphas(lenses)
    for lens in lenses:  # closed form: 2 atan(f / (2 N s)), f in metres
        assert alphas[lens.frame] == pytest.approx(np.degrees(2 * np.arctan(0.05 / (2 * 1.4 * lens.focus_distance))))
    assert alphas[1] > alphas[24]  # focusing farther blurs the background less


def test_frame_alphas_names_the_bad_frame():
    with pytest.raises(InvalidCubeError, match="frame 7"):
        frame_alphas([FrameLens(6, 50.0, 1.4, 1.0), FrameLens(7, 50.0, 1.4, 0.0)])


def test_every_frame_in_exactly_one_group_within_the_tolerance():
    alphas = frame_alphas(_focus_pull())
    alphas.update({30: 2.0, 31: 2.0, 32: 2.0 * 1.001})  # a hold: equal (and nearly equal) alpha
    for tolerance in (0.005, 0.02, 0.2):
        groups = group_frames(alphas, tolerance)
        frames = [f for g in groups for f in g.frames]
        assert sorted(frames) == sorted(alphas)
        for g in groups:
            assert g.highest_deg <= g.lowest_deg * (1 + tolerance) + 1e-12
            assert relative_alpha_spread(g) <= tolerance / 2 + 1e-12
            assert all(g.lowest_deg <= alphas[f] <= g.highest_deg for f in g.frames)
    hold = next(g for g in group_frames(alphas, 0.005) if 30 in g.frames)
    assert {30, 31, 32} <= set(hold.frames)
    # a looser tolerance never needs more images
    counts = [len(group_frames(alphas, t)) for t in (0.001, 0.005, 0.02, 0.2)]
    assert counts == sorted(counts, reverse=True)


def test_frames_within_a_texel_share_the_sharp_source():
    groups = group_frames({1: 0.1, 2: 0.2, 3: 5.0}, 0.005, smallest_deg=0.35)
    assert groups[0].alpha_deg == 0.0 and groups[0].frames == (1, 2)
    assert groups[1].frames == (3,)


def test_sharing_an_image_costs_at_most_the_tolerance():
    """The grouping's promise, measured: the blur at a group's middle alpha against the blur at its edge."""
    img = np.maximum(read_image(EXAMPLE_HDRI)[0], 0.0)[::2, ::2]  # 512 x 256
    omega = np.broadcast_to(equirect_solid_angles(512, 256)[:, None], img.shape[:2])
    for alpha in (2.0, 8.0, 30.0):
        for tolerance in (0.005, 0.02):
            group = group_frames({1: alpha, 2: alpha * (1 + tolerance)}, tolerance)
            assert len(group) == 1
            middle = cf.blur_equirect(img, group[0].alpha_deg, "exact")
            for edge in (alpha, alpha * (1 + tolerance)):
                error = relative_l1(middle, cf.blur_equirect(img, edge, "exact"), omega)
                assert error <= tolerance, (alpha, tolerance, edge, error)


def test_group_region_covers_each_frame_and_none_for_panoramic():
    lenses = _focus_pull()
    lenses[3] = lenses[3]._replace(corners=-lenses[3].corners)  # a whip pan: frame 4 looks the other way
    groups = group_frames(frame_alphas(lenses), 0.5)
    for g in groups:
        region = group_region(g, lenses, 2.0)
        for lens in lenses:
            if lens.frame in g.frames:
                assert region_contains(region, lens.corners).all()
    assert group_region(groups[0], [lenses[0]._replace(corners=None)], 2.0) is None


def test_sequence_names_and_placing_frames(tmp_path):
    assert sequence_path(str(tmp_path), "sky", 7).endswith("sky_0007.exr")
    assert sequence_path(str(tmp_path), "sky", 12345).endswith("sky_12345.exr")
    with pytest.raises(InvalidCubeError):
        sequence_path(str(tmp_path), "sky", -1)
    written = tmp_path / "sky_0001.exr"
    written.write_bytes(b"pixels")
    others = [sequence_path(str(tmp_path), "sky", f) for f in (2, 3)]
    (tmp_path / "sky_0003.exr").write_bytes(b"stale")  # an earlier bake is replaced
    place_frames(str(written), [str(written)] + others)
    for path in others:
        assert open(path, "rb").read() == b"pixels"
        assert not os.path.exists(path + ".part")


@pytest.mark.parametrize("text, frames", [
    ("1-4", [1, 2, 3, 4]), ("12", [12]), ("1,5,9", [1, 5, 9]), ("10-12,30,11", [10, 11, 12, 30]), (" 3 - 4 ", [3, 4]),
])
def test_parse_frames(text, frames):
    assert parse_frames(text) == frames


@pytest.mark.parametrize("text", ["", "a-b", "4-1", "1-2-3", "-3", "1,,2"])
def test_parse_frames_refuses_with_what_is_allowed(text):
    with pytest.raises(InvalidCubeError, match="1-48|ends before"):
        parse_frames(text)


def test_group_cameras_shares_an_image_only_between_equal_cameras():
    from cubefilt_core.camera import Camera, euler_xyz_matrix
    from cubefilt_core.service.animation import group_cameras

    def camera(yaw: float, focus: float) -> Camera:
        return Camera(euler_xyz_matrix((90, 0, yaw)), lens_mm=50, fstop=1.4, focus_distance=focus)

    # a focus pull held on frames 2-3, a pan on 4-5 (the same lens), a frame too sharp to blur on 6
    cameras = {1: camera(0, 0.25), 2: camera(0, 0.5), 3: camera(0, 0.5), 4: camera(10, 0.5), 5: camera(20, 0.5),
               6: camera(0, 1e4)}
    smallest = 0.05
    assert cameras[6].alpha_deg < smallest < min(c.alpha_deg for f, c in cameras.items() if f != 6)
    groups = group_cameras(cameras, smallest_deg=smallest)
    assert [g.frames for g in groups] == [(6,), (1,), (2, 3), (4,), (5,)]
    assert groups[0].alpha_deg == 0.0 and groups[0].lowest_deg == cameras[6].alpha_deg
    for group in groups[1:]:
        assert group.alpha_deg == group.lowest_deg == group.highest_deg == cameras[group.frames[0]].alpha_deg
    assert sorted(f for g in groups for f in g.frames) == sorted(cameras)
