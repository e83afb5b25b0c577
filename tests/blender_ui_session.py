"""Drive the add-on through Blender's real UI (run by tests/test_blender_ui.py, not by pytest).

    xvfb-run blender --factory-startup --enable-event-simulate --python tests/blender_ui_session.py -- OUT.json

Blender's window, event loop and timers: the Blur operator is invoked as
from the panel button (INVOKE_DEFAULT: modal, worker thread, preview), then
undone and redone with Blender's undo system, then invoked again and cancelled
with a simulated Esc. Writes what it observed as JSON to OUT.json and quits.
"""

import json
import os
import sys
import time

import bpy

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
import addon  # noqa: E402

OUT = sys.argv[sys.argv.index("--") + 1]
HDRI = os.path.join(REPO, "cubefilt_core", "data", "forest.exr")
log = {"events": []}
t0 = time.monotonic()


def note(*what):
    log["events"].append([round(time.monotonic() - t0, 2), *what])


def world_state():
    world = bpy.context.scene.world
    tree = world.node_tree
    env = tree.nodes.get("Environment Texture")
    return {
        "nodes": sorted(n.name for n in tree.nodes),
        "links": sorted(f"{l.from_node.name}.{l.from_socket.identifier}>{l.to_node.name}.{l.to_socket.identifier}"
                        for l in tree.links),
        "env_image": env.image.name if env and env.image else None,
        "record": json.loads(world["cubefilt_record"]) if "cubefilt_record" in world else None,
        "images": sorted(i.name for i in bpy.data.images),
    }


def override():
    window = bpy.context.window_manager.windows[0]
    area = max(window.screen.areas, key=lambda a: a.width * a.height)
    return window, bpy.context.temp_override(window=window, area=area)


def setup():
    addon.register()
    scene = bpy.context.scene
    world = bpy.data.worlds.new("World")
    scene.world = world
    world.use_nodes = True
    tree = world.node_tree
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(HDRI)
    tree.links.new(env.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    scene.camera.data.dof.use_dof = False
    world.cubefilt.alpha = 20.0  # the panel's settings: before Blender 5.0 an ID property named "cubefilt"
    window, ctx = override()
    with ctx:
        bpy.ops.ed.undo_push(message="cubefilt test scene")
    log["sharp"] = world_state()
    with ctx:
        # a cube method: its final image takes long enough for the preview to show first (auto and exact, on
        # the equirect grid, often finish before the first timer tick, and then no preview is wired)
        result = bpy.ops.world.cubefilt_blur("INVOKE_DEFAULT", True, alpha=20.0, scope="BACKGROUND", method="ANGULAR")
    note("invoke", sorted(result))
    bpy.app.timers.register(watch_first, first_interval=0.02)


def watch_first():
    state = world_state()
    record = state["record"]
    if record and record["result"] == "cubefilt preview":
        note("preview", record["result"])
    if record and record["result"] != "cubefilt preview":
        note("final", record["result"])
        bpy.context.scene.world.cubefilt.scope = "ALL"  # touching the settings must not touch the record
        log["blurred"] = world_state()
        bpy.context.scene.world.cubefilt.scope = "BACKGROUND"
        bpy.app.timers.register(undo_redo, first_interval=0.2)
        return None
    if time.monotonic() - t0 > 120:
        return finish("timeout waiting for the first blur")
    return 0.02


def undo_redo():
    window, ctx = override()
    with ctx:
        bpy.ops.ed.undo()
    log["undone"] = world_state()
    with ctx:
        bpy.ops.ed.redo()
    log["redone"] = world_state()
    image = bpy.data.images[log["redone"]["record"]["result"]]
    log["redone_pixels"] = [tuple(image.size), float(image.pixels[0])]
    with ctx:
        # a cube method again: slow enough to press Esc while its final image computes
        result = bpy.ops.world.cubefilt_blur("INVOKE_DEFAULT", True, alpha=4.0, scope="ALL", method="ANGULAR")
    note("invoke", sorted(result))
    bpy.app.timers.register(cancel_after_preview, first_interval=0.02)
    return None


def cancel_after_preview():
    state = world_state()
    if state["env_image"] == "cubefilt preview":
        note("preview", state["env_image"])
        window = bpy.context.window_manager.windows[0]
        window.event_simulate(type="ESC", value="PRESS")
        window.event_simulate(type="ESC", value="RELEASE")
        bpy.app.timers.register(after_cancel, first_interval=0.5)
        return None
    if time.monotonic() - t0 > 200:
        return finish("timeout waiting for the second preview")
    return 0.02


def after_cancel():
    log["cancelled"] = world_state()
    bpy.app.timers.register(much_later, first_interval=3.0)
    return None


def much_later():
    """A blur that was not really stopped would have wired its preview or final image by now."""
    log["later"] = world_state()
    window, ctx = override()
    with ctx:
        result = bpy.ops.world.cubefilt_blur("INVOKE_DEFAULT", True, alpha=20.0, scope="ALL", method="AUTO")
    note("invoke default", sorted(result))
    log["default_started"] = time.monotonic()
    bpy.app.timers.register(watch_default, first_interval=0.01)
    return None


def watch_default():
    """The default method on the whole sky: when the preview (if any) and the final image arrive."""
    record = world_state()["record"]
    elapsed = round(time.monotonic() - log["default_started"], 2)
    if record and record["result"] == "cubefilt preview" and "default_preview_s" not in log:
        log["default_preview_s"] = elapsed
    if record and record["result"] not in ("cubefilt preview",) and record.get("alpha") == 20.0 \
            and record.get("scope") == "ALL":
        log["default_final_s"] = elapsed
        log["default_record"] = record
        return finish(None)
    if time.monotonic() - t0 > 300:
        return finish("timeout waiting for the default blur")
    return 0.01


def finish(error):
    log["error"] = error
    with open(OUT, "w") as f:
        json.dump(log, f)
    bpy.ops.wm.quit_blender()
    return None


bpy.app.timers.register(setup, first_interval=0.5)
