"""An animated lens in the add-on (`addon/animated.py`) under the `bpy` module: the bake, its files, revert, Cycles.

A focus pull keyframed on the camera's focus distance; Lens = Animated bakes
one EXR per frame (frames of one blur share a file through hard links) into
``cubefilt/<world>/<key>/`` beside the saved .blend and plays them as an image
sequence. The render test checks each frame against Cycles' own depth of
field of the sharp world on that frame.
"""

from __future__ import annotations

import math
import os
import sys

import bpy
import numpy as np
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

import addon  # noqa: E402
import cubefilt_core as cf  # noqa: E402
from addon import animated, world_nodes  # noqa: E402
from cubefilt_core.data import EXAMPLE_HDRI  # noqa: E402
from cubefilt_core.geometry import equirect_solid_angles, equirect_uv_to_directions  # noqa: E402
from cubefilt_core.imageio import ImageMeta, read_image, write_image  # noqa: E402
from cubefilt_core.lens import camera_coc_angle_deg  # noqa: E402
from cubefilt_core.metrics import relative_l1  # noqa: E402
from cubefilt_core.resample import downsample_equirect  # noqa: E402
from cubefilt_core.service.record import BlurRecord  # noqa: E402

pytestmark = pytest.mark.addon  # the add-on under the bpy module: make test-matrix runs it under every bpy

#: Focus distances (m) of the pull, frames 1..4: a 50 mm f/1.4 lens gives about 8.2, 4.1, 4.1 and 2.0 degrees.
PULL = {1: 0.25, 2: 0.5, 3: 0.5, 4: 1.0}


@pytest.fixture(scope="module", autouse=True)
def registered():
    addon.register()
    yield
    addon.unregister()


@pytest.fixture(scope="module")
def small_hdri(tmp_path_factory) -> str:
    img, _ = read_image(EXAMPLE_HDRI)
    path = str(tmp_path_factory.mktemp("hdri") / "forest_small.exr")
    write_image(path, downsample_equirect(downsample_equirect(img)), ImageMeta())  # 256 x 128
    return path


