"""EEVEE and scope Background: the camera sees the blurred sky, the lighting stays sharp (tests/eevee_session.py).

Under the bpy module (Blender 5.0's EEVEE, software OpenGL here: ~20 s a render)
and under Blender 3.4.1 in Xvfb. The sphere's change with scope Background is
measured against its change with scope All (whose lighting is blurred): a
Background blur that leaked into the lighting would change the sphere as
much.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import blender_path

SESSION = Path(__file__).with_name("eevee_session.py")


def check(result: dict) -> None:
    print(f"\nEEVEE {result['version']}: sky {result['sky_background']:.3f} changed with scope Background; "
          f"the sphere {result['sphere_background']:.4f} (Background) against {result['sphere_all']:.4f} (All)")
    assert result["sphere_pixels"] > 200
    assert result["sky_background"] > 0.2  # the background is blurred
    assert result["sphere_all"] > 0.02  # blurred lighting shows on the sphere
    assert result["sphere_background"] < 0.25 * result["sphere_all"]  # with Background it stays (nearly) sharp


@pytest.mark.render
@pytest.mark.slow
def test_eevee_under_the_bpy_module(tmp_path):
    proc = subprocess.run([sys.executable, str(SESSION), str(tmp_path)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0 and (tmp_path / "RESULT.json").exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    check(json.loads((tmp_path / "RESULT.json").read_text()))


@pytest.mark.render
@pytest.mark.blender
@pytest.mark.ui
@pytest.mark.slow
def test_eevee_in_blender_34(tmp_path):
    proc = subprocess.run([shutil.which("xvfb-run"), "-a", "-s", "-screen 0 1280x800x24", blender_path(), "-b",
                           "--factory-startup", "--python-exit-code", "1", "--python", str(SESSION), "--",
                           str(tmp_path)], capture_output=True, text=True, timeout=600,
                          env=dict(os.environ, HOME=str(tmp_path)))
    assert proc.returncode == 0 and (tmp_path / "RESULT.json").exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    result = json.loads((tmp_path / "RESULT.json").read_text())
    assert result["version"][:2] == [3, 4]
    check(result)
