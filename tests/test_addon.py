"""The Blender add-on under the `bpy` module: wiring, pixels, revert, cache, errors, a Cycles render.

Each test starts from Blender's empty factory file with a world showing a
256 x 128 reduction of the bundled HDRI, a camera, and the add-on registered.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile

import bpy
import numpy as np
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

import addon  # noqa: E402
import cubefilt_core as cf  # noqa: E402
from addon import blurring, image_pixels, interactive, operators, panels, world_record  # noqa: E402
from cubefilt_core.data import EXAMPLE_HDRI  # noqa: E402
from cubefilt_core.imageio import ImageMeta, read_image, srgb_to_linear, write_image  # noqa: E402
from cubefilt_core.resample import downsample_equirect  # noqa: E402
from cubefilt_core.service.record import BlurRecord  # noqa: E402

pytestmark = pytest.mark.addon  # the add-on under the bpy module: make test-matrix runs it under every bpy

ALPHA = 20.0


@pytest.fixture(scope="module")
def small_hdri(tmp_path_factory) -> str:
    """The bundled HDRI reduced to 256 x 128 (energy-exact 2 x 2 means), as EXR."""
    img, _ = read_image(EXAMPLE_HDRI)
    img = downsample_equirect(downsample_equirect(img))
    path = str(tmp_path_factory.mktemp("hdri") / "forest_small.exr")
    write_image(path, img, ImageMeta())
    return path


@pytest.fixture(scope="module", autouse=True)
def registered():
    addon.register()
    yield
    addon.unregister()


def make_world(hdri: str, *, projection: str = "EQUIRECTANGULAR", in_group: bool = False):
    """A fresh file: world = Environment Texture -> Background -> output; a camera looking at the horizon."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    world = bpy.data.worlds.new("World")
    scene.world = world
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    tree = world.node_tree
    background = tree.nodes["Background"]
    env = None
    if in_group:
        group = bpy.data.node_groups.new("Sky", "ShaderNodeTree")
        if hasattr(group, "interface"):
            group.interface.new_socket("Color", in_out="OUTPUT", socket_type="NodeSocketColor")
        else:
            group.outputs.new("NodeSocketColor", "Color")
        out = group.nodes.new("NodeGroupOutput")
        env = group.nodes.new("ShaderNodeTexEnvironment")
        group.links.new(env.outputs["Color"], out.inputs[0])
        node = tree.nodes.new("ShaderNodeGroup")
        node.node_tree = group
        tree.links.new(node.outputs[0], background.inputs["Color"])
    else:
        env = tree.nodes.new("ShaderNodeTexEnvironment")
        tree.links.new(env.outputs["Color"], background.inputs["Color"])
    env.image = bpy.data.images.load(str(hdri))
    env.projection = projection
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(camera)
    scene.camera = camera
    camera.rotation_euler = (math.radians(90), 0.0, 0.0)  # looking along +Y, at the horizon
    return world, env


def tree_snapshot(tree) -> dict:
    """Everything about a node tree that revert must restore."""
    return {
        "nodes": sorted(
            (n.name, n.bl_idname, tuple(round(v, 3) for v in n.location),
             getattr(getattr(n, "image", None), "name", None))
            for n in tree.nodes
        ),
        "links": sorted(
            (l.from_node.name, l.from_socket.identifier, l.to_node.name, l.to_socket.identifier) for l in tree.links
        ),
    }


def result_pixels(image) -> np.ndarray:
    return image_pixels.read_source(image, image_pixels.source_layout(image)).pixels


def record_of(world) -> BlurRecord:
    return BlurRecord.from_json(world["cubefilt_record"])


def test_register_unregister_cleanly():
    assert hasattr(bpy.ops.world, "cubefilt_blur")
    addon.unregister()
    assert not hasattr(bpy.types, "WORLD_OT_cubefilt_blur")
    assert not hasattr(bpy.types.World, "cubefilt")
    addon.register()
    assert hasattr(bpy.types, "WORLD_OT_cubefilt_blur") and hasattr(bpy.types.World, "cubefilt")


def test_all_scope_equals_core_and_keeps_the_original(small_hdri):
    world, env = make_world(small_hdri)
    original = env.image
    before = result_pixels(original).copy()
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL") == {"FINISHED"}
    blurred = env.image
    assert blurred is not original
    expected = cf.blur_equirect(before, ALPHA)
    got = result_pixels(blurred)
    assert got.shape == expected.shape
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-7 * float(expected.max()))
    # the blur really blurred: far from the sharp source
    assert np.abs(got - before).mean() > 0.05 * before.mean()
    np.testing.assert_array_equal(result_pixels(original), before)
    assert original.use_fake_user
    assert blurred.colorspace_settings.name in image_pixels.LINEAR_COLORSPACES
    assert blurred.packed_file is not None, "an unsaved .blend must carry the result packed"


def test_background_scope_wiring_and_region(small_hdri):
    world, env = make_world(small_hdri)
    tree = world.node_tree
    source = result_pixels(env.image)
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="BACKGROUND") == {"FINISHED"}
    assert env.image.name == os.path.basename(small_hdri), "lighting keeps the sharp original"
    mix = tree.nodes["cubefilt camera mix"]
    inputs = {s.identifier: s for s in mix.inputs}
    (factor,) = inputs["Factor_Float"].links
    assert factor.from_socket.name == "Is Camera Ray"
    assert inputs["A_Color"].links[0].from_node == env
    blurred_node = inputs["B_Color"].links[0].from_node
    assert blurred_node.bl_idname == "ShaderNodeTexEnvironment" and blurred_node.image != env.image
    assert tree.nodes["Background"].inputs["Color"].links[0].from_node == mix
    added = [mix, blurred_node, tree.nodes["cubefilt light path"]]
    for node in added:  # artists' words in the node editor and Surface > Color; no node covers another
        assert "cubefilt" not in node.label and node.label
        for other in tree.nodes:
            if other != node:
                dx, dy = abs(node.location.x - other.location.x), abs(node.location.y - other.location.y)
                assert dx >= 240 or dy >= 150, (node.name, other.name, tuple(node.location), tuple(other.location))
    record = record_of(world)
    assert 0.0 < record.computed_fraction < 0.5, "a 39.6 degree camera sees well under half the sky"
    # inside the camera's view the result is the full blur; outside it, a cheap coarse blur (the viewport
    # around the camera's frame looks blurred, not sharp with a hard edge)
    blurred = result_pixels(blurred_node.image)
    full = cf.blur_equirect(source, ALPHA)
    region = cf.region.region_from_list(record.region)
    inside = cf.region.equirect_region_mask(region, 256, 128)
    assert inside.any() and not inside.all()
    np.testing.assert_allclose(blurred[inside], full[inside], rtol=1e-5, atol=1e-6 * float(full.max()))
    coarse = cf.blur_equirect(source, ALPHA, where=region, outside="coarse")
    np.testing.assert_allclose(blurred[~inside], coarse[~inside], rtol=1e-5, atol=1e-6 * float(full.max()))
    assert not np.allclose(blurred[~inside], source[~inside], rtol=1e-2)
    assert record.outside_work_size is not None and record.outside_work_size < record.width
    # the camera's forward direction (+Y) is inside
    assert cf.region.region_contains(region, np.array([0.0, 1.0, 0.0]))
    assert not panels.camera_outside_region(bpy.context.scene, record)
    bpy.context.scene.camera.rotation_euler = (math.radians(90), 0.0, math.radians(180))
    bpy.context.view_layer.update()
    assert panels.camera_outside_region(bpy.context.scene, record)


@pytest.mark.parametrize("scope", ["ALL", "BACKGROUND"])
@pytest.mark.parametrize("in_group", [False, True])
def test_revert_restores_the_tree_exactly(small_hdri, scope, in_group):
    world, env = make_world(small_hdri, in_group=in_group)
    trees = [world.node_tree] + list(bpy.data.node_groups)
    before = [tree_snapshot(t) for t in trees]
    fake_before = env.image.use_fake_user
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope=scope) == {"FINISHED"}
    assert [tree_snapshot(t) for t in trees] != before
    assert bpy.ops.world.cubefilt_revert() == {"FINISHED"}
    assert [tree_snapshot(t) for t in trees] == before
    assert env.image.use_fake_user == fake_before
    assert "cubefilt" not in world
    # no orphan: the result Revert took away is gone from the file, the original is kept
    assert not [image.name for image in bpy.data.images if "cubefilt_key" in image]
    assert env.image.name in bpy.data.images


def test_revert_keeps_a_result_something_else_uses(small_hdri):
    world, env = make_world(small_hdri)
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL") == {"FINISHED"}
    result = record_of(world).result
    material = bpy.data.materials.new("Uses the blur")
    if bpy.app.version < (5, 0, 0):
        material.use_nodes = True
    material.node_tree.nodes.new("ShaderNodeTexImage").image = bpy.data.images[result]
    assert bpy.ops.world.cubefilt_revert() == {"FINISHED"}
    assert result in bpy.data.images and env.image.name != result


