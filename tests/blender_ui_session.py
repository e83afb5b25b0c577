"""Drive the add-on through Blender's real UI (run by tests/test_blender_ui.py, not by pytest).

    xvfb-run blender --factory-startup --enable-event-simulate SCENE.blend \\
        --python tests/blender_ui_session.py -- OUT_DIR

SCENE.blend is blend_examples/build_scenes.py's example (Suzanne, the forest
HDRI, a 35 mm camera at f/2.8 focused on Suzanne: 0.12° of blur on the sky).
The buttons are found on screen as an artist's mouse finds them: the mouse
is moved over the World panel and Ctrl C is pressed; over an operator button
Blender copies its Python command to the clipboard, which names the button.
Then they are clicked with simulated mouse events. Screenshots go to OUT_DIR;
what the session saw goes to OUT_DIR/ui.json. Steps are generators that
yield the seconds to wait; a timer runs them.
"""

import json
import math
import os
import sys
import time

import bpy

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
import addon  # noqa: E402

OUT = sys.argv[sys.argv.index("--") + 1]
log = {"events": [], "error": None}
t0 = time.monotonic()


def note(*what):
    log["events"].append([round(time.monotonic() - t0, 2), *what])


def window():
    return bpy.context.window_manager.windows[0]


def area_of(kind: str):
    return max((a for a in window().screen.areas if a.type == kind), key=lambda a: a.width * a.height)


def override(area=None):
    return bpy.context.temp_override(window=window(), area=area or area_of("PROPERTIES"))


def world():
    return bpy.context.scene.world


def world_state():
    tree = world().node_tree
    return {
        "nodes": sorted(n.name for n in tree.nodes),
        "links": sorted(f"{l.from_node.name}.{l.from_socket.identifier}>{l.to_node.name}.{l.to_socket.identifier}"
                        for l in tree.links),
        "record": json.loads(world()["cubefilt_record"]) if "cubefilt_record" in world() else None,
        "images": sorted(i.name for i in bpy.data.images),
    }


def running() -> bool:
    return addon.operators.blur_running()


def screenshot(name: str, kind: str = "PROPERTIES") -> None:
    """A screenshot of the largest area of this kind (the panel, or the 3D view)."""
    with override(area_of(kind)):
        bpy.ops.screen.screenshot_area(filepath=os.path.join(OUT, name))
    note("screenshot", name)


