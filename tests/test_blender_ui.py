"""The add-on in Blender's real UI (Debian's Blender 3.4.1 in a virtual X display), through its buttons.

Runs `tests/blender_ui_session.py` on the example scene under
`xvfb-run blender --enable-event-simulate` and checks what it saw: "nothing
to blur" before the click when the camera's lens gives 0.12°, a blur with its
panel during and after, a second click with no other event in between (the
button is enabled again when a blur ends), undo and redo, Esc while a blur
computes, the whole sky with the default method, and a scene without a
camera. Screenshots of the panel are taken on the way; with
``CUBEFILT_UPDATE_SCREENSHOTS=1`` they are copied into docs/. Marked ``ui``
(and ``blender``): skipped without Xvfb or the binary, a failure under
`.ci/run`, which installs both (tests/conftest.py).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import blender_path

from cubefilt_core.lens import coc_angle_deg

REPO = Path(__file__).resolve().parents[1]
SESSION = Path(__file__).with_name("blender_ui_session.py")
SCREENSHOTS = ("panel_before.png", "panel_nothing_to_blur.png", "panel_during.png", "panel_after_first.png",
               "panel_after.png", "viewport_after.png", "panel_setup_problem.png", "panel_changed.png",
               "panel_no_camera.png", "panel_animated.png")

pytestmark = [pytest.mark.blender, pytest.mark.ui, pytest.mark.slow]


def test_the_world_panel_through_its_buttons(tmp_path):
    blender = blender_path()
    env = dict(os.environ, HOME=str(tmp_path))
    build = subprocess.run([blender, "-b", "--factory-startup", "--python",
                            str(REPO / "blend_examples" / "build_scenes.py"), "--", "--out", str(tmp_path)],
                           capture_output=True, text=True, timeout=300, env=env)
    scene = tmp_path / "suzanne_forest.blend"
    assert build.returncode == 0 and scene.is_file(), build.stdout[-3000:] + build.stderr[-3000:]
    proc = subprocess.run(
        [shutil.which("xvfb-run"), "-a", "-s", "-screen 0 1920x1080x24", blender, "--factory-startup",
         "--window-geometry", "0", "0", "1920", "1080", "--enable-event-simulate", str(scene),
         "--python", str(SESSION), "--", str(tmp_path)],
        capture_output=True, text=True, timeout=600, env=env,
        cwd=tmp_path,  # not the repository: the worker process must find the core as an artist's Blender does
    )
    out = tmp_path / "ui.json"
    assert out.exists(), (
        f"the UI session wrote nothing; rc {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    )
    log = json.loads(out.read_text())
    assert log["error"] is None, log["error"]
    # no panel draw, handler or timer of the add-on raised (Blender prints those and goes on)
    assert "Traceback" not in proc.stderr + proc.stdout, (proc.stdout + proc.stderr)[-4000:]
    sharp = log["sharp"]
    # the camera's own lens gives 0.12 degrees: the button is disabled and a click changes nothing
    assert log["poll_from_camera"] is False
    assert log["after_click_from_camera"] == sharp
    # a blur; a click at once after it (the mouse still on the button) works; a new angle, a new blur
    events = {e[1]: e[2:] for e in log["events"]}
    assert events["final"] == [4.0] and log["second_click_ran"] == 1 and log["second_click_same"]
    assert events["second"] == [5.0]
    blurred = log["blurred"]
    assert blurred["record"]["scope"] == "BACKGROUND" and "cubefilt camera mix" in blurred["nodes"]
    assert "cubefilt preview" not in blurred["images"]
    # undo: the first blur again; redo: the second
    assert log["undone_alpha"] == 4.0 and log["redone"]
    # Esc while computing: the world as it was, and it stays so
    assert log["cancelled"] and log["later"]
    # Ctrl Z while computing: the blur is cancelled and the undo done, once (back to the first blur); nothing
    # arrives later and no image is left behind; the same for a script's undo, which no key map sees
    assert log["ctrl_z_running"] is False and log["ctrl_z_alpha"] == 4.0
    for how in ("ctrl_z", "script_undo"):
        now, later = log[f"{how}_now"], log[f"{how}_later"]
        assert later == now, how  # the cancelled worker's result never arrives
        # neither the cancelled 7 degree blur's preview nor its result is left in the file
        assert not [i for i in now["images"] if i.startswith("cubefilt preview") or " 7°" in i], now
    assert log["script_undo_running"] is False
    assert log["after_redos"] == 5.0
    # a setup problem (Bright Rim with a cube method): the button greyed before the click, a click does nothing
    assert log["poll_bright_rim_angular"] is False and log["click_bright_rim_angular"]
    # the default method on the whole sky, on the equirect grid
    whole = log["whole_sky"]
    assert whole["method"] == "exact" and whole["grid"] == "equirect" and whole["computed_fraction"] == 1.0
    # the time reported is the wait from the click to the final image (the timer polls every 0.1 s)
    assert abs(whole["seconds"] - log["whole_sky_s"]) < 0.5, (whole["seconds"], log["whole_sky_s"])
    # a changed angle after the blur is named; Revert by its button: the sharp world, no image left over
    assert log["changed_settings"] == ["Blur"]
    assert log["changed_label"] and log["changed_label"][-1] == "Changed since this blur: Blur. Blur again to see it."
    reverted = log["reverted"]
    assert reverted["record"] is None and reverted["images"] == sharp["images"] and reverted["nodes"] == sharp["nodes"]
    assert reverted["links"] == sharp["links"]
    # Lens Animated: the frame range baked into an image sequence, through the worker, from the real button
    animated = log["animated"]
    assert animated["sequence"] == [1, 1, 1] and animated["scope"] == "ALL", animated
    # the frame's own lens (35 mm, f/1, focused at 1 m), by the thin-lens formula of docs/lens.md
    assert abs(animated["alpha"] - coc_angle_deg(35.0, 1.0, 1.0)) < 1e-3, animated
    # clicked again, unchanged: the sequence is wired in again from its files, nothing recomputed or rewritten
    assert log["animated_again_unchanged"] and log["animated_again"]["seconds"] == 0.0, log["animated_again"]
    # no camera: the whole sky, with a note
    no_camera = log["no_camera"]
    assert no_camera["scope"] == "BACKGROUND" and no_camera["computed_fraction"] == 1.0
    assert any("the scene has no camera" in n for n in no_camera["notes"])
    # the timed whole-sky blur from an idle UI, event simulation off after the press: the same blur, exact
    idle = log["idle"]
    assert idle["alpha"] == 21.0 and idle["scope"] == "ALL" and idle["method"] == "exact", idle
    assert abs(idle["seconds"] - log["idle_wait_s"]) < 0.5, (idle["seconds"], log["idle_wait_s"])
    for name in SCREENSHOTS:
        assert (tmp_path / name).is_file(), name
    print(f"\nUI: the whole sky at alpha 21 from an idle UI, event simulation off after the press: final image "
          f"{log['idle_wait_s']} s after the click (reported {idle['seconds']} s), longest main-thread stall "
          f"{log['idle_longest_stall_s']} s (over 0.2 s at [s, length]: {log.get('idle_stalls')})")
    print(f"\nUI: whole sky, alpha 20, auto: preview {log['whole_sky_preview_s']} s, final image "
          f"{log['whole_sky_s']} s after the click, longest main-thread stall {log['whole_sky_longest_stall_s']} s "
          f"(stalls over 0.2 s at [s, length]: {log.get('stalls')}) "
          f"(blur {whole['seconds']} s); buttons found at {log['buttons']}")
    if os.environ.get("CUBEFILT_UPDATE_SCREENSHOTS", "") not in ("", "0"):
        for name in SCREENSHOTS:
            shutil.copy2(tmp_path / name, REPO / "docs" / name)