def test_rerun_with_other_parameters_starts_from_the_original(small_hdri):
    world, env = make_world(small_hdri)
    before = tree_snapshot(world.node_tree)
    bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="BACKGROUND")
    bpy.ops.world.cubefilt_blur(alpha=30.0, scope="ALL")
    record = record_of(world)
    assert record.original == os.path.basename(small_hdri) and record.alpha == 30.0
    assert "cubefilt camera mix" not in world.node_tree.nodes
    bpy.ops.world.cubefilt_revert()
    assert tree_snapshot(world.node_tree) == before


def test_unchanged_request_reuses_the_result(small_hdri, monkeypatch):
    world, env = make_world(small_hdri)
    bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL")
    first = env.image
    count = len(bpy.data.images)

    def fail(*args, **kwargs):
        raise AssertionError("recomputed an unchanged request")

    monkeypatch.setattr(blurring, "compute", fail)
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL") == {"FINISHED"}
    assert env.image == first and len(bpy.data.images) == count
    # a different request does compute
    with pytest.raises(RuntimeError, match="recomputed"):
        bpy.ops.world.cubefilt_blur(alpha=ALPHA + 1.0, scope="ALL")
    # going back to the first settings reuses the first result, which the second blur left unused
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL") == {"FINISHED"}
    assert env.image == first
    # Revert removes it (no orphan in the file): the same request afterwards computes again
    bpy.ops.world.cubefilt_revert()
    with pytest.raises(RuntimeError, match="recomputed"):
        bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL")


def test_the_button_s_blur_finds_an_unchanged_request_by_the_worker_s_digest(small_hdri, monkeypatch):
    # the Blur button leaves reading and hashing the pixels to the worker (no freeze for an 8K sky); the key
    # then finds the result of the same request, which is wired in, the worker stopped, nothing recomputed
    import time

    from addon import storage

    world, env = make_world(small_hdri)
    bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL")
    first, names = env.image, sorted(i.name for i in bpy.data.images)
    req = blurring.gather(bpy.context, alpha_deg=ALPHA, method="AUTO", tolerance=0.005, scope="ALL", resolution=0,
                          read=False)
    assert req.pixels is None and req.blur.key is None and req.layout.width == req.source.size[0]
    blur = interactive.InteractiveBlur(req).start()
    deadline, state = time.monotonic() + 60, "running"
    while state == "running" and time.monotonic() < deadline:
        state = blur.poll()
        time.sleep(0.01)
    assert state == "done" and blur.reused and blur.job.cancelled
    assert env.image == first and sorted(i.name for i in bpy.data.images) == names
    assert blur.req.blur.key == record_of(world).key == first[storage.IMAGE_KEY]
    # another angle computes: the same pixels as the blocking blur's
    blur = _interactive(ALPHA + 1.0, "ALL")
    deadline, state = time.monotonic() + 60, "running"
    while state == "running" and time.monotonic() < deadline:
        state = blur.poll()
        time.sleep(0.01)
    assert state == "done" and not blur.reused and env.image != first
    computed = result_pixels(env.image)
    bpy.ops.world.cubefilt_revert()
    bpy.ops.world.cubefilt_blur(alpha=ALPHA + 1.0, scope="ALL")
    np.testing.assert_array_equal(result_pixels(env.image), computed)


def test_a_failure_while_the_source_is_copied_says_why_and_changes_nothing(small_hdri, monkeypatch):
    # a full temporary disk (or the image changed under the copy): the artist's words, the world as it was
    import time

    world, env = make_world(small_hdri)
    before = tree_snapshot(world.node_tree)
    for error, words in ((OSError(28, "No space left on device"), "the temporary folder"),
                         (TypeError("expected sequence size 262144"), "changed while its pixels were read")):
        steps = {"before": 0}

        def failing(self, error=error):
            if steps["before"] > 0:
                steps["before"] -= 1
                return False
            raise error

        monkeypatch.setattr(image_pixels.ChunkedRead, "step", failing)
        req = blurring.gather(bpy.context, alpha_deg=ALPHA, method="AUTO", tolerance=0.005, scope="ALL",
                              resolution=0, read=False)
        with pytest.raises(cf.CubefiltError, match=words):  # the first step, at the click: nothing left running
            interactive.InteractiveBlur(req).start()
        assert not interactive.blur_running()
        steps["before"] = 1  # the failing step comes with the first poll
        blur = interactive.InteractiveBlur(req).start()
        folder = blur.job._folder
        assert blur.poll() == "failed" and not interactive.blur_running()
        assert isinstance(blur.job.error, cf.CubefiltError) and words in str(blur.job.error)
        deadline = time.monotonic() + 30  # the job's input file is removed (by a child process)
        while folder.exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert not folder.exists()
        assert tree_snapshot(world.node_tree) == before and "cubefilt_record" not in world


def test_the_source_is_copied_in_short_steps_exactly(small_hdri, monkeypatch):
    # the interactive blur's copy of the source: the job's input made a chunk a step, then the pixels as they are
    from cubefilt_core.service import job as cf_job
    from cubefilt_core.service.job import BlurJob, Stage
    from cubefilt_core.service.request import BlurOptions

    world, env = make_world(small_hdri)
    image = env.image
    monkeypatch.setattr(cf_job, "INPUT_CHUNK_BYTES", 4096 * 4)
    for runner in ("process", "thread"):
        layout = image_pixels.source_layout(image)
        job = (interactive.cf_worker.ProcessBlurJob if runner == "process" else BlurJob)(
            None, [Stage("final", layout.width, BlurOptions(20.0))], layout=layout)
        if runner == "process":
            monkeypatch.setattr(interactive.cf_worker, "INPUT_CHUNK_BYTES", 4096 * 4)
        reading = image_pixels.ChunkedRead(image, job, seconds=0.0)  # one chunk a step
        steps = 1
        while not reading.step():
            assert 0 <= reading.fraction < 1
            steps += 1
        chunks = -(-layout.values // 4096)  # the process's input file is written, then its map touched
        assert steps == (2 * chunks if runner == "process" else chunks) and reading.fraction == 1.0
        expected = np.empty(layout.values, dtype=np.float32)
        image.pixels.foreach_get(expected)
        buffer = job.allocate_input() if runner == "thread" else np.load(job._folder / "input.npy")
        np.testing.assert_array_equal(buffer, expected)
        job.cancel()


def test_a_stored_result_holds_the_floats_exactly(tmp_path, monkeypatch):
    # the packed EXR (cubefilt_core.exr, or the worker's file) as Blender reads it: every float bit for bit,
    # a 35 000 sun and a 1e-3 night included; nothing left on disk
    rng = np.random.default_rng(5)
    pixels = (rng.random((32, 64, 3)) ** 4 * 3).astype(np.float32)
    pixels[3, 5], pixels[20, 40] = (35000.0, 1e-3, 0.0), (1e5, 7e-4, 2.5)
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temporary))  # its own, so other processes' files do not count
    image = image_pixels.store_result("exact floats", pixels)
    assert image.packed_file is not None and image.filepath == ""
    np.testing.assert_array_equal(result_pixels(image), pixels)
    assert os.listdir(temporary) == []
    from cubefilt_core.exr import write_exr

    path = str(tmp_path / "from_the_worker.exr")
    write_exr(path, pixels[::-1].copy())
    image = image_pixels.store_result("from a file", exr_path=path)
    np.testing.assert_array_equal(result_pixels(image), pixels[::-1])


