"""The add-on under hostile scenes (the `bpy` module, in-process): a clear error and the scene exactly as it was.

Extends tests/test_addon.py (no world, mirror ball, missing file, node
groups, 8-bit sRGB and cancelling after the preview are covered there).

Undo: under the `bpy` module there is no window, and ``bpy.ops.ed.undo``'s
poll fails ("context is incorrect"), so undo itself cannot be exercised
here. What is tested instead: every operator that changes the scene
declares ``'UNDO'`` in ``bl_options`` (Blender then pushes an undo step
after it), and a failed or cancelled run leaves no partial state for undo
to have to clean up.
"""

from __future__ import annotations

import time

import bpy
import numpy as np
import pytest
from test_addon import make_world, registered, small_hdri, tree_snapshot  # noqa: F401  (fixtures)

from addon import blurring, interactive, operators, world_record  # noqa: E402
from cubefilt_core.data import EXAMPLE_HDRI  # noqa: E402
from cubefilt_core.imageio import ImageMeta, read_image, write_image  # noqa: E402
from cubefilt_core.service.job import Stage  # noqa: E402
from cubefilt_core.service.record import BlurRecord  # noqa: E402

pytestmark = pytest.mark.addon  # the add-on under the bpy module: make test-matrix runs it under every bpy


def scene_state(world) -> dict:
    """What a failed or cancelled run must leave as it was."""
    trees = [world.node_tree] + list(bpy.data.node_groups)
    return {
        "trees": [tree_snapshot(t) for t in trees if t is not None],
        "images": sorted((i.name, i.use_fake_user, i.packed_file is not None) for i in bpy.data.images),
        "props": {k: world[k] for k in world.keys()},
        "world": bpy.context.scene.world.name if bpy.context.scene.world else None,
    }


def run_failing(**kwargs) -> str:
    with pytest.raises(RuntimeError) as caught:
        bpy.ops.world.cubefilt_blur(**kwargs)
    return str(caught.value)


def test_operators_declare_undo_and_undo_needs_a_window():
    for op in (operators.WORLD_OT_cubefilt_blur, operators.WORLD_OT_cubefilt_revert,
               operators.WORLD_OT_cubefilt_dof_setup):
        assert {"REGISTER", "UNDO"} <= set(op.bl_options), op.bl_idname
    assert not bpy.ops.ed.undo.poll()  # no window under the bpy module: undo cannot run here


def test_world_without_nodes_or_output(small_hdri):
    world, env = make_world(small_hdri)
    world.node_tree.nodes.clear()
    before = scene_state(world)
    assert "has no World Output node" in run_failing(alpha=20.0)
    assert scene_state(world) == before
    world, env = make_world(small_hdri)
    world.node_tree.nodes.remove(env)
    before = scene_state(world)
    assert "no Environment Texture connected" in run_failing(alpha=20.0)
    assert scene_state(world) == before


def test_packed_image_without_its_file(small_hdri, tmp_path):
    path = tmp_path / "packed.exr"
    path.write_bytes(open(small_hdri, "rb").read())
    world, env = make_world(str(path))
    env.image.pack()
    path.unlink()
    source = np.array(env.image.pixels[:]).copy()
    assert bpy.ops.world.cubefilt_blur(alpha=20.0, scope="ALL") == {"FINISHED"}
    assert env.image.name != "packed.exr" and bpy.data.images["packed.exr"].packed_file is not None
    np.testing.assert_array_equal(np.array(bpy.data.images["packed.exr"].pixels[:]), source)
    assert bpy.ops.world.cubefilt_revert() == {"FINISHED"}
    assert env.image.name == "packed.exr"


