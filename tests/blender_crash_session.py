"""Operators with context.temp_override from a timer while blurs compute (run by tests/test_worker.py, not by pytest).

    xvfb-run blender --factory-startup --python tests/blender_crash_session.py -- OUT.json [thread]

Three interactive blurs one after the other (a cube method: seconds each);
meanwhile a timer runs ``bpy.ops.screen.screenshot`` with
``context.temp_override`` every 50 ms, as other add-ons and scripts do. With
a Python worker thread Blender 3.4.1 segfaulted here in 5 of 5 runs; the blur
runs in a child process instead (`cubefilt_core.service.worker`). With ``thread``
after OUT.json the job is forced onto a thread (to see the crash). Writes
what it saw as JSON to OUT.json and quits.
"""

import json
import os
import sys

import bpy

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
import addon  # noqa: E402

ARGS = sys.argv[sys.argv.index("--") + 1:]
OUT = ARGS[0]
HDRI = os.path.join(REPO, "cubefilt_core", "data", "forest.exr")
SHOT = os.path.join(os.path.dirname(os.path.abspath(OUT)), "shot.png")  # in the test's folder: nothing left behind
log = {"shots_while_blurring": 0, "blurs": [], "job": None}


def override():
    window = bpy.context.window_manager.windows[0]
    area = max(window.screen.areas, key=lambda a: a.width * a.height)
    return bpy.context.temp_override(window=window, area=area)


def setup():
    addon.register()
    if "thread" in ARGS[1:]:
        addon.interactive.cf_worker.python_interpreter = lambda: None  # noqa: E731 (the in-process thread)
    scene = bpy.context.scene
    world = scene.world = bpy.data.worlds.new("World")
    world.use_nodes = True
    tree = world.node_tree
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(HDRI)
    tree.links.new(env.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    start_blur()
    bpy.app.timers.register(shoot, first_interval=0.05)


def start_blur():
    with override():
        bpy.ops.world.cubefilt_blur("INVOKE_DEFAULT", True, alpha=10.0 + len(log["blurs"]), scope="ALL",
                                    method="ANGULAR", resolution=512)  # half: seconds each, also on a busy machine
    log["job"] = type(addon.interactive.InteractiveBlur.current.job).__name__
    log["blurs"].append(None)


def shoot():
    running = addon.interactive.blur_running()
    with override():
        bpy.ops.screen.screenshot(filepath=SHOT)
    log["shots_while_blurring"] += running
    if not addon.interactive.blur_running():
        record = json.loads(bpy.context.scene.world["cubefilt_record"])
        log["blurs"][-1] = [record["alpha"], record["method"]]
        if len(log["blurs"]) >= 3:
            with open(OUT, "w") as f:
                json.dump(log, f)
            bpy.ops.wm.quit_blender()
            return None
        start_blur()
    return 0.05


bpy.app.timers.register(setup, first_interval=0.5)