def focus_pull_scene(hdri: str, folder, pull=PULL, aim=(1.0, 0.0, 0.0)):
    """A saved .blend: the HDRI as the world, a 50 mm f/1.4 camera looking along `aim`, focus keyframed per `pull`."""
    from mathutils import Vector

    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    world = scene.world = bpy.data.worlds.new("World")
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    tree = world.node_tree
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(str(hdri))
    tree.links.new(env.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    data = bpy.data.cameras.new("Camera")
    camera = bpy.data.objects.new("Camera", data)
    scene.collection.objects.link(camera)
    scene.camera = camera
    camera.rotation_mode = "QUATERNION"
    camera.rotation_quaternion = Vector(aim).to_track_quat("-Z", "Z")
    data.lens, data.dof.aperture_fstop = 50.0, 1.4
    for frame, distance in pull.items():
        data.dof.focus_distance = distance
        data.dof.keyframe_insert("focus_distance", frame=frame)
    for fcurve in _fcurves(data):
        for point in fcurve.keyframe_points:
            point.interpolation = "CONSTANT"
    scene.frame_start, scene.frame_end = min(pull), max(pull)
    scene.frame_set(scene.frame_start)
    bpy.ops.wm.save_as_mainfile(filepath=str(folder / "shot.blend"))
    return scene, world, env


def _fcurves(data):
    from addon.camera_view import action_fcurves

    return action_fcurves(data.animation_data.action)


def record_of(world) -> BlurRecord:
    return BlurRecord.from_json(world["cubefilt_record"])


def test_bake_writes_every_frame_shares_equal_blurs_and_plays_the_sequence(small_hdri, tmp_path):
    scene, world, env = focus_pull_scene(small_hdri, tmp_path)
    assert bpy.ops.world.cubefilt_blur(lens="ANIMATED", scope="ALL", method="EXACT") == {"FINISHED"}
    record = record_of(world)
    assert record.sequence == (1, 4, 3)  # frames 2 and 3 share one blur
    image = env.image
    assert image.source == "SEQUENCE" and image.filepath.startswith("//cubefilt/World/")
    user = env.image_user
    assert (user.frame_start, user.frame_duration, user.frame_offset, user.use_auto_refresh) == (1, 4, 0, True)
    folder = os.path.dirname(bpy.path.abspath(image.filepath))
    files = sorted(os.listdir(folder))
    assert files == [f"forest_small_blur_{f:04d}.exr" for f in range(1, 5)]
    inode = {f: os.stat(os.path.join(folder, name)).st_ino for f, name in zip(range(1, 5), files)}
    assert inode[2] == inode[3] and len({inode[1], inode[2], inode[4]}) == 3  # a hard link, not a copy
    src = read_image(small_hdri)[0][..., :3]
    omega = np.broadcast_to(equirect_solid_angles(256, 128)[:, None], (128, 256))
    for frame, name in zip(range(1, 5), files):
        alpha = camera_coc_angle_deg(50.0, 1.4, PULL[frame])
        baked = read_image(os.path.join(folder, name))[0][..., :3]
        assert relative_l1(baked, cf.blur_equirect(src, alpha, "exact"), omega) < 0.005, frame
    assert not os.path.exists(folder + ".part")


def test_revert_restores_the_node_and_a_repeat_reuses_the_files(small_hdri, tmp_path):
    scene, world, env = focus_pull_scene(small_hdri, tmp_path)
    before = (env.image.name, world_nodes.image_user_settings(env), len(world.node_tree.nodes))
    assert bpy.ops.world.cubefilt_blur(lens="ANIMATED", scope="ALL") == {"FINISHED"}
    folder = os.path.dirname(bpy.path.abspath(env.image.filepath))
    stamp = {name: os.stat(os.path.join(folder, name)).st_mtime_ns for name in os.listdir(folder)}
    assert bpy.ops.world.cubefilt_blur(lens="ANIMATED", scope="ALL") == {"FINISHED"}  # unchanged: nothing computed
    assert {name: os.stat(os.path.join(folder, name)).st_mtime_ns for name in os.listdir(folder)} == stamp
    assert bpy.ops.world.cubefilt_revert() == {"FINISHED"}
    assert (env.image.name, world_nodes.image_user_settings(env), len(world.node_tree.nodes)) == before
    assert "cubefilt_record" not in world


def test_background_scope_bakes_only_what_each_frame_sees(small_hdri, tmp_path):
    scene, world, env = focus_pull_scene(small_hdri, tmp_path)
    assert bpy.ops.world.cubefilt_blur(lens="ANIMATED") == {"FINISHED"}
    record = record_of(world)
    assert record.scope == "BACKGROUND"
    node = world_nodes.result_node(world.node_tree, record)
    assert node.image.source == "SEQUENCE" and env.image.name == "forest_small.exr"
    folder = os.path.dirname(bpy.path.abspath(node.image.filepath))
    src = read_image(small_hdri)[0][..., :3]
    frame1 = read_image(os.path.join(folder, "forest_small_blur_0001.exr"))[0][..., :3]
    # behind the camera (it looks along +X, the sky's u = 0.5 column) the sky is the source's, bit for bit
    assert np.array_equal(frame1[:, :20], src[:, :20]) and not np.array_equal(frame1[:, 118:138], src[:, 118:138])


def _frame_camera(scene, frame: int):
    """Frame `frame`'s camera written out from the scene's values (the world texture is not rotated)."""
    from cubefilt_core.camera import Camera

    scene.frame_set(frame)
    obj, render = scene.camera, scene.render
    percent = render.resolution_percentage / 100
    return Camera(np.array(obj.matrix_world.to_3x3()), lens_mm=obj.data.lens, fstop=obj.data.dof.aperture_fstop,
                  focus_distance=obj.data.dof.focus_distance, resolution_x=round(render.resolution_x * percent),
                  resolution_y=round(render.resolution_y * percent))


def test_background_bake_blurs_each_frame_by_its_camera_s_own_lens(small_hdri, tmp_path):
    from cubefilt_core.thin_lens import blur_for_camera

    scene, world, env = focus_pull_scene(small_hdri, tmp_path)
    assert bpy.ops.world.cubefilt_blur(lens="ANIMATED") == {"FINISHED"}  # Scope Background
    record = record_of(world)
    assert record.method == "camera" and record.sequence == (1, 4, 3)  # frames 2 and 3: the same camera
    folder = os.path.dirname(bpy.path.abspath(world_nodes.result_node(world.node_tree, record).image.filepath))
    src = read_image(small_hdri)[0][..., :3]
    for frame in PULL:
        expected = blur_for_camera(src, _frame_camera(scene, frame), outside="source")
        baked = read_image(os.path.join(folder, f"forest_small_blur_{frame:04d}.exr"))[0][..., :3]
        np.testing.assert_allclose(baked, expected, rtol=2e-5, atol=1e-6 * float(src.max()))


def test_a_pan_is_an_image_per_frame(small_hdri, tmp_path):
    scene, world, env = focus_pull_scene(small_hdri, tmp_path, pull={1: 0.3, 2: 0.3, 3: 0.3})
    camera = scene.camera
    camera.rotation_mode = "XYZ"
    for frame, yaw in ((1, 0.0), (2, 15.0), (3, 30.0)):
        camera.rotation_euler = (math.radians(90), 0.0, math.radians(yaw))
        camera.keyframe_insert("rotation_euler", frame=frame)
    bpy.ops.wm.save_mainfile()
    bake = animated.prepare_bake(bpy.context, method="AUTO", tolerance=0.005, profile="UNIFORM", scope="BACKGROUND",
                                 resolution=0)
    assert bake.own_lens and [g.frames for g in bake.groups] == [(1,), (2,), (3,)]
    assert len({r.key for r in bake.requests}) == 3
    # Scope All keeps the disk of each frame's angle: one image for the three equal lenses
    bake = animated.prepare_bake(bpy.context, method="AUTO", tolerance=0.005, profile="UNIFORM", scope="ALL",
                                 resolution=0)
    assert not bake.own_lens and [g.frames for g in bake.groups] == [(1, 2, 3)]


def test_bake_refuses_an_unsaved_file_and_a_panoramic_frame(small_hdri, tmp_path):
    focus_pull_scene(small_hdri, tmp_path)
    bpy.ops.wm.read_homefile(use_empty=True)  # unsaved now
    scene = bpy.context.scene
    scene.world = bpy.data.worlds.new("World")
    with pytest.raises(RuntimeError, match="Save the .blend first"):
        bpy.ops.world.cubefilt_blur(lens="ANIMATED")
    scene, world, env = focus_pull_scene(small_hdri, tmp_path)
    scene.camera.data.type = "ORTHO"
    with pytest.raises(RuntimeError, match="Frame 1: the camera is ortho"):
        bpy.ops.world.cubefilt_blur(lens="ANIMATED")
    assert "cubefilt_record" not in world


def test_cancelled_bake_leaves_nothing(small_hdri, tmp_path):
    scene, world, env = focus_pull_scene(small_hdri, tmp_path)
    bake = animated.prepare_bake(bpy.context, None, profile="UNIFORM", method="EXACT", tolerance=0.005,
                                 scope="ALL", resolution=0)
    names = [animated.group_stage(bake, i).name for i in range(len(bake.groups))]
    for i, (name, group) in enumerate(zip(names, bake.groups)):  # the status bar's words: frames, not groups
        assert name.startswith(f"blur {i + 1} of {len(bake.groups)} (frame") and str(group.frames[0]) in name
    assert len(set(names)) == len(names) and not any("group" in n for n in names)
    job = animated.InteractiveBake(bake).start()
    assert os.path.isdir(bake.folder + ".part")
    job.cancel()
    assert not os.path.exists(bake.folder + ".part") and not os.path.exists(bake.folder)
    assert env.image.name == "forest_small.exr" and "cubefilt_record" not in world


def test_interactive_bake_finishes_like_the_blocking_one(small_hdri, tmp_path):
    import time

    scene, world, env = focus_pull_scene(small_hdri, tmp_path)
    bake = animated.prepare_bake(bpy.context, None, profile="UNIFORM", method="EXACT", tolerance=0.005,
                                 scope="ALL", resolution=0)
    job = animated.InteractiveBake(bake).start()
    deadline = time.monotonic() + 120
    while (state := job.poll()) == "running" and time.monotonic() < deadline:
        time.sleep(0.05)
    assert state == "done", job.job.error
    assert record_of(world).sequence == (1, 4, 3) and env.image.source == "SEQUENCE"


# -- against Cycles: each frame's prefiltered render is nearest its own frame's thin-lens render --------------

RES, FOV_DEG, DOF_SAMPLES = 32, 14.0, 1024


@pytest.mark.render
@pytest.mark.slow
def test_each_frame_renders_closest_to_its_own_lens(tmp_path):
    img = read_image(EXAMPLE_HDRI)[0][..., :3].astype(np.float32)
    luminance = img @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    row, col = np.unravel_index(int(np.argmax(luminance)), luminance.shape)
    aim = equirect_uv_to_directions(np.array([(col + 0.5) / 1024]), np.array([1.0 - (row + 0.5) / 512]))[0]
    pull = {1: 0.25, 2: 0.4, 3: 0.7}  # 8.2, 5.1 and 2.9 degrees
    scene, world, env = focus_pull_scene(str(EXAMPLE_HDRI), tmp_path, pull, tuple(aim))
    scene.render.engine = "CYCLES"
    cycles = scene.cycles
    cycles.device, cycles.use_denoising, cycles.use_adaptive_sampling = "CPU", False, False
    cycles.pixel_filter_type, cycles.filter_width, cycles.max_bounces = "BOX", 0.01, 0
    world.cycles.sampling_method = "NONE"
    scene.render.resolution_x = scene.render.resolution_y = RES
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    camera = scene.camera.data
    camera.sensor_fit, camera.sensor_width = "HORIZONTAL", 2 * 50.0 * math.tan(math.radians(FOV_DEG / 2))
    camera.dof.aperture_blades = 0

    def render(name: str, frame: int, dof: bool, samples: int) -> np.ndarray:
        scene.frame_set(frame)
        camera.dof.use_dof = dof
        cycles.samples = samples
        scene.render.filepath = str(tmp_path / f"{name}.exr")
        bpy.ops.render.render(write_still=True)
        return read_image(tmp_path / f"{name}.exr")[0][..., :3].astype(np.float64)

    truth = {f: render(f"dof{f}", f, True, DOF_SAMPLES) for f in pull}
    bpy.ops.wm.save_mainfile()
    assert bpy.ops.world.cubefilt_blur(lens="ANIMATED") == {"FINISHED"}  # scope Background: each frame's view
    assert record_of(world).sequence == (1, 3, 3)
    baked = {f: render(f"baked{f}", f, False, 4) for f in pull}
    weights = np.ones((RES, RES))  # a 14 degree view: pixels of nearly equal solid angle
    distance = {(f, g): relative_l1(baked[f], truth[g], weights) for f in pull for g in pull}
    print("\nrelative L1, baked frame (rows) against Cycles DOF frame (columns):\n" + "\n".join(
        f"  {f}: " + "  ".join(f"{distance[f, g]:.4f}" for g in pull) for f in pull))
    for f in pull:
        assert min(pull, key=lambda g: distance[f, g]) == f, distance
        assert distance[f, f] < 0.5 * min(distance[f, g] for g in pull if g != f), distance