def test_nothing_is_written_before_saving_and_saving_packs_it(small_hdri, tmp_path):
    world, env = make_world(small_hdri)
    blend = str(tmp_path / "scene.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    source = result_pixels(env.image)
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL") == {"FINISHED"}
    assert sorted(os.listdir(tmp_path)) == ["scene.blend"], "nothing written beside the .blend"
    image = env.image
    assert image.packed_file is not None and image.filepath == ""
    np.testing.assert_allclose(result_pixels(image), cf.blur_equirect(source, ALPHA), rtol=1e-6, atol=1e-6)
    bpy.ops.wm.save_mainfile()
    assert sorted(os.listdir(tmp_path)) == ["scene.blend", "scene.blend1"] and image.packed_file is not None
    name = image.name
    bpy.ops.wm.open_mainfile(filepath=blend)
    reopened = bpy.data.images[name]
    assert reopened.packed_file is not None
    np.testing.assert_allclose(result_pixels(reopened), cf.blur_equirect(source, ALPHA), rtol=1e-6, atol=1e-6)


def test_external_storage_writes_on_save_and_leaves_no_orphans(small_hdri, tmp_path, monkeypatch):
    from addon import storage

    monkeypatch.setattr(storage, "storage_mode", lambda: "EXTERNAL")
    world, env = make_world(small_hdri)
    blend = str(tmp_path / "scene.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    source = result_pixels(env.image)
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL") == {"FINISHED"}
    assert not (tmp_path / "cubefilt").exists(), "nothing on disk before the save"
    bpy.ops.wm.save_mainfile()
    image = env.image
    path = bpy.path.abspath(image.filepath)
    assert image.filepath.startswith("//") and os.path.dirname(path) == str(tmp_path / "cubefilt")
    assert image.packed_file is None and os.listdir(tmp_path / "cubefilt") == [os.path.basename(path)]
    on_disk, meta = read_image(path)
    assert meta.file_format == "openexr" and meta.pixel_type == "float"
    np.testing.assert_allclose(on_disk, cf.blur_equirect(source, ALPHA), rtol=1e-6, atol=1e-6)
    # a re-blur: after the next save only the new result's file is left
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA + 5, scope="ALL") == {"FINISHED"}
    bpy.ops.wm.save_mainfile()
    files = os.listdir(tmp_path / "cubefilt")
    assert files == [os.path.basename(bpy.path.abspath(env.image.filepath))] and files[0] != os.path.basename(path)


def test_srgb_png_is_linearised(tmp_path, small_hdri):
    img, _ = read_image(small_hdri)
    png = str(tmp_path / "sky.png")
    write_image(png, np.clip(img / img.max() * 4.0, 0.0, 1.0), ImageMeta(colorspace="srgb", file_format="png",
                                                                           pixel_type="uint8"))
    world, env = make_world(png)
    assert not env.image.is_float and env.image.colorspace_settings.name == "sRGB"
    encoded = np.empty(256 * 128 * env.image.channels, np.float32)
    env.image.pixels.foreach_get(encoded)
    linear = srgb_to_linear(encoded.reshape(128, 256, -1)[::-1, :, :3]).astype(np.float32)
    bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL")
    np.testing.assert_allclose(result_pixels(env.image), cf.blur_equirect(linear, ALPHA), rtol=1e-5, atol=1e-6)


def run_op(**kwargs):
    with pytest.raises(RuntimeError) as caught:
        bpy.ops.world.cubefilt_blur(**kwargs)
    return str(caught.value)


def test_errors_say_what_is_wrong(small_hdri, tmp_path):
    make_world(small_hdri)
    bpy.context.scene.world = None
    assert not bpy.ops.world.cubefilt_blur.poll()

    world, env = make_world(small_hdri)
    world.node_tree.links.remove(env.outputs["Color"].links[0])
    assert "no Environment Texture connected" in run_op(alpha=ALPHA)

    world, env = make_world(small_hdri, projection="MIRROR_BALL")
    assert "mirror ball projection" in run_op(alpha=ALPHA)

    world, env = make_world(small_hdri)
    env.image = None
    assert "has no image" in run_op(alpha=ALPHA)

    gone = tmp_path / "gone.exr"
    gone.write_bytes(open(small_hdri, "rb").read())
    world, env = make_world(str(gone))
    gone.unlink()
    env.image.reload()
    message = run_op(alpha=ALPHA)
    assert "has no pixels" in message and "gone.exr" in message

    world, env = make_world(small_hdri)
    assert "resolution must be 0" in run_op(alpha=ALPHA, resolution=100)

    world, env = make_world(small_hdri)
    bpy.context.scene.render.film_transparent = True
    before = tree_snapshot(world.node_tree)
    assert "Film > Transparent" in run_op(alpha=ALPHA, scope="BACKGROUND")
    assert tree_snapshot(world.node_tree) == before and "cubefilt" not in world
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL") == {"FINISHED"}
    assert any("Only the lighting changes" in n for n in record_of(world).notes)
    bpy.context.scene.render.film_transparent = False

    world, env = make_world(small_hdri)
    world.cycles_visibility.camera = False
    assert "hidden from camera rays" in run_op(alpha=ALPHA, scope="BACKGROUND")
    world.cycles_visibility.camera = True
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="BACKGROUND") == {"FINISHED"}


def _float_image(name: str, rgb: np.ndarray):
    """A generated float image in Blender holding `rgb` ((H, W, 3), row 0 at the top)."""
    height, width = rgb.shape[:2]
    image = bpy.data.images.new(name, width, height, float_buffer=True)
    rgba = np.concatenate([rgb, np.ones((height, width, 1), np.float32)], axis=2)[::-1]
    image.pixels.foreach_set(np.ascontiguousarray(rgba, dtype=np.float32).ravel())
    return image


def test_no_setting_shows_a_keyframe_dot(small_hdri):
    world, _ = make_world(small_hdri)
    props = [p for p in world.cubefilt.bl_rna.properties if p.identifier != "rna_type"]
    assert len(props) >= 9
    for prop in props:
        assert not prop.is_animatable, prop.identifier


def test_setup_problems_grey_the_button_before_the_click(small_hdri, tmp_path):
    # each problem the click would refuse is known before it, in the click's own words, and reading it changes
    # nothing; the button (its poll, from the panel) is greyed with it
    def problem_and_click(world, **click):
        before = tree_snapshot(world.node_tree)
        problem = blurring.setup_problem(bpy.context)
        # (reading the settings makes the world's "cubefilt" property group under bpy 4.x: no record, though)
        assert tree_snapshot(world.node_tree) == before and world_record.RECORD_KEY not in world
        message = run_op(alpha=ALPHA, scope=world.cubefilt.scope, method=world.cubefilt.method,
                         profile=world.cubefilt.profile, **click)
        assert problem is not None and problem[0].isupper() and problem.endswith(".")
        return problem, message

    world, env = make_world(small_hdri)
    assert blurring.setup_problem(bpy.context) is None

    world.node_tree.links.remove(env.outputs["Color"].links[0])
    problem, message = problem_and_click(world)
    assert "no Environment Texture connected" in problem and problem[1:-1] in message

    world, env = make_world(small_hdri, projection="MIRROR_BALL")
    problem, message = problem_and_click(world)
    assert "mirror ball projection" in problem and problem[1:-1] in message

    gone = tmp_path / "gone.exr"
    gone.write_bytes(open(small_hdri, "rb").read())
    world, env = make_world(str(gone))
    gone.unlink()
    env.image.reload()
    problem, message = problem_and_click(world)
    assert "has no pixels" in problem and "gone.exr" in problem and problem[1:-1] in message

    world, env = make_world(small_hdri)
    env.image = _float_image("square", np.ones((64, 64, 3), np.float32))
    problem, message = problem_and_click(world)
    assert "64 x 64 pixels" in problem and "twice as wide as high" in problem and problem[1:-1] in message

    world, env = make_world(small_hdri)
    bpy.context.scene.render.film_transparent = True
    problem, message = problem_and_click(world)
    assert "Film > Transparent" in problem and problem[1:-1] in message
    world.cubefilt.scope = "ALL"  # the lighting can still be blurred
    assert blurring.setup_problem(bpy.context) is None
    bpy.context.scene.render.film_transparent = False

    world, env = make_world(small_hdri)
    world.cubefilt.profile, world.cubefilt.method = "BRIGHT_RIM", "ANGULAR"
    problem, message = problem_and_click(world)
    assert problem == "The Bright Rim bokeh needs the Auto or Exact method, not Angular." and problem[1:-1] in message
    world.cubefilt.method = "EXACT"
    assert blurring.setup_problem(bpy.context) is None

    world, env = make_world(small_hdri)
    world.cubefilt.lens = "ANIMATED"
    assert not bpy.data.filepath
    problem = blurring.setup_problem(bpy.context)
    assert problem.startswith("Save the .blend first")
    with pytest.raises(RuntimeError, match=problem[1:-1]):
        bpy.ops.world.cubefilt_blur(lens="ANIMATED")


def test_invalid_pixels_are_refused_where_they_are_or_blurred_as_black(small_hdri):
    world, env = make_world(small_hdri)
    rgb = np.asarray(read_image(small_hdri)[0], np.float32).copy()
    rgb[10, 17] = (np.inf, 1.0, 1.0)
    rgb[40, 3, 1] = np.nan
    env.image = _float_image("nan_sky", rgb)
    before = tree_snapshot(world.node_tree)
    message = run_op(alpha=ALPHA, scope="ALL", resolution=64)  # the place is the full image's, not the preview's
    assert "2 pixels of 'nan_sky' are not a number (NaN) or infinite" in message
    assert "column 17, row 10 from the top left" in message and "Invalid Pixels as Black" in message
    assert "InvalidCubeError" not in message and "nonfinite" not in message
    assert tree_snapshot(world.node_tree) == before
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL", invalid_as_black=True) == {"FINISHED"}
    record = record_of(world)
    assert any("2 pixels of 'nan_sky' (NaN or infinite) blurred as black" in n for n in record.notes)
    blurred = result_pixels(env.image)
    black = rgb.copy()
    black[10, 17] = black[40, 3] = 0.0
    expected = cf.blur_equirect(black, ALPHA)
    assert np.isfinite(blurred).all()
    np.testing.assert_allclose(blurred, expected, rtol=1e-5, atol=1e-6)
    source = bpy.data.images["nan_sky"]  # keeps its pixels
    assert np.isinf(np.asarray(source.pixels[:]).reshape(128, 256, 4)[::-1][10, 17, 0])