def test_nan_pixels_and_a_square_image_are_refused(small_hdri, tmp_path):
    img, _ = read_image(small_hdri)
    img[5, 7, 0] = np.nan
    write_image(tmp_path / "nan.exr", img, ImageMeta())
    world, env = make_world(str(tmp_path / "nan.exr"))
    before = scene_state(world)
    assert ("1 pixel of 'nan.exr' is not a number (NaN) or infinite, the first at column 7, row 5 from the top left"
            in run_failing(alpha=20.0, scope="ALL"))
    assert scene_state(world) == before
    write_image(tmp_path / "square.exr", np.ones((32, 32, 3), np.float32), ImageMeta())
    world, env = make_world(str(tmp_path / "square.exr"))
    before = scene_state(world)
    assert "is 32 x 32 pixels; an equirectangular HDRI is twice as wide as high" in run_failing(alpha=20.0)
    assert scene_state(world) == before


def test_a_blur_too_big_for_memory_is_refused_with_the_scene_unchanged(small_hdri, monkeypatch):
    from cubefilt_core import free_memory

    world, env = make_world(small_hdri)
    before = scene_state(world)
    monkeypatch.setattr(free_memory, "available_bytes", lambda: 1 << 20)
    message = run_failing(alpha=20.0, scope="ALL", method="EXACT")
    assert "needs about" in message and "use method 'auto'" in message
    assert scene_state(world) == before


def _interactive(alpha: float):
    req = blurring.gather(bpy.context, alpha_deg=alpha, method="AUTO", tolerance=0.005, scope="ALL", resolution=0,
                          read=False)  # as the Blur button: the worker reads the pixels
    return interactive.InteractiveBlur(req).start()


def test_cancel_before_the_preview_changes_nothing():
    world, env = make_world(EXAMPLE_HDRI)
    before = scene_state(world)
    blur = _interactive(5.0)
    blur.cancel()  # at once: the worker stops at its next progress report
    assert blur.job.finished and blur.job.error is None
    assert blur.poll() == "failed"  # nothing to wire in; the world is restored (it never changed)
    assert scene_state(world) == before and world_record.RECORD_KEY not in world


def test_cancel_after_the_preview_without_an_earlier_blur_restores_the_original():
    world, env = make_world(EXAMPLE_HDRI)
    before = scene_state(world)
    blur = _interactive(5.0)
    deadline = time.monotonic() + 60
    while blur.preview is None and time.monotonic() < deadline:
        assert blur.poll() == "running"
        time.sleep(0.01)
    assert env.image.name == "cubefilt preview" and world_record.RECORD_KEY in world
    blur.cancel()
    assert scene_state(world) == before and world_record.RECORD_KEY not in world
    assert env.image.name == "forest.exr"


@pytest.mark.parametrize("worker", ["process", "thread"])
def test_a_final_stage_that_fails_leaves_the_world_as_it_was(monkeypatch, worker):
    world, env = make_world(EXAMPLE_HDRI)
    bpy.ops.world.cubefilt_blur(alpha=40.0, scope="ALL")
    before = scene_state(world)
    if worker == "process":
        # the child's memory estimate refuses the full-size final stage (its preview fits)
        monkeypatch.setenv("CUBEFILT_MEMORY_LIMIT", "20M")
    else:
        real = Stage.run

        def broken(stage, pixels, progress=None):
            if stage.name == "final":
                raise MemoryError("simulated: out of memory in the final stage")
            return real(stage, pixels, progress)

        monkeypatch.setattr(interactive.cf_worker, "python_interpreter", lambda: None)
        monkeypatch.setattr(Stage, "run", broken)
    blur = _interactive(7.0)
    assert type(blur.job).__name__ == ("ProcessBlurJob" if worker == "process" else "BlurJob")
    deadline = time.monotonic() + 60
    state = "running"
    while state == "running" and time.monotonic() < deadline:
        state = blur.poll()
        time.sleep(0.01)
    assert state == "failed" and ("simulated" if worker == "thread" else "needs about") in str(blur.job.error)
    assert scene_state(world) == before
    assert BlurRecord.from_json(world[world_record.RECORD_KEY]).alpha == 40.0
