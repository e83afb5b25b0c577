"""A baked focus pull on a render farm: frames rendered by separate processes equal a local animation render.

Under the real blender binary (Debian's 3.4.1; marked ``blender``): the example
shot (`blend_examples/build_scenes.py`'s focus_pull) is baked headless by
``batch_blur.py --animated``, then each "farm node" copies the .blend and its
cubefilt folder and renders one frame with ``blender -b --factory-startup
shot.blend -f N`` (no add-on installed there), while one local process renders
the same frames with ``-a``. The same pixels (to Cycles' reproducibility across
processes, 1e-4 relative), and the frames differ (the sequences play: each
frame has its own blur and camera plate).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_batch import BATCH, BUILD, _env, blender_binary

from cubefilt_core.imageio import read_image

pytestmark = [pytest.mark.blender, pytest.mark.slow]

FRAMES = (20, 21)

SHRINK = ("import bpy; s = bpy.context.scene; s.render.resolution_x, s.render.resolution_y = 48, 27; "
          "s.cycles.samples = 8; s.cycles.device = 'CPU'; s.cycles.use_denoising = False; "
          "s.render.image_settings.file_format = 'OPEN_EXR'; "
          "bpy.ops.wm.save_mainfile()")


def _blender(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    proc = subprocess.run([blender_binary(), "-b", "--factory-startup", *args], capture_output=True, text=True,
                          timeout=600, cwd=cwd, env=_env(cwd))
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def test_farm_frames_equal_a_local_animation_render(tmp_path):
    _blender(["--python", str(BUILD), "--", "--out", str(tmp_path / "scenes")], tmp_path)
    shot = tmp_path / "shot" / "shot.blend"
    proc = _blender([str(tmp_path / "scenes" / "focus_pull.blend"), "--python", str(BATCH), "--", "--animated",
                     "--frames", "20-22", "--output", str(shot)], tmp_path)
    assert "blurred per frame, frames 20-22 (3 distinct blurs" in proc.stdout, proc.stdout[-2000:]
    # each frame's camera plate beside its sky: the farm nodes play both sequences
    plates = sorted(p.name for p in (shot.parent / "cubefilt").rglob("*_plate_*.exr"))
    assert plates == [f"forest_blur_plate_{f:04d}.exr" for f in (20, 21, 22)], plates
    _blender([str(shot), "--python-expr", SHRINK], tmp_path)

    for frame in FRAMES:  # each farm node: its own copy of the shot, one frame, no add-on
        node = tmp_path / f"node{frame}"
        shutil.copytree(shot.parent, node)
        _blender([str(node / "shot.blend"), "-o", "//render/f_####", "-f", str(frame)], node)
    _blender([str(shot), "-o", "//local/f_####", "-s", str(FRAMES[0]), "-e", str(FRAMES[-1]), "-a"], shot.parent)

    frames = {}
    for frame in FRAMES:
        farm = read_image(tmp_path / f"node{frame}" / "render" / f"f_{frame:04d}.exr")[0]
        local = read_image(shot.parent / "local" / f"f_{frame:04d}.exr")[0]
        # the same pixels to Cycles' own reproducibility: its threaded scene build is not bit-exact from one
        # process to the next (seen: 3 values of 5184 off by 5e-6 relative when the machine was loaded)
        np.testing.assert_allclose(farm, local, rtol=1e-4, atol=1e-6)
        frames[frame] = local
    # each frame shows its own blur: frame to frame, the pixels differ far more than that
    change = np.abs(frames[FRAMES[0]] - frames[FRAMES[1]]).max() / np.abs(frames[FRAMES[1]]).max()
    assert change > 1e-2, change