def test_reading_ray_visibility_leaves_no_property_on_the_world(small_hdri):
    world, env = make_world(small_hdri)
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="BACKGROUND") == {"FINISHED"}
    # Blender 4.x creates world["cycles_visibility"] when the group is read; a blur must not read it into being
    assert "cycles_visibility" not in world.keys()


def test_alpha_within_a_texel_changes_nothing(small_hdri):
    world, env = make_world(small_hdri)
    before = tree_snapshot(world.node_tree)
    images = len(bpy.data.images)
    # an expected outcome, said in the status bar (INFO), not an error popup
    assert bpy.ops.world.cubefilt_blur(alpha=0.05) == {"CANCELLED"}
    assert operators.WORLD_OT_cubefilt_blur.last_reason == (
        "A blur of 0.05°, less than one pixel of this 256-px HDRI: nothing to blur.")
    assert tree_snapshot(world.node_tree) == before and len(bpy.data.images) == images and "cubefilt" not in world


def test_resolution_halves_the_output(small_hdri):
    world, env = make_world(small_hdri)
    bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL", resolution=128)
    assert tuple(env.image.size) == (128, 64)


def test_panel_resolution_halves_the_original_on_every_reblur(small_hdri):
    """Half means half of the recorded original, however often the world is blurred again (not of the last result)."""
    world, env = make_world(small_hdri)
    settings = world.cubefilt
    settings.scope, settings.resolution = "ALL", "HALF"
    for angle in (ALPHA, ALPHA + 2.0, ALPHA + 4.0):
        settings.blur_angle = math.radians(angle)
        assert settings.resolution_label(bpy.context) == "128 px"
        assert bpy.ops.world.cubefilt_blur(**settings.operator_values(bpy.context)) == {"FINISHED"}
        assert tuple(env.image.size) == (128, 64)
    settings.resolution = "QUARTER"
    assert settings.resolution_label(bpy.context) == "64 px"


def _render(path: str) -> np.ndarray:
    scene = bpy.context.scene
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    pixels, _ = read_image(path)
    return pixels


@pytest.mark.render
def test_cycles_render_background_blurred_lighting_unchanged(small_hdri, tmp_path):
    """A diffuse sphere in front of the sky: scope BACKGROUND blurs what the camera sees, not the sphere's light."""
    world, env = make_world(small_hdri)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 16
    scene.cycles.use_denoising = False
    scene.cycles.seed = 1
    scene.render.resolution_x = scene.render.resolution_y = 32
    scene.render.resolution_percentage = 100
    settings = scene.render.image_settings
    settings.file_format = "OPEN_EXR"
    settings.color_depth = "32"
    bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, location=(0.0, 6.0, 0.0))
    camera = scene.camera
    camera.location = (0.0, 0.0, 0.0)
    sharp = _render(str(tmp_path / "sharp.exr"))
    bpy.ops.world.cubefilt_blur(alpha=30.0, scope="BACKGROUND")
    background = _render(str(tmp_path / "background.exr"))
    bpy.ops.world.cubefilt_blur(alpha=30.0, scope="ALL")
    everything = _render(str(tmp_path / "all.exr"))
    # the sphere covers the centre, the sky the corners
    yy, xx = np.mgrid[0:32, 0:32]
    radius_px = 16 / math.tan(math.radians(39.6 / 2)) * math.tan(math.asin(1 / 6))
    r = np.hypot(xx + 0.5 - 16, yy + 0.5 - 16)
    sphere, sky = r < radius_px - 2, r > radius_px + 2
    assert sphere.sum() > 30 and sky.sum() > 300

    def rel(a, b, mask):
        return float(np.abs(a[mask] - b[mask]).sum() / np.abs(b[mask]).sum())

    print(f"sky: background vs sharp {rel(background, sharp, sky):.3g}, vs all {rel(background, everything, sky):.3g}; "
          f"sphere: background vs sharp {rel(background, sharp, sphere):.3g}, "
          f"all vs sharp {rel(everything, sharp, sphere):.3g}")
    # the sky is blurred with BACKGROUND, and the same as a full blur of everything
    assert rel(background, sharp, sky) > 0.05
    assert rel(background, everything, sky) < 1e-3
    # the sphere's shading: unchanged with BACKGROUND, changed with ALL
    assert rel(background, sharp, sphere) < 1e-4
    assert rel(everything, sharp, sphere) > 10 * max(rel(background, sharp, sphere), 1e-5)


def _interactive(alpha: float, scope: str, read: bool = False, preview: bool = True):
    # as the Blur button gathers: the worker reads the pixels (`read` False) and tells their digest
    req = blurring.gather(bpy.context, alpha_deg=alpha, method="AUTO", tolerance=0.005, scope=scope, resolution=0,
                          read=read)
    return interactive.InteractiveBlur(req, preview=preview).start()


def test_a_finished_interactive_blur_leaves_no_files_behind(small_hdri):
    # the final result is read before the child exits; the job's folder (an 8K sky's input alone is 537 MB) and
    # the result's EXR folder go all the same
    import time
    from pathlib import Path

    from cubefilt_core.service.worker import ProcessBlurJob

    make_world(small_hdri)
    blur = _interactive(ALPHA + 2.5, "ALL")
    deadline, state = time.monotonic() + 60, "running"
    while state == "running" and time.monotonic() < deadline:
        state = blur.poll()
        time.sleep(0.01)
    assert state == "done" and not blur.reused
    assert isinstance(blur.job, ProcessBlurJob)  # the add-on's runner wherever a Python with NumPy is found
    folders = [blur.job._folder, Path(blur._files)]
    deadline = time.monotonic() + 30
    while any(f.exists() for f in folders) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not any(f.exists() for f in folders), [str(f) for f in folders if f.exists()]


