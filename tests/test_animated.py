"""An animated lens in the add-on (`addon/animated.py`) under the `bpy` module: the bake, its files, revert, Cycles.

A focus pull keyframed on the camera's focus distance; Lens = Animated bakes
one EXR per frame (frames of one blur share a file through hard links) into
``cubefilt/<world>/<key>/`` beside the saved .blend and plays them as an image
sequence. The render test checks each frame against Cycles' own depth of
field of the sharp world on that frame. A pan with a zoom (Scope Background)
also bakes each frame's camera plate, read with that frame's keyframed
geometry: checked against the core's plates, and rendered against From
Camera on a still camera.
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


def _pan_scene(hdri: str, folder, pull: dict[int, float], yaws: dict[int, float], lenses: dict[int, float]):
    """`focus_pull_scene` with the camera also turning, yaw `yaws[f]` degrees on frame f, and zooming, its focal
    length `lenses[f]` mm (constant keys)."""
    scene, world, env = focus_pull_scene(hdri, folder, pull=pull)
    camera = scene.camera
    camera.rotation_mode = "XYZ"
    for frame, yaw in yaws.items():
        camera.rotation_euler = (math.radians(90), 0.0, math.radians(yaw))
        camera.keyframe_insert("rotation_euler", frame=frame)
    for frame, lens in lenses.items():
        camera.data.lens = lens
        camera.data.keyframe_insert("lens", frame=frame)
    for fcurve in _fcurves(camera) + _fcurves(camera.data):
        for point in fcurve.keyframe_points:
            point.interpolation = "CONSTANT"
    scene.frame_set(scene.frame_start)
    bpy.ops.wm.save_mainfile()
    return scene, world, env


#: A pan with a zoom and a focus change, its first and last frames in focus (blurs within a pixel: the source, no
#: plate).
PAN_PULL = {1: 1000.0, 2: 0.3, 3: 0.3, 4: 0.6, 5: 1000.0}
PAN_YAW = {1: 0.0, 2: 0.0, 3: 15.0, 4: 30.0, 5: 30.0}
PAN_LENS = {1: 50.0, 2: 50.0, 3: 50.0, 4: 35.0, 5: 35.0}
IN_FOCUS = (1, 5)


def _plate_node(tree):
    return next(n for n in tree.nodes if n.name.startswith(world_nodes.PLATE_NODE))


def test_a_pan_s_camera_rays_read_each_frame_s_own_plate_and_revert_removes_its_keys(small_hdri, tmp_path):
    from types import SimpleNamespace

    import OpenImageIO as oiio

    from addon import blurring
    from cubefilt_core.thin_lens import blur_for_camera

    scene, world, env = _pan_scene(small_hdri, tmp_path, PAN_PULL, PAN_YAW, PAN_LENS)
    tree = world.node_tree
    before = len(tree.nodes)
    # the artist's driver on the world's strength: the tree has animation data, no action; Revert keeps it
    driver = tree.nodes["Background"].inputs["Strength"].driver_add("default_value").driver
    driver.type, driver.expression = "AVERAGE", ""
    variable = driver.variables.new()
    variable.targets[0].id, variable.targets[0].data_path = scene.camera, "location.z"
    actions = sorted(a.name for a in bpy.data.actions)  # the camera's
    world.cubefilt.lens = "ANIMATED"
    scene.frame_set(2)  # the panel's estimate reads the current frame's lens (frame 1 is in focus)
    estimate = blurring.bake_estimate(SimpleNamespace(world=world, scene=scene, preferences=bpy.context.preferences))
    assert bpy.ops.world.cubefilt_blur(lens="ANIMATED") == {"FINISHED"}  # Scope Background
    record = record_of(world)
    assert record.method == "camera" and record.sequence == (1, 5, 4)  # frames 1 and 5: the sharp source
    folder = os.path.join(os.path.dirname(bpy.data.filepath), "cubefilt", "World", record.key[:8])
    written = sum(os.path.getsize(os.path.join(folder, name)) for name in os.listdir(folder))
    assert estimate.images == 5 and 0.25 * estimate.disk_bytes < written <= estimate.disk_bytes  # raw: an upper bound
    texture = _plate_node(tree)
    plate_image = texture.image
    assert plate_image.source == "SEQUENCE" and texture.interpolation == "Linear" and texture.extension == "CLIP"
    user = texture.image_user
    assert (user.frame_start, user.frame_duration, user.frame_offset, user.use_auto_refresh) == (1, 5, 0, True)
    assert os.path.dirname(bpy.path.abspath(plate_image.filepath)) == folder
    src = read_image(small_hdri)[0][..., :3]
    dots = sorted((n for n in tree.nodes if n.type == "VECT_MATH" and n.get(world_nodes.ROLE) == "added"),
                  key=lambda n: -n.location.y)  # x, y, z: top to bottom
    scales = sorted((n for n in tree.nodes if n.type == "MATH" and n.operation == "MULTIPLY_ADD"
                     and n.get(world_nodes.ROLE) == "added"), key=lambda n: -n.location.y)
    facing = next(n for n in tree.nodes if n.type == "MATH" and n.operation == "GREATER_THAN"
                  and n.get(world_nodes.ROLE) == "added")
    sizes = set()
    for frame in PAN_PULL:
        camera = _frame_camera(scene, frame)  # also sets the frame: the keys evaluate
        path = os.path.join(folder, f"forest_small_blur_plate_{frame:04d}.exr")
        plate = read_image(path)[0][..., :3]
        if frame in IN_FOCUS:  # a blank plate the lookup never reads, before the first plate and after the last
            assert plate.shape[:2] == (1, 1) and facing.inputs[1].default_value > 1e3
            continue
        spec = oiio.ImageInput.open(path)
        assert spec.spec().format == oiio.HALF
        spec.close()
        info = blur_for_camera(src, camera, outside="source", plate=True, return_info=True)[1]
        expected = info.plate
        # stored in 16-bit floats (the sky is within their range): rounded to nearest, a half-float step at most
        np.testing.assert_allclose(plate, expected.pixels.astype(np.float16), rtol=2.0**-10, atol=1e-7)
        sizes.add(plate.shape[:2])
        # the lookup at this frame is this frame's camera: its axes, and u, v = 0..1 over its plate's bounds
        for node, axis in zip(dots, (expected.right, expected.up, expected.forward)):
            np.testing.assert_allclose(node.inputs[1].default_value, axis, atol=1e-6)
        (x0, x1, y0, y1) = expected.bounds
        for node, (lo, hi) in zip(scales, ((x0, x1), (y0, y1))):
            scale, offset = node.inputs[1].default_value, node.inputs[2].default_value
            assert abs(scale * lo + offset) < 1e-5 and abs(scale * hi + offset - 1) < 1e-5, frame
        assert facing.inputs[1].default_value == 0.0
    assert len(sizes) == 2  # frame 4's wider lens: a larger plate, in the same sequence
    # a bake of the same request without its plates (made before bakes had them) is baked again, not reused
    bpy.data.images.remove(plate_image)
    assert bpy.ops.world.cubefilt_blur(lens="ANIMATED") == {"FINISHED"}
    assert _plate_node(tree).image.source == "SEQUENCE"
    assert sum(i.source == "SEQUENCE" for i in bpy.data.images) == 2  # the frames and the plates, once each
    assert bpy.ops.world.cubefilt_revert() == {"FINISHED"}
    assert len(tree.nodes) == before and tree.animation_data.action is None
    assert [d.data_path for d in tree.animation_data.drivers] == ['nodes["Background"].inputs[1].default_value']
    assert not any(i.source == "SEQUENCE" for i in bpy.data.images)
    assert sorted(a.name for a in bpy.data.actions) == actions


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


def test_interactive_bake_of_a_pan_wires_each_frame_s_plate(small_hdri, tmp_path):
    import time

    from addon.camera_view import action_fcurves
    from cubefilt_core.thin_lens import blur_for_camera

    scene, world, env = _pan_scene(small_hdri, tmp_path, PAN_PULL, PAN_YAW, PAN_LENS)
    tree = world.node_tree
    tree.nodes["Background"].inputs["Strength"].keyframe_insert("default_value", frame=1)  # the artist's action
    own = tree.animation_data.action
    bake = animated.prepare_bake(bpy.context, None, profile="UNIFORM", method="AUTO", tolerance=0.005,
                                 scope="BACKGROUND", resolution=0)
    job = animated.InteractiveBake(bake).start()  # the worker process, where a Python with NumPy is found
    deadline = time.monotonic() + 120
    while (state := job.poll()) == "running" and time.monotonic() < deadline:
        time.sleep(0.05)
    assert state == "done", job.job.error
    image = _plate_node(world.node_tree).image
    assert image.source == "SEQUENCE" and list(image[world_nodes.PLATE_WINDOWS]["1"]) == list(
        image[world_nodes.PLATE_WINDOWS]["5"]) == [0.0]
    src = read_image(small_hdri)[0][..., :3]
    for frame in (2, 4):
        camera = _frame_camera(scene, frame)
        window = blur_for_camera(src, camera, outside="source", plate=True, return_info=True)[1].plate.window
        np.testing.assert_allclose(image[world_nodes.PLATE_WINDOWS][str(frame)], window, rtol=1e-12, atol=1e-12)
    assert tree.animation_data.action == own and len(action_fcurves(own)) > 1  # the plate's keys beside the artist's
    assert bpy.ops.world.cubefilt_revert() == {"FINISHED"}
    assert tree.animation_data.action == own
    assert [f.data_path for f in action_fcurves(own)] == ['nodes["Background"].inputs[1].default_value']


def _playback(scene, world) -> list:
    """What each frame of a baked Background scope plays: both sequences' image users and the plate lookup's
    keyed values (the camera's forward axis, u's scale, the facing threshold) frame by frame."""
    tree, record = world.node_tree, record_of(world)
    plate = _plate_node(tree)
    shown = [world_nodes.image_user_settings(world_nodes.result_node(tree, record)),
             world_nodes.image_user_settings(plate), plate.image.name]
    dot_z = min((n for n in tree.nodes if n.type == "VECT_MATH" and n.get(world_nodes.ROLE) == "added"),
                key=lambda n: n.location.y)
    scale_u = max((n for n in tree.nodes if n.type == "MATH" and n.operation == "MULTIPLY_ADD"
                   and n.get(world_nodes.ROLE) == "added"), key=lambda n: n.location.y)
    facing = next(n for n in tree.nodes if n.type == "MATH" and n.operation == "GREATER_THAN"
                  and n.get(world_nodes.ROLE) == "added")
    for frame in PAN_PULL:
        scene.frame_set(frame)
        shown.append((tuple(round(v, 6) for v in dot_z.inputs[1].default_value),
                      round(scale_u.inputs[1].default_value, 6), facing.inputs[1].default_value))
    return shown


def test_a_blur_cancelled_after_a_bake_leaves_the_bake_playing_as_before(tmp_path):
    import time

    from addon import blurring, interactive

    scene, world, env = _pan_scene(str(EXAMPLE_HDRI), tmp_path, PAN_PULL, PAN_YAW, PAN_LENS)
    scene.render.resolution_x, scene.render.resolution_y = 96, 64
    bpy.ops.wm.save_mainfile()
    assert bpy.ops.world.cubefilt_blur(lens="ANIMATED") == {"FINISHED"}
    before = _playback(scene, world)
    assert len(set(before[3:])) == 5  # every frame its own geometry, or the lookup off
    req = blurring.gather(bpy.context, alpha_deg=5.0, method="AUTO", tolerance=0.005, scope="ALL", resolution=0,
                          read=False)
    blur = interactive.InteractiveBlur(req).start()  # a 1 K sky: a preview first, wired in over the bake
    deadline = time.monotonic() + 60
    while blur.preview is None and time.monotonic() < deadline:
        assert blur.poll() == "running"
        time.sleep(0.01)
    assert env.image.name == "cubefilt preview"
    blur.cancel()  # the bake wired in again
    assert blur.job.wait(30)
    assert _playback(scene, world) == before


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


@pytest.mark.render
@pytest.mark.slow
def test_each_baked_frame_renders_as_from_camera_does_on_that_frame(small_hdri, tmp_path):
    """Cycles reads each frame's plate with that frame's geometry: a pan's baked frames render as a From Camera
    blur of a still camera set as on that frame does (the same plate and equirect), the frame in focus as the
    sharp world."""

    def shot(name: str):
        (tmp_path / name).mkdir()
        scene, world, env = _pan_scene(small_hdri, tmp_path / name, PAN_PULL, PAN_YAW, PAN_LENS)
        scene.render.engine = "CYCLES"
        cycles = scene.cycles
        cycles.device, cycles.use_denoising, cycles.use_adaptive_sampling, cycles.samples = "CPU", False, False, 4
        cycles.pixel_filter_type, cycles.filter_width, cycles.max_bounces = "BOX", 0.01, 0
        world.cycles.sampling_method = "NONE"
        scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 48, 32, 100
        scene.view_settings.view_transform = "Standard"
        scene.render.image_settings.file_format = "OPEN_EXR"
        scene.render.image_settings.color_depth = "32"
        scene.camera.data.dof.use_dof = False  # the blur is the world's
        return scene, world

    def render(scene, name: str, frame: int) -> np.ndarray:
        scene.frame_set(frame)
        scene.render.filepath = str(tmp_path / f"{name}.exr")
        bpy.ops.render.render(write_still=True)
        return read_image(tmp_path / f"{name}.exr")[0][..., :3].astype(np.float64)

    still = {}
    for frame in (3, 4):  # the camera held as on that frame: From Camera gives its own lens and a plate
        scene, world = shot(f"still{frame}")
        scene.frame_set(frame)
        scene.camera.animation_data_clear()
        scene.camera.data.animation_data_clear()
        assert bpy.ops.world.cubefilt_blur(alpha_from_camera=True, scope="BACKGROUND") == {"FINISHED"}
        assert any(n.name.startswith(world_nodes.PLATE_NODE) for n in world.node_tree.nodes)
        still[frame] = render(scene, f"still{frame}", frame)
    scene, world = shot("bake")
    sharp = {frame: render(scene, f"sharp{frame}", frame) for frame in IN_FOCUS}
    assert bpy.ops.world.cubefilt_blur(lens="ANIMATED") == {"FINISHED"}
    baked = {frame: render(scene, f"baked{frame}", frame) for frame in PAN_PULL if frame != 2}
    weights = np.ones(sharp[1].shape[:2])
    assert relative_l1(still[3], still[4], weights) > 0.05  # the pan moves the sky: a wrong frame would show
    for frame in (3, 4):  # the same plate, the bake's in 16-bit floats: a rounding of at most 2^-11
        assert relative_l1(baked[frame], still[frame], weights) < 2.0**-11, frame
    for frame in IN_FOCUS:  # the lookup off, before the first plate and after the last
        assert relative_l1(baked[frame], sharp[frame], weights) < 1e-4, frame
