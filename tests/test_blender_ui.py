"""The add-on in Blender's real UI (Debian's Blender 3.4.1 in a virtual X display).

Runs `tests/blender_ui_session.py` under `xvfb-run blender --enable-event-simulate`
and checks what it saw: the modal operator shows a preview and then the final
image, Blender's undo and redo take the whole blur back and forth, and Esc
cancels a running blur leaving the world as it was. Marked ``ui`` (and
``blender``): skipped without Xvfb or the binary, a failure under `.ci/run`,
which installs both (tests/conftest.py).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import pytest
from conftest import blender_path

SESSION = os.path.join(os.path.dirname(os.path.abspath(__file__)), "blender_ui_session.py")

pytestmark = [pytest.mark.blender, pytest.mark.ui, pytest.mark.slow]


def test_modal_blur_preview_undo_redo_and_escape(tmp_path):
    xvfb = shutil.which("xvfb-run")
    blender = blender_path()
    out = tmp_path / "ui.json"
    proc = subprocess.run(
        [xvfb, "-a", "-s", "-screen 0 1280x800x24", blender, "--factory-startup", "--enable-event-simulate",
         "--python", SESSION, "--", str(out)],
        capture_output=True, text=True, timeout=400, env=dict(os.environ, HOME=str(tmp_path)),
    )
    assert out.exists(), f"the UI session wrote nothing; rc {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    log = json.loads(out.read_text())
    assert log["error"] is None, log
    events = [e[1] for e in log["events"]]
    # first blur: modal, a preview wired in before the final image
    assert events[0] == "invoke" and log["events"][0][2] == ["RUNNING_MODAL"]
    assert "preview" in events[: events.index("final")]
    sharp, blurred = log["sharp"], log["blurred"]
    assert blurred["record"]["scope"] == "BACKGROUND" and "cubefilt camera mix" in blurred["nodes"]
    assert "cubefilt preview" not in blurred["images"]
    # undo: exactly the sharp world; redo: the blur again, with its pixels
    assert log["undone"] == sharp
    assert log["redone"]["nodes"] == blurred["nodes"] and log["redone"]["links"] == blurred["links"]
    assert log["redone"]["record"] == blurred["record"]
    assert log["redone_pixels"][0] == [1024, 512] and log["redone_pixels"][1] > 0
    # second blur cancelled with Esc after its preview: the world as before it
    assert events.count("invoke") == 2 and events[events.index("invoke", 1) + 1] == "preview"
    cancelled = log["cancelled"]
    assert cancelled["nodes"] == blurred["nodes"] and cancelled["links"] == blurred["links"]
    assert cancelled["record"] == blurred["record"] and cancelled["env_image"] == blurred["env_image"]
    assert "cubefilt preview" not in cancelled["images"]
    assert log["later"] == cancelled, "the cancelled blur went on"
    # the default method, whole sky, on the equirect grid: the final image (figures for the closing note)
    default = log["default_record"]
    assert default["method"] == "exact" and default["grid"] == "equirect" and default["computed_fraction"] == 1.0
    print(f"\nUI: whole sky, alpha 20, auto: preview after {log.get('default_preview_s', 'none (final first)')} s, "
          f"final after {log['default_final_s']} s (blur {default['seconds']} s)")