def find_button(command: str):
    """(x, y) of the operator button whose Python command starts with `command`, scanning the Properties editor."""
    area = area_of("PROPERTIES")
    region = next(r for r in area.regions if r.type == "WINDOW")
    wm = bpy.context.window_manager
    for x in (region.x + region.width // 4, region.x + region.width // 2, region.x + 3 * region.width // 4):
        for y in range(region.y + region.height - 8, region.y, -8):
            wm.clipboard = ""
            window().event_simulate(type="MOUSEMOVE", value="NOTHING", x=x, y=y)
            yield 0.02
            window().event_simulate(type="C", value="PRESS", ctrl=True, x=x, y=y)
            window().event_simulate(type="C", value="RELEASE", ctrl=True, x=x, y=y)
            yield 0.02
            if wm.clipboard.startswith(command):
                log.setdefault("buttons", {})[command] = [x, y]
                return x, y
    raise RuntimeError(f"no button {command!r} found in the World panel")


def click(xy, arrive: bool = True):
    """Move the mouse over (x, y), let the button under it light up, press and release.

    With `arrive` the mouse first comes from elsewhere, as after an artist's
    change of a setting (Blender keeps the button under a resting mouse as it
    was drawn when the mouse arrived).
    """
    x, y = xy
    if arrive:
        window().event_simulate(type="MOUSEMOVE", value="NOTHING", x=x, y=y + 180)
        yield 0.1
    window().event_simulate(type="MOUSEMOVE", value="NOTHING", x=x, y=y)
    yield 0.1
    log["pressed_at"] = time.monotonic()  # the artist's wait starts here, not with the mouse on its way
    window().event_simulate(type="LEFTMOUSE", value="PRESS", x=x, y=y)
    window().event_simulate(type="LEFTMOUSE", value="RELEASE", x=x, y=y)
    yield 0.05


def until(condition, timeout: float, what: str):
    start = time.monotonic()
    while not condition():
        if time.monotonic() - start > timeout:
            raise RuntimeError(f"timeout waiting for {what}")
        yield 0.02


def redraw():
    """After settings changed from Python: an artist's change comes through the UI, which redraws the panel."""
    for area in window().screen.areas:
        area.tag_redraw()


class StallMeter:
    """The longest the main thread went without running a 10 ms timer while on: a stall the artist feels."""

    def __init__(self, key: str = "stalls"):
        self.on, self.last, self.longest, self.key, self.stopped = False, None, 0.0, key, False
        bpy.app.timers.register(self._tick, first_interval=0.01, persistent=True)

    def _tick(self):
        if self.stopped:
            return None  # its timer ends
        now = time.monotonic()
        if self.on and self.last is not None:
            self.longest = max(self.longest, now - self.last)
            if now - self.last > 0.2:
                log.setdefault(self.key, []).append([round(self.last - t0, 2), round(now - self.last, 3)])
        self.last = now
        return 0.01

    def start(self):
        self.on, self.last, self.longest = True, None, 0.0

    def stop(self) -> float:
        self.on, self.stopped = False, True
        return round(self.longest, 3)


#: When the 3D viewport last drew (a draw handler's stamp, `viewport_idle`).
viewport_drawn_at = [0.0]


def _viewport_drawn():
    viewport_drawn_at[0] = time.monotonic()


def viewport_idle(seconds: float = 1.0):
    """Wait until the viewport has not drawn for `seconds`: a changed world (or a setting on it) has Workbench
    draw 8 anti-aliasing samples, each 0.2-0.5 s under software GL, and a click among them waits for them."""
    yield from until(lambda: time.monotonic() - viewport_drawn_at[0] > seconds, 30, "the viewport to be idle")


def result_alpha():
    record = world_state()["record"]
    return None if record is None else record["alpha"]


def steps():
    window().event_simulate(type="ESC", value="PRESS")  # the splash screen
    window().event_simulate(type="ESC", value="RELEASE")
    addon.register()
    bpy.types.SpaceView3D.draw_handler_add(_viewport_drawn, (), "WINDOW", "POST_PIXEL")
    settings = world().cubefilt
    area_of("PROPERTIES").spaces.active.context = "WORLD"
    view = area_of("VIEW_3D").spaces.active
    view.region_3d.view_perspective = "CAMERA"
    view.shading.use_scene_world = True  # Material Preview shows the world, once it is switched on below
    view.shading.type = "SOLID"  # until then: compiling the world's shaders in software GL holds the UI for seconds
    yield 1.0
    log["sharp"] = world_state()
    screenshot("panel_before.png")
    blur = yield from find_button("bpy.ops.world.cubefilt_blur(")

    # the example camera's own lens: too little to blur, said before the click; the button does nothing
    settings.alpha_from_camera = True
    redraw()
    yield 0.5
    with override():
        log["poll_from_camera"] = bpy.ops.world.cubefilt_blur.poll()
    screenshot("panel_nothing_to_blur.png")
    yield from click(blur)
    yield 1.0
    log["after_click_from_camera"] = world_state()
    settings.alpha_from_camera = False
    redraw()

    # a blur (a cube method: it runs long enough to be seen): the panel during and after it
    settings.method = "ANGULAR"
    redraw()
    yield 0.5
    yield from click(blur)
    yield from until(running, 10, "the first blur to start")
    note("started", settings.method)
    yield 0.5
    screenshot("panel_during.png")
    yield from until(lambda: not running(), 120, "the first blur to end")
    note("final", result_alpha())
    log["blurred"] = world_state()
    yield 0.5
    screenshot("panel_after_first.png")
    # the next click at once, the mouse still on the button: it must work (the same request: the worker's digest
    # finds the result, which is wired in again, nothing computed)
    calls = {"n": 0}
    real = addon.interactive.InteractiveBlur._reuse

    def counted(self):
        reused = real(self)
        calls["n"] += int(reused)
        return reused

    addon.interactive.InteractiveBlur._reuse = counted
    shown = world_state()
    shown = (shown["images"], shown["links"], shown["record"]["result"])
    yield from click(blur, arrive=False)
    yield 0.5
    yield from until(lambda: not running(), 30, "the reused blur to end")
    log["second_click_ran"] = calls["n"]
    after = world_state()
    log["second_click_same"] = (after["images"], after["links"], after["record"]["result"]) == shown
    addon.interactive.InteractiveBlur._reuse = real
    # an artist changes the angle and clicks again: a new blur
    settings.blur_angle = math.radians(5.0)
    redraw()
    yield 0.3
    yield from click(blur)
    yield from until(lambda: running() or result_alpha() == 5.0, 10, "the blur after changing the angle")
    yield from until(lambda: not running(), 120, "the second blur to end")
    note("second", result_alpha())
    settings.method = "AUTO"
    redraw()
    yield 0.5
    screenshot("panel_after.png")
    view.shading.type = "MATERIAL"
    redraw()
    yield 15.0  # the world's shaders compile (software GL)
    screenshot("viewport_after.png", "VIEW_3D")
    view.shading.type = "SOLID"
    redraw()

    # undo and redo of a blur
    blurred = world_state()
    with override():
        bpy.ops.ed.undo()
    log["undone_alpha"] = result_alpha()
    with override():
        bpy.ops.ed.redo()
    log["redone"] = world_state() == blurred
    settings = world().cubefilt  # undo replaced the data: the old reference is gone

    # Esc while a blur computes: the world as before
    settings.method = "ANGULAR"
    redraw()
    settings.blur_angle = math.radians(7.0)
    redraw()
    yield 0.5
    before = world_state()
    yield from click(blur)
    yield from until(running, 10, "the blur to cancel to start")
    yield 0.5
    window().event_simulate(type="ESC", value="PRESS")
    window().event_simulate(type="ESC", value="RELEASE")
    yield 0.5
    log["cancelled"] = world_state() == before and not running()
    yield 3.0
    log["later"] = world_state() == before

    # Ctrl Z while a blur computes: the blur is cancelled (once, by the undo handler) and the undo is done
    # (back to the first blur, 4 degrees); nothing appears later, no orphan image
    yield from click(blur)
    yield from until(running, 10, "the blur to undo to start")
    yield 0.5
    window().event_simulate(type="Z", value="PRESS", ctrl=True)
    window().event_simulate(type="Z", value="RELEASE", ctrl=True)
    yield 0.5
    log["ctrl_z_running"] = running()
    log["ctrl_z_alpha"] = result_alpha()
    log["ctrl_z_now"] = world_state()
    yield 3.0
    log["ctrl_z_later"] = world_state()
    # the same through a script's undo, which no key map sees
    settings = world().cubefilt  # undo replaced the data, the settings with it: the 7 degree blur again
    settings.method = "ANGULAR"
    settings.blur_angle = math.radians(7.0)
    redraw()
    yield 0.5
    yield from click(blur)
    yield from until(running, 10, "the blur to undo from a script to start")
    yield 0.5
    with override():
        bpy.ops.ed.undo()
    yield 0.5
    log["script_undo_running"] = running()
    log["script_undo_now"] = world_state()
    yield 3.0
    log["script_undo_later"] = world_state()
    for _ in range(4):  # back to the second blur (a reused blur is an undo step of its own)
        if result_alpha() == 5.0:
            break
        with override():
            bpy.ops.ed.redo()
    settings = world().cubefilt
    log["after_redos"] = result_alpha()
    settings.method = "ANGULAR"

    # a setup problem greys the button before the click, and a click changes nothing
    settings.profile = "BRIGHT_RIM"  # with a cube method: only Auto and Exact blur a lens profile
    redraw()
    yield 0.5
    with override():
        log["poll_bright_rim_angular"] = bpy.ops.world.cubefilt_blur.poll()
    before = world_state()
    yield from click(blur)
    yield 1.0
    log["click_bright_rim_angular"] = world_state() == before and not running()
    screenshot("panel_setup_problem.png")
    settings.profile = "UNIFORM"
    settings.method = "AUTO"
    redraw()

    # the default method on the whole sky: how soon the final image is there
    settings.scope = "ALL"
    redraw()
    settings.blur_angle = math.radians(20.0)
    redraw()
    yield 0.5
    yield from viewport_idle()
    meter = StallMeter()
    yield 0.2
    meter.start()
    note("whole sky click")
    yield from click(blur)
    start = log.pop("pressed_at")
    preview_s = None
    while not (result_alpha() == 20.0 and not running()):
        if preview_s is None and any(i.name.startswith("cubefilt preview") for i in bpy.data.images):
            preview_s = round(time.monotonic() - start, 2)  # the preview is wired in (the viewport shows it)
            note("whole sky preview")
        if time.monotonic() - start > 60:
            raise RuntimeError("timed out waiting for the whole-sky blur")
        yield 0.02
    log["whole_sky_s"] = round(time.monotonic() - start, 2)
    log["whole_sky_longest_stall_s"] = meter.stop()
    note("whole sky final")
    log["whole_sky_preview_s"] = preview_s
    log["whole_sky"] = world_state()["record"]
    # a setting changed after the blur: the panel says the result no longer matches it (the labels the real
    # panel draws in this redraw are recorded on their way to the layout)
    drawn_labels = []
    label = addon.panels._label

    def recording_label(layout, context, text, icon="NONE"):
        drawn_labels.append(text)
        label(layout, context, text, icon)

    addon.panels._label = recording_label
    try:
        settings.blur_angle = math.radians(9.0)
        redraw()
        yield 0.5
    finally:
        addon.panels._label = label
    log["changed_label"] = [text for text in drawn_labels if text.startswith("Changed since")]
    with override():
        log["changed_settings"] = list(addon.blurring.settings_changed(bpy.context, addon.world_record.load_record(
            world())))
    screenshot("panel_changed.png")
    settings.blur_angle = math.radians(20.0)
    redraw()
    # Revert from its button: the sharp world, and no orphan image left in the file
    revert = yield from find_button("bpy.ops.world.cubefilt_revert(")
    yield from click(revert)
    yield 0.5
    log["reverted"] = world_state()

    # Lens Animated: the shot (one frame here) baked through the worker into an image sequence; the lens
    # opened up and focused near (35 mm f/1 at 1 m: 2.0 degrees), the scene's own gives less than a pixel
    lens = bpy.context.scene.camera.data.dof
    lens.focus_object, lens.focus_distance, lens.aperture_fstop = None, 1.0, 1.0
    settings.lens = "ANIMATED"
    redraw()
    yield 0.5
    blur = yield from find_button("bpy.ops.world.cubefilt_blur(")  # the panel's rows changed
    yield from click(blur)
    yield from until(lambda: (world_state()["record"] or {}).get("sequence") is not None and not running(), 60,
                     "the animated bake")
    log["animated"] = world_state()["record"]
    screenshot("panel_animated.png")
    # the same bake again from the button: an unchanged request, nothing computed or written
    sequence = bpy.data.images[log["animated"]["result"]]
    folder = os.path.dirname(bpy.path.abspath(sequence.filepath))
    stamps = {name: os.stat(os.path.join(folder, name)).st_mtime_ns for name in sorted(os.listdir(folder))}
    start = time.monotonic()
    yield from click(blur)
    yield from until(lambda: not running() and time.monotonic() - start > 0.3, 60, "the unchanged bake")
    log["animated_again_s"] = round(time.monotonic() - start, 2)
    log["animated_again_unchanged"] = stamps == {name: os.stat(os.path.join(folder, name)).st_mtime_ns
                                                 for name in sorted(os.listdir(folder))}
    log["animated_again"] = world_state()["record"]
    settings.lens = "STATIC"
    redraw()
    yield 0.5
    blur = yield from find_button("bpy.ops.world.cubefilt_blur(")

    # no camera (a world asset file): scope Background blurs the whole sky, with a note
    settings.scope = "BACKGROUND"
    redraw()
    settings.blur_angle = math.radians(6.0)
    redraw()
    bpy.data.objects.remove(bpy.context.scene.camera)
    redraw()
    yield 0.5
    blur = yield from find_button("bpy.ops.world.cubefilt_blur(")  # a note row above it moved it down
    yield from click(blur)
    yield from until(lambda: result_alpha() == 6.0 and not running(), 60, "the blur without a camera")
    yield 0.5
    log["no_camera"] = world_state()["record"]
    screenshot("panel_no_camera.png")

    # last, the artist's wait for the whole sky: from an idle UI (the viewport done redrawing after the last
    # change: Workbench draws 8 anti-aliasing samples, each 0.2-0.5 s under software GL), and without event
    # simulation after the press (with it, Blender's event loop never sleeps: a core busy, idle or not)
    settings.scope = "ALL"
    redraw()
    settings.blur_angle = math.radians(21.0)
    redraw()
    yield 0.5
    blur = yield from find_button("bpy.ops.world.cubefilt_blur(")
    yield from viewport_idle()
    meter = StallMeter("idle_stalls")
    yield 0.2
    meter.start()
    yield from click(blur)
    bpy.app.use_event_simulate = False  # no simulated event after this one (it can only be switched off)
    start = log.pop("pressed_at")
    yield from until(lambda: result_alpha() == 21.0 and not running(), 60, "the timed whole-sky blur")
    log["idle_wait_s"] = round(time.monotonic() - start, 2)
    log["idle_longest_stall_s"] = meter.stop()
    log["idle"] = world_state()["record"]


def finish(error) -> None:
    log["error"] = error
    with open(os.path.join(OUT, "ui.json"), "w") as handle:
        json.dump(log, handle)
    bpy.ops.wm.quit_blender()


def run():
    generator = steps()

    def step():
        try:
            return next(generator)
        except StopIteration:
            finish(None)
        except Exception as exc:  # reported in ui.json
            import traceback

            finish(f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
        return None

    bpy.app.timers.register(step, first_interval=0.5)


run()