@pytest.mark.slow
def test_interactive_blur_shows_a_preview_then_the_final_result():
    import time

    world, env = make_world(EXAMPLE_HDRI)  # 1024 wide: there is a preview stage
    source = result_pixels(env.image)
    blur = _interactive(40.0, "ALL")
    previews = []
    deadline = time.monotonic() + 120
    state = "running"
    while state == "running" and time.monotonic() < deadline:
        state = blur.poll()
        if blur.preview is not None:
            previews.append(env.image.name)
            assert tuple(env.image.size) == (interactive.PREVIEW_WIDTH, interactive.PREVIEW_WIDTH // 2)
        time.sleep(0.01)
    assert state == "done"
    assert previews and set(previews) == {"cubefilt preview"}
    assert "cubefilt preview" not in bpy.data.images
    np.testing.assert_allclose(result_pixels(env.image), cf.blur_equirect(source, 40.0), rtol=1e-6, atol=1e-5)
    assert record_of(world).result == env.image.name


def test_no_preview_is_computed_where_no_viewport_shows_the_world(tmp_path):
    # a preview is worth its wiring (a shader compile in Blender) only where a viewport draws the world's shader
    world, env = make_world(EXAMPLE_HDRI)
    assert interactive.world_shown(bpy.context) is False  # no window here, as in a Solid viewport
    req = blurring.gather(bpy.context, alpha_deg=20.0, method="AUTO", tolerance=0.005, scope="ALL", resolution=0,
                          read=False)
    for preview, names in ((True, ("preview", "final")), (False, ("final",))):
        job = interactive.make_job(req, str(tmp_path), preview)
        assert job.stage_names == names
        job.cancel()


def test_cancelling_an_interactive_blur_leaves_the_world_as_it_was():
    import time

    world, env = make_world(EXAMPLE_HDRI)
    bpy.ops.world.cubefilt_blur(alpha=40.0, scope="BACKGROUND")
    before_tree, before_record = tree_snapshot(world.node_tree), world["cubefilt_record"]
    images = sorted(i.name for i in bpy.data.images)
    blur = _interactive(5.0, "ALL")  # slow enough to cancel after its preview
    deadline = time.monotonic() + 60
    while blur.preview is None and time.monotonic() < deadline:
        assert blur.poll() == "running"
        time.sleep(0.01)
    assert env.image.name == "cubefilt preview"
    blur.cancel()
    assert not interactive.blur_running()
    # restored at once, before the worker has even stopped
    assert tree_snapshot(world.node_tree) == before_tree
    assert blur.job.wait(30) and blur.job.error is None and blur.job.take_results() == []
    assert tree_snapshot(world.node_tree) == before_tree
    assert BlurRecord.from_json(world["cubefilt_record"]) == BlurRecord.from_json(before_record)
    assert sorted(i.name for i in bpy.data.images) == images


def test_an_undo_while_a_blur_runs_cancels_it_first():
    # an undo or redo however asked for (Ctrl Z, the Edit menu, bpy.ops.ed.undo() in a script) runs the
    # undo/redo handlers first: they cancel the blur, with the world restored and nothing left behind
    import time

    world, env = make_world(EXAMPLE_HDRI)
    bpy.ops.world.cubefilt_blur(alpha=40.0, scope="BACKGROUND")
    before_tree, before_record = tree_snapshot(world.node_tree), world["cubefilt_record"]
    images = sorted(i.name for i in bpy.data.images)
    for handlers, why in ((bpy.app.handlers.undo_pre, "undo"), (bpy.app.handlers.redo_pre, "redo")):
        assert getattr(interactive, f"cancel_for_{why}") in handlers
        blur = _interactive(5.0, "ALL")
        deadline = time.monotonic() + 60
        while blur.preview is None and time.monotonic() < deadline:
            assert blur.poll() == "running"
            time.sleep(0.01)
        for handler in list(handlers):
            handler(bpy.context.scene)
        assert not interactive.blur_running() and blur.cancelled_by == why
        assert tree_snapshot(world.node_tree) == before_tree
        assert blur.job.wait(30) and blur.job.take_results() == []
        assert BlurRecord.from_json(world["cubefilt_record"]) == BlurRecord.from_json(before_record)
        assert sorted(i.name for i in bpy.data.images) == images
    # with nothing running, an undo changes nothing here
    interactive.cancel_for_undo(bpy.context.scene)
    assert tree_snapshot(world.node_tree) == before_tree


def test_alpha_from_the_camera_lens(small_hdri):
    world, env = make_world(small_hdri)
    scene = bpy.context.scene
    data = scene.camera.data
    data.lens, data.dof.aperture_fstop, data.dof.focus_distance = 50.0, 1.4, 0.5
    bpy.context.view_layer.update()
    assert bpy.ops.world.cubefilt_blur(alpha_from_camera=True, alpha=99.0, scope="ALL") == {"FINISHED"}
    expected = 2 * math.degrees(math.atan(50e-3 / 1.4 / 2 / 0.5))  # D = f / N, alpha = 2 atan(D / 2s)
    assert record_of(world).alpha == pytest.approx(expected, abs=1e-4)
    # a focus object counts by its depth along the view axis (+Y here), not its straight distance
    target = bpy.data.objects.new("Target", None)
    scene.collection.objects.link(target)
    target.location = (0.0, 2.0, 1.5)
    data.dof.focus_object = target
    bpy.context.view_layer.update()
    from addon import camera_view

    alpha, _ = camera_view.camera_alpha_deg(scene)
    assert alpha == pytest.approx(2 * math.degrees(math.atan(50e-3 / 1.4 / 2 / 2.0)))
    # Cycles takes the distance's absolute value: an object 2 units behind focuses at 2
    target.location = (0.0, -2.0, 0.0)
    bpy.context.view_layer.update()
    alpha_behind, _ = camera_view.camera_alpha_deg(scene)
    assert alpha_behind == pytest.approx(alpha)
    target.location = (0.0, 0.0, 0.0)  # at the camera: no focus distance
    bpy.context.view_layer.update()
    assert "focus is at the camera" in run_op(alpha_from_camera=True)


def test_dof_setups(small_hdri):
    world, env = make_world(small_hdri)
    dof = bpy.context.scene.camera.data.dof
    dof.use_dof = True
    bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="BACKGROUND")
    bpy.ops.world.cubefilt_dof_setup(mode="PREFILTERED")
    assert not dof.use_dof and "cubefilt_record" in world
    bpy.ops.world.cubefilt_dof_setup(mode="RENDERER")
    assert dof.use_dof and "cubefilt" not in world and "cubefilt camera mix" not in world.node_tree.nodes


class _Layout:
    """Records what a panel draws (labels, props, operators)."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = self.active = False

    def _child(self, *args, **kwargs):
        return _Layout(self.log)

    row = column = box = _child

    def label(self, text="", icon="NONE"):
        self.log.append(text)

    def prop(self, data, name, **kwargs):
        assert hasattr(data, name), name
        self.log.append(f"prop {name}")

    def operator(self, idname, **kwargs):
        module, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, module), name), idname
        self.log.append(f"op {idname}")
        return type("Props", (), {})()


def test_panel_draws_the_settings_the_last_run_and_warnings(small_hdri):
    from types import SimpleNamespace

    world, env = make_world(small_hdri)
    scene = bpy.context.scene

    def draw():
        log = []
        panel = SimpleNamespace(layout=_Layout(log))
        panels.WORLD_PT_cubefilt.draw(panel, SimpleNamespace(world=world, scene=scene,
                                                             region=SimpleNamespace(width=2000),
                                                             preferences=bpy.context.preferences))
        return log

    before = draw()
    assert "op world.cubefilt_blur" in before and "prop alpha_from_camera" in before and "prop blur_angle" in before
    assert "prop invalid_as_black" in before
    world.cubefilt.alpha_from_camera = True
    scene.camera.data.dof.use_dof = True
    scene.camera.data.dof.aperture_fstop, scene.camera.data.dof.focus_distance = 1.4, 0.2  # alpha 10.2 degrees
    bpy.ops.world.cubefilt_blur(alpha_from_camera=True, scope="BACKGROUND")
    after = " | ".join(draw())
    assert "50 mm f/1.4 at 20 cm: 10.2°" in after, after  # the scene's length unit
    assert "Blurred 10.2°" in after and "of the sky, what the camera sees" in after
    assert "renderer blurs this blurred sky again" in after
    assert "The rest of the sky: a quick low-resolution blur, for the viewport" in after  # the record's figure
    assert "outside the region" not in after  # the core's own wording stays out of the panel
    for jargon in ("cap", "texel", "face", "N ="):
        assert jargon not in after
    assert "now gives" not in after and "did not compute" not in after
    scene.camera.data.dof.aperture_fstop *= 2
    scene.camera.rotation_euler = (math.radians(90), 0.0, math.radians(120))
    bpy.context.view_layer.update()
    after = " | ".join(draw())
    assert "now gives" in after and "did not compute" in after
    world.cubefilt.profile, world.cubefilt.method = "BRIGHT_RIM", "BLOCK"  # a setup problem: said before the click
    after = " | ".join(draw())
    assert "The Bright Rim bokeh needs the Auto or Exact method, not Block." in after


def test_the_panel_puts_blur_first_and_the_methods_in_a_closed_advanced_subpanel(small_hdri):
    from types import SimpleNamespace

    world, env = make_world(small_hdri)
    log = []
    context = SimpleNamespace(world=world, scene=bpy.context.scene, region=SimpleNamespace(width=2000),
                              preferences=bpy.context.preferences)
    panels.WORLD_PT_cubefilt.draw(SimpleNamespace(layout=_Layout(log)), context)
    # Blur and Revert before any setting, so they are in sight however long the panel is
    assert log[:2] == ["op world.cubefilt_blur", "op world.cubefilt_revert"]
    assert "prop method" not in log and "prop accuracy" not in log
    advanced = panels.WORLD_PT_cubefilt_advanced
    assert advanced.bl_parent_id == panels.WORLD_PT_cubefilt.__name__ and "DEFAULT_CLOSED" in advanced.bl_options
    log = []
    advanced.draw(SimpleNamespace(layout=_Layout(log)), context)
    assert log == ["prop method", "prop accuracy"]


def test_a_long_blur_says_its_time_and_memory_before_the_click(small_hdri, monkeypatch):
    from types import SimpleNamespace

    from addon import properties

    world, env = make_world(small_hdri)
    context = SimpleNamespace(world=world, scene=bpy.context.scene, region=SimpleNamespace(width=2000),
                              preferences=bpy.context.preferences)

    def drawn():
        log = []
        panels.WORLD_PT_cubefilt.draw(SimpleNamespace(layout=_Layout(log)), context)
        return " | ".join(log)

    assert "This blur" not in drawn()  # 256 px: done before it could be read
    monkeypatch.setattr(properties, "source_width", lambda context: 8192)  # what an 8K HDRI's size says
    world.cubefilt.scope, world.cubefilt.blur_angle = "ALL", math.radians(4.0)
    text = drawn()
    assert "This blur: about " in text and " GB of memory" in text and "Resolution Half: about " in text, text
    world.cubefilt.scope = "BACKGROUND"  # the camera's part is not known before the click
    assert "This blur: up to about " in drawn()
    world.cubefilt.resolution = "HALF"
    assert "Resolution Half" not in drawn()
    world.cubefilt.method = "ANGULAR"  # the paper's methods are not estimated
    assert "This blur" not in drawn()


def test_a_bake_says_its_images_time_and_size_before_the_click(small_hdri, monkeypatch, tmp_path):
    from types import SimpleNamespace

    from addon import properties
    from cubefilt_core.service import estimate

    world, env = make_world(small_hdri)
    scene = bpy.context.scene
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))  # a bake needs a saved file
    context = SimpleNamespace(world=world, scene=scene, region=SimpleNamespace(width=2000),
                              preferences=bpy.context.preferences)

    def drawn():
        log = []
        panels.WORLD_PT_cubefilt.draw(SimpleNamespace(layout=_Layout(log)), context)
        return " | ".join(log)

    monkeypatch.setattr(properties, "source_width", lambda context: 8192)
    data = scene.camera.data
    data.lens, data.dof.focus_distance, data.dof.aperture_fstop = 24.0, 0.3, 1.4
    scene.frame_start, scene.frame_end = 1, 48
    world.cubefilt.lens = "ANIMATED"
    # nothing animates the camera: one image; its cost is the camera's own lens at 8K, 8192 x 4096 float RGB,
    # and its plate: the grid's nodes, half-float RGB
    from addon import camera_view

    one = blurring.bake_estimate(context)
    layout = estimate.grid_layout(camera_view.scene_camera(scene, np.eye(3)), 8192)
    assert one.images == 1 and not one.upper_bound
    assert one.disk_bytes == 8192 * 4096 * 12 + layout.nx * layout.ny * 6
    lens = estimate.estimate_camera_blur(camera_view.scene_camera(scene, np.eye(3)), 8192, 8192 * 4096)
    assert abs(one.seconds - blurring.SPEED.scale(lens.seconds)) < 1e-9 * lens.seconds
    assert "This bake: 1 image, about " in drawn()
    # a pan: up to an image per frame, 48 times the time and the size
    scene.camera.keyframe_insert("rotation_euler", frame=1)
    try:
        pan = blurring.bake_estimate(context)
        assert pan.images == 48 and pan.upper_bound and pan.disk_bytes == 48 * one.disk_bytes
        assert abs(pan.seconds - 48 * one.seconds) < 1e-6 * pan.seconds
        assert "This bake: up to 48 images, about " in drawn() and " on disk." in drawn()
        # Scope All: the disk of the angle over the whole sky, not the camera's lens
        world.cubefilt.scope = "ALL"
        assert blurring.bake_estimate(context).seconds != pan.seconds
    finally:
        scene.camera.animation_data_clear()
        world.cubefilt.lens, world.cubefilt.scope = "STATIC", "BACKGROUND"


def test_adjust_last_operation_shows_accuracy_and_resolution_by_name(small_hdri):
    from types import SimpleNamespace

    world, env = make_world(small_hdri)

    def f9(*set_by_script):
        log = []
        names = {p.identifier: None for p in bpy.ops.world.cubefilt_blur.get_rna_type().properties
                 if p.identifier != "rna_type"}
        fake = SimpleNamespace(**names)
        fake.layout = _Layout(log)
        fake.properties = SimpleNamespace(is_property_set=lambda name: name in set_by_script)
        operators.WORLD_OT_cubefilt_blur.draw(fake, bpy.context)
        return log

    panel = f9("angle", "accuracy", "size")  # what the panel's button sets
    assert "prop accuracy" in panel and "prop size" in panel
    assert "prop tolerance" not in panel and "prop resolution" not in panel
    script = f9("alpha", "tolerance", "resolution")
    assert "prop tolerance" in script and "prop resolution" in script and "prop accuracy" not in script
    size = bpy.ops.world.cubefilt_blur.get_rna_type().properties["size"]
    assert size.name == "Resolution" and [i.identifier for i in size.enum_items] == ["ORIGINAL", "HALF", "QUARTER"]
    # the choices mean what the panel's do; a script's number, where set, wins
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL", accuracy="DRAFT", size="HALF") == {"FINISHED"}
    record = record_of(world)
    assert record.tolerance == 0.02 and record.width == 128
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL", accuracy="DRAFT", tolerance=0.001, size="HALF",
                                       resolution=64) == {"FINISHED"}
    record = record_of(world)
    assert record.tolerance == 0.001 and record.width == 64


def test_panel_says_when_the_settings_no_longer_match_the_blur(small_hdri):
    from types import SimpleNamespace

    world, env = make_world(small_hdri)
    settings = world.cubefilt

    def drawn():
        log = []
        panels.WORLD_PT_cubefilt.draw(SimpleNamespace(layout=_Layout(log)), SimpleNamespace(
            world=world, scene=bpy.context.scene, region=SimpleNamespace(width=2000),
            preferences=bpy.context.preferences))
        return " | ".join(log)

    settings.blur_angle, settings.resolution = math.radians(6.0), "HALF"
    assert bpy.ops.world.cubefilt_blur(**settings.operator_values(bpy.context)) == {"FINISHED"}
    assert "Changed since this blur" not in drawn()
    settings.blur_angle = math.radians(9.0)
    settings.scope = "ALL"
    assert "Changed since this blur: Blur, Scope. Blur again to see it." in drawn()
    settings.blur_angle, settings.scope = math.radians(6.0), "BACKGROUND"
    assert "Changed since this blur" not in drawn()  # back as it was: nothing to do
    settings.resolution = "QUARTER"
    assert "Changed since this blur: Resolution." in drawn()


def test_bokeh_profile_reaches_the_core(small_hdri):
    world, env = make_world(small_hdri)
    source = result_pixels(env.image)
    assert bpy.ops.world.cubefilt_blur(alpha=30.0, scope="ALL", profile="BRIGHT_RIM", method="EXACT",
                                       resolution=128) == {"FINISHED"}
    assert env.image.name == "Blurred forest_small 30° bright rim"
    small = downsample_equirect(source)
    expected = cf.blur_equirect(small, 30.0, "exact", profile="bright_rim")
    np.testing.assert_allclose(result_pixels(env.image), expected, rtol=1e-6, atol=1e-6 * float(expected.max()))
    assert not np.allclose(expected, cf.blur_equirect(small, 30.0, "exact"), rtol=1e-3)
    assert record_of(world).profile == "bright_rim"
    assert "needs the Auto or Exact method" in run_op(alpha=30.0, profile="BRIGHT_CENTER", method="ANGULAR")


def test_animated_camera_region_is_the_union_over_the_frame_range(small_hdri):
    world, env = make_world(small_hdri)
    scene = bpy.context.scene
    camera = scene.camera
    scene.frame_start, scene.frame_end = 1, 20
    camera.rotation_euler = (math.radians(90), 0.0, 0.0)  # frame 1: looking along +Y
    camera.keyframe_insert("rotation_euler", frame=1)
    camera.rotation_euler = (math.radians(90), 0.0, math.radians(90))  # frame 20: looking along -X
    camera.keyframe_insert("rotation_euler", frame=20)
    scene.frame_set(7)
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="BACKGROUND") == {"FINISHED"}
    assert scene.frame_current == 7, "the current frame is restored"
    region = cf.region.region_from_list(record_of(world).region)
    assert len(region) > 1
    for forward in ([0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [-0.7071, 0.7071, 0.0]):
        assert cf.region.region_contains(region, np.array(forward)), forward
    assert not cf.region.region_contains(region, np.array([1.0, -1.0, 0.0]) / math.sqrt(2))
    for frame in (1, 10, 20):
        scene.frame_set(frame)
        assert not panels.camera_outside_region(scene, record_of(world)), frame


def test_a_new_image_on_the_node_replaces_a_stale_blur(small_hdri, tmp_path):
    other_path = str(tmp_path / "other.exr")
    img, _ = read_image(small_hdri)
    write_image(other_path, img[:, ::-1].copy(), ImageMeta())  # mirrored: another sky
    for scope in ("ALL", "BACKGROUND"):
        world, env = make_world(small_hdri)
        bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope=scope)
        other = bpy.data.images.load(other_path)
        env.image = other  # the artist picks another HDRI after blurring
        assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope=scope) == {"FINISHED"}
        record = record_of(world)
        assert record.original == other.name, scope
        assert any("had changed" in n for n in record.notes)
        assert world.node_tree.nodes.get("cubefilt camera mix.001") is None
        bpy.ops.world.cubefilt_revert()
        assert env.image == other, scope


def test_refuses_a_cubefilt_result_as_source(small_hdri):
    world, env = make_world(small_hdri)
    bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="ALL")
    result = env.image
    del world["cubefilt_record"]  # as if another world had made it (a shared node group)
    assert "itself a cubefilt result" in run_op(alpha=ALPHA)
    assert env.image == result


def test_renamed_node_and_muted_links_revert_exactly(small_hdri):
    world, env = make_world(small_hdri)
    tree = world.node_tree
    spare = tree.nodes.new("ShaderNodeBackground")
    spare.name = "Spare"
    muted = tree.links.new(env.outputs["Color"], spare.inputs["Color"])
    muted.is_muted = True
    before = tree_snapshot(tree)
    mutes = sorted((l.to_node.name, l.is_muted) for l in tree.links)
    bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="BACKGROUND")
    to_spare = spare.inputs["Color"].links[0]
    assert to_spare.from_node.name == "cubefilt camera mix" and to_spare.is_muted
    env.name = "Sky Texture Renamed"
    assert bpy.ops.world.cubefilt_revert() == {"FINISHED"}
    env.name = "Environment Texture"
    assert tree_snapshot(tree) == before
    assert sorted((l.to_node.name, l.is_muted) for l in tree.links) == mutes
    assert "cubefilt_role" not in env


def test_texture_mapping_and_muted_mapping(small_hdri):
    from addon import world_nodes

    world, env = make_world(small_hdri)
    tree = world.node_tree
    assert world_nodes.texture_rotation(env) is not None
    env.texture_mapping.rotation[2] = math.radians(90)
    assert world_nodes.texture_rotation(env) is None, "Cycles applies the node's own texture mapping"
    bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="BACKGROUND")
    assert record_of(world).region is None
    blurred = tree.nodes["cubefilt blurred background"]
    assert tuple(blurred.texture_mapping.rotation) == tuple(env.texture_mapping.rotation)
    bpy.ops.world.cubefilt_revert()
    env.texture_mapping.rotation[2] = 0.0
    coords = tree.nodes.new("ShaderNodeTexCoord")
    mapping = tree.nodes.new("ShaderNodeMapping")
    tree.links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
    tree.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(90))
    rotation = np.array(world_nodes.texture_rotation(env))
    np.testing.assert_allclose(rotation @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-6)
    mapping.mute = True
    np.testing.assert_allclose(np.array(world_nodes.texture_rotation(env)), np.eye(3))


@pytest.mark.slow
def test_interactive_failure_to_store_leaves_the_world_as_it_was(monkeypatch):
    import time

    world, env = make_world(EXAMPLE_HDRI)
    bpy.ops.world.cubefilt_blur(alpha=40.0, scope="BACKGROUND")
    before_tree, before_record = tree_snapshot(world.node_tree), world["cubefilt_record"]

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(blurring, "store", full_disk)
    blur = _interactive(30.0, "ALL")
    # one interactive blur at a time: a second call says so and changes nothing
    assert bpy.ops.world.cubefilt_blur(alpha=10.0, scope="ALL") == {"CANCELLED"}
    assert world["cubefilt_record"] == before_record
    deadline = time.monotonic() + 120
    state = "running"
    while state == "running" and time.monotonic() < deadline:
        state = blur.poll()
        time.sleep(0.01)
    assert state == "failed" and isinstance(blur.job.error, OSError)
    assert tree_snapshot(world.node_tree) == before_tree and world["cubefilt_record"] == before_record
    assert "cubefilt preview" not in bpy.data.images and bpy.ops.world.cubefilt_blur.poll()


def test_region_covers_marker_cameras_and_short_held_shots(small_hdri):
    world, env = make_world(small_hdri)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 1200
    first = scene.camera
    second = bpy.data.objects.new("Camera 2", bpy.data.cameras.new("Camera 2"))
    scene.collection.objects.link(second)
    second.rotation_euler = (math.radians(90), 0.0, math.radians(180))  # looking along -Y
    scene.timeline_markers.new("cut", frame=15).camera = second
    # the first camera holds a look along +X for frames 612-615 only (constant interpolation)
    first.rotation_euler = (math.radians(90), 0.0, 0.0)
    first.keyframe_insert("rotation_euler", frame=1)
    first.rotation_euler = (math.radians(90), 0.0, math.radians(-90))
    first.keyframe_insert("rotation_euler", frame=612)
    first.rotation_euler = (math.radians(90), 0.0, 0.0)
    first.keyframe_insert("rotation_euler", frame=616)
    from addon.camera_view import action_fcurves

    for fcurve in action_fcurves(first.animation_data.action):
        for point in fcurve.keyframe_points:
            point.interpolation = "CONSTANT"
    scene.timeline_markers.new("back", frame=600).camera = first
    assert bpy.ops.world.cubefilt_blur(alpha=ALPHA, scope="BACKGROUND") == {"FINISHED"}
    region = cf.region.region_from_list(record_of(world).region)
    for forward in ([0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]):
        assert cf.region.region_contains(region, np.array(forward)), forward


def test_from_camera_blurs_the_frame_with_the_camera_s_own_lens(small_hdri):
    # From Camera + Scope Background with a static camera: the frame is the thin lens's background,
    # blades, rotation, ratio and shift read from the camera (compared with the core fed the same
    # numbers written out here); Scope All or a manual angle keep the disk of alpha
    from cubefilt_core.camera import Camera, euler_xyz_matrix
    from cubefilt_core.thin_lens import blur_for_camera

    world, env = make_world(small_hdri)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 300, 200, 50
    data = scene.camera.data
    data.lens, data.shift_x = 24.0, 0.1
    dof = data.dof
    dof.focus_distance, dof.aperture_fstop = 0.2, 1.4
    dof.aperture_blades, dof.aperture_rotation, dof.aperture_ratio = 6, math.radians(20.0), 1.6
    scene.camera.rotation_euler = (math.radians(90), 0.0, math.radians(30))
    bpy.context.view_layer.update()
    original = tree_snapshot(world.node_tree)
    assert bpy.ops.world.cubefilt_blur(alpha_from_camera=True, scope="BACKGROUND") == {"FINISHED"}
    record = record_of(world)
    result = result_pixels(bpy.data.images[record.result])
    source = result_pixels(env.image)
    camera = Camera(euler_xyz_matrix((90, 0, 30)), lens_mm=24, shift_x=0.1, resolution_x=150, resolution_y=100,
                    focus_distance=0.2, fstop=1.4, blades=6, blade_rotation_deg=20, ratio=1.6)
    expected = blur_for_camera(source, camera)
    np.testing.assert_allclose(result, expected, rtol=2e-5, atol=1e-6)
    assert record.method == "camera"
    # camera rays read the camera's plate over the frame: the core's own, with its geometry
    from addon import storage, world_nodes

    plate = storage.find_plate(record.key)
    _, info = blur_for_camera(source, camera, plate=True, return_info=True)
    width, height = plate.size
    plate_rgb = np.array(plate.pixels[:], dtype=np.float32).reshape(height, width, 4)[::-1, :, :3]  # rows bottom first
    # packed in 16-bit floats (the sky is within their range): rounded to nearest, a half-float step at most
    np.testing.assert_allclose(plate_rgb, info.plate.pixels.astype(np.float16), rtol=2.0**-10, atol=1e-7)
    assert plate.packed_file.size < 0.6 * plate_rgb.nbytes  # 6 bytes a pixel at most, where 32-bit is 12
    np.testing.assert_allclose(list(plate[world_nodes.PLATE_WINDOW]), info.plate.window, rtol=1e-6, atol=1e-7)
    lookup = world.node_tree.nodes[world_nodes.PLATE_NODE]
    assert lookup.image == plate and lookup.extension == "CLIP" and lookup.name in record.added
    disk = cf.blur_equirect(source, camera.alpha_deg, "exact")
    assert np.abs(result - disk).max() > 0.05 * np.abs(disk).max()  # the shape shows
    # Revert takes every node away again, and both images (no orphans); the same request then makes them again
    before = tree_snapshot(world.node_tree)
    assert bpy.ops.world.cubefilt_revert() == {"FINISHED"}
    assert tree_snapshot(world.node_tree) == original
    assert storage.find_plate(record.key) is None and record.result not in bpy.data.images
    assert bpy.ops.world.cubefilt_blur(alpha_from_camera=True, scope="BACKGROUND") == {"FINISHED"}
    assert tree_snapshot(world.node_tree) == before and storage.find_plate(record.key) is not None
    # a manual angle: the disk, as before
    assert bpy.ops.world.cubefilt_blur(alpha_from_camera=False, alpha=3.0, scope="BACKGROUND") == {"FINISHED"}
    assert record_of(world).method != "camera" and world_nodes.PLATE_NODE not in world.node_tree.nodes


def test_the_camera_s_own_lens_reads_the_source_as_the_node_interpolates_it(small_hdri):
    # Cycles on the CPU reads "Cubic" and "Smart" as its cubic B-spline: the frame is blurred from
    # that reading, and it is another request (another key) than the same camera with "Linear"
    from cubefilt_core.camera import Camera, euler_xyz_matrix
    from cubefilt_core.thin_lens import blur_for_camera

    world, env = make_world(small_hdri)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 150, 100, 100
    data = scene.camera.data
    data.lens, data.dof.focus_distance, data.dof.aperture_fstop = 24.0, 0.2, 1.4
    scene.camera.rotation_euler = (math.radians(90), 0.0, math.radians(30))
    bpy.context.view_layer.update()
    camera = Camera(euler_xyz_matrix((90, 0, 30)), lens_mm=24, resolution_x=150, resolution_y=100,
                    focus_distance=0.2, fstop=1.4)
    keys = []
    for interpolation, read_as in (("Linear", "Linear"), ("Smart", "Cubic"), ("Closest", "Closest")):
        env.interpolation = interpolation
        assert bpy.ops.world.cubefilt_blur(alpha_from_camera=True, scope="BACKGROUND") == {"FINISHED"}
        record = record_of(world)
        expected = blur_for_camera(result_pixels(env.image), camera, interpolation=read_as)
        np.testing.assert_allclose(result_pixels(bpy.data.images[record.result]), expected, rtol=2e-5, atol=1e-6)
        keys.append(record.key)
    assert len(set(keys)) == 3


@pytest.mark.render
@pytest.mark.slow
def test_cycles_renders_the_camera_s_own_lens_as_its_depth_of_field(tmp_path):
    """The add-on's world (From Camera, Background: its plate over the frame), rendered without depth of field,
    against Cycles rendering the sharp world with the camera's depth of field: within the renders' noise,
    where the disk of the lens's angle is many times off (a 6-blade squeezed aperture, the sun in the frame)."""
    world, env = make_world(EXAMPLE_HDRI)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    cycles = scene.cycles
    cycles.device, cycles.use_denoising, cycles.use_adaptive_sampling = "CPU", False, False
    cycles.pixel_filter_type, cycles.filter_width, cycles.max_bounces = "BOX", 1.0, 0
    world.cycles.sampling_method = "NONE"
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 90, 60, 100
    settings = scene.render.image_settings
    settings.file_format, settings.color_depth = "OPEN_EXR", "32"
    img = read_image(EXAMPLE_HDRI)[0][..., :3]
    row, col = np.unravel_index(int(np.argmax(img.sum(axis=-1))), img.shape[:2])
    sun = cf.equirect_directions(img.shape[1], img.shape[0])[row, col]
    heading = math.atan2(sun[1], sun[0]) + math.radians(10)  # the sun off the axis, in the frame
    camera = scene.camera
    camera.location = (0.0, 0.0, 0.0)
    camera.rotation_euler = (math.radians(90) + math.asin(sun[2]) - math.radians(4), 0.0, heading - math.pi / 2)
    data = camera.data
    data.lens = 24.0
    dof = data.dof
    dof.focus_distance, dof.aperture_fstop = 0.3, 1.4
    dof.aperture_blades, dof.aperture_rotation, dof.aperture_ratio = 6, math.radians(20.0), 1.6
    bpy.context.view_layer.update()

    def render(name: str, samples: int, seed: int = 0) -> np.ndarray:
        cycles.samples, cycles.seed = samples, seed
        return _render(str(tmp_path / f"{name}.exr"))[..., :3].astype(np.float64)

    dof.use_dof = True
    seeds = [render(f"dof{seed}", 1024, seed) for seed in (0, 1)]
    dof.use_dof = False
    yy, xx = np.mgrid[0:60, 0:90]
    edge = np.hypot((xx + 0.5 - 45) / 45, (yy + 0.5 - 30) / 30) > 0.7 * math.sqrt(2)  # the frame's outer 30 %
    whole = np.ones_like(edge)

    def l1(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
        return float(np.abs(a[mask] - b[mask]).sum() / np.abs(b[mask]).sum())

    noise = {name: l1(seeds[0], seeds[1], mask) / math.sqrt(2.0) for name, mask in (("whole", whole), ("edge", edge))}

    def error(prefiltered: np.ndarray) -> dict:
        return {name: float(np.mean([l1(prefiltered, s, mask) for s in seeds]))
                for name, mask in (("whole", whole), ("edge", edge))}

    assert bpy.ops.world.cubefilt_blur(alpha_from_camera=True, scope="BACKGROUND") == {"FINISHED"}
    own_lens = error(render("own_lens", 256))
    assert bpy.ops.world.cubefilt_blur(alpha_from_camera=False, alpha=record_of(world).alpha,
                                       scope="BACKGROUND") == {"FINISHED"}
    disk = error(render("disk", 256))
    print(f"\nrelative L1 against Cycles' DOF (whole frame, outer 30 %): own lens {own_lens}, disk {disk}, "
          f"noise {noise}")
    for part in ("whole", "edge"):
        assert own_lens[part] < 1.4 * noise[part] and disk[part] > 5 * own_lens[part], part


def test_from_camera_with_a_panoramic_camera_is_the_cap_of_its_angle(small_hdri):
    # a panoramic camera focuses on a sphere: the cap of alpha around every ray is its own lens
    world, env = make_world(small_hdri)
    scene = bpy.context.scene
    data = scene.camera.data
    data.type = "PANO"
    if hasattr(data, "panorama_type"):
        data.panorama_type = "EQUIRECTANGULAR"
    data.lens, data.dof.aperture_fstop, data.dof.focus_distance = 50.0, 1.4, 0.5
    bpy.context.view_layer.update()
    assert bpy.ops.world.cubefilt_blur(alpha_from_camera=True, scope="BACKGROUND") == {"FINISHED"}
    record = record_of(world)
    alpha = 2 * math.degrees(math.atan(50e-3 / 1.4 / 2 / 0.5))
    assert record.alpha == pytest.approx(alpha, abs=1e-4) and record.method == "camera"
    source = result_pixels(env.image)
    expected = cf.blur_equirect(source, cf.Camera(np.eye(3), lens_mm=50, fstop=1.4, focus_distance=0.5).alpha_deg)
    np.testing.assert_allclose(result_pixels(bpy.data.images[record.result]), expected, rtol=2e-5, atol=1e-6)


def _own_lens_world(hdri: str, monkeypatch, split: bool) -> bpy.types.World:
    """A world of `hdri` and a 24 mm f/1.4 five-blade camera focused at 0.2 m (its own lens: a plate); with `split`
    the plate is packed a poll before the final whatever its size."""
    if split:
        monkeypatch.setattr(interactive, "ONE_POLL_BYTES", 0)
    world, _ = make_world(hdri)
    camera = bpy.context.scene.camera.data
    camera.lens, camera.dof.focus_distance, camera.dof.aperture_fstop, camera.dof.aperture_blades = 24.0, 0.2, 1.4, 5
    bpy.context.view_layer.update()
    return world


def _own_lens_request():
    """The interactive From Camera request of Scope Background for the scene's camera (the pixels left unread)."""
    alpha, _ = blurring.camera_view.camera_alpha_deg(bpy.context.scene)
    return blurring.gather(bpy.context, alpha_deg=alpha, from_lens=True, method="AUTO", tolerance=0.005,
                           scope="BACKGROUND", resolution=0, read=False)


@pytest.mark.slow
@pytest.mark.parametrize("split", [False, True], ids=["one poll", "two polls"])
def test_interactive_failure_to_store_the_final_removes_its_plate(small_hdri, monkeypatch, split):
    # the plate is packed before the final, in the same poll or the one before: a final that cannot be kept
    # (a full disk) leaves neither image, and the world as it was
    import time

    from addon import storage

    world = _own_lens_world(small_hdri, monkeypatch, split)
    before_tree, before_images = tree_snapshot(world.node_tree), sorted(bpy.data.images.keys())

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(blurring, "store", full_disk)
    req = _own_lens_request()
    assert blurring.plate_stage(req) is not None
    blur = interactive.InteractiveBlur(req).start()
    deadline, state = time.monotonic() + 120, "running"
    while state == "running" and time.monotonic() < deadline:
        state = blur.poll()
        time.sleep(0.01)
    assert state == "failed" and isinstance(blur.job.error, OSError)
    assert storage.find_plate(blur.req.blur.key) is None and sorted(bpy.data.images.keys()) == before_images
    assert tree_snapshot(world.node_tree) == before_tree and "cubefilt_record" not in world


@pytest.mark.slow
@pytest.mark.parametrize("split", [False, True], ids=["one poll", "two polls"])
def test_interactive_blur_with_the_camera_s_own_lens_wires_its_plate(small_hdri, monkeypatch, split):
    # the worker computes the plate stage and the final (the camera and the plate's geometry through JSON);
    # the same images as the blocking blur, the plate wired in for camera rays. A small plate and final are
    # packed in one poll; past `ONE_POLL_BYTES` (here every size) the plate a poll before the final
    import time

    from addon import storage, world_nodes

    world = _own_lens_world(small_hdri, monkeypatch, split)
    blur = interactive.InteractiveBlur(_own_lens_request()).start()
    deadline, state, packed_first = time.monotonic() + 120, "running", False
    while state == "running" and time.monotonic() < deadline:
        state = blur.poll()
        if blur._plate is not None and state == "running" and not packed_first:
            # (split) the plate is packed a poll before the final; a save in between removes it as unused ...
            packed_first = True
            storage.drop_unused_results(files=False)
            assert storage.find_plate(blur.req.blur.key) is None
        time.sleep(0.01)
    assert state == "done", blur.job.error
    assert packed_first == split  # ... and the final's poll packs it again
    record = record_of(world)
    plate = storage.find_plate(record.key)
    assert record.method == "camera" and plate is not None
    assert world.node_tree.nodes[world_nodes.PLATE_NODE].image == plate
    interactive_pixels = result_pixels(bpy.data.images[record.result])
    assert bpy.ops.world.cubefilt_revert() == {"FINISHED"}  # removes both images: the blur below computes
    assert record.result not in bpy.data.images and storage.find_plate(record.key) is None
    assert bpy.ops.world.cubefilt_blur(alpha_from_camera=True, scope="BACKGROUND") == {"FINISHED"}
    blocking = record_of(world)
    np.testing.assert_array_equal(result_pixels(bpy.data.images[blocking.result]), interactive_pixels)
