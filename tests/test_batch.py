"""blend_examples/: build_scenes.py and batch_blur.py, under the bpy module and under the blender binary (3.4+).

The blender binary is Debian's (`/usr/bin/blender`, or $CUBEFILT_BLENDER); the
cases that run it are marked ``blender`` and skip without it (fail under
.ci/run, which installs it: tests/conftest.py).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.addon  # the add-on under the bpy module: make test-matrix runs it under every bpy

REPO = Path(__file__).resolve().parents[1]
BUILD = REPO / "blend_examples" / "build_scenes.py"
BATCH = REPO / "blend_examples" / "batch_blur.py"
#: The runners: the bpy module (always installed), and the blender binary (marked: it may be missing).
RUNNERS = ["bpy", pytest.param("blender", marks=pytest.mark.blender)]
SCENE = "suzanne_forest.blend"
ALPHA = "20"

#: Prints one line "INSPECT {json}" describing the open (blender) or given (bpy module) .blend.
INSPECT = r'''
import json, sys
import bpy
if not bpy.app.binary_path:
    bpy.ops.wm.open_mainfile(filepath=sys.argv[1], load_ui=False)
scene = bpy.context.scene
world = scene.world
tree = world.node_tree if world is not None else None
images = {}
for im in bpy.data.images:
    path = bpy.path.abspath(im.filepath) if im.filepath else ""
    try:
        im.pixels[0]
    except (IndexError, RuntimeError):
        pass
    images[im.name] = {"packed": im.packed_file is not None, "filepath": im.filepath, "abspath": path,
                       "fake_user": im.use_fake_user, "size": list(im.size), "has_data": im.has_data}
print("INSPECT " + json.dumps({
    "version": list(bpy.app.version),
    "engine": scene.render.engine,
    "camera": scene.camera.name if scene.camera else None,
    "objects": sorted(o.name for o in scene.objects),
    "images": images,
    "nodes": {n.name: [n.bl_idname, n.image.name if getattr(n, "image", None) else None] for n in tree.nodes},
    "links": sorted([l.from_node.name, l.from_socket.identifier, l.to_node.name, l.to_socket.identifier]
                    for l in tree.links),
    "record": json.loads(world["cubefilt_record"]) if "cubefilt_record" in world else None,
}))
'''


def blender_binary() -> str:
    from conftest import blender_path

    return blender_path()


def _env(tmp: Path) -> dict:
    """The environment without Python overrides, with Blender's user folders in tmp (no user add-ons)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "BLENDER_"))}
    user = tmp / "blender_user"
    temp = tmp / "temp"  # Blender's session folder and the worker's job folders: what a run leaves, seen
    temp.mkdir(exist_ok=True)
    env.update(BLENDER_USER_RESOURCES=str(user), BLENDER_USER_CONFIG=str(user / "config"),
               BLENDER_USER_SCRIPTS=str(user / "scripts"), TMPDIR=str(temp))
    return env


def run(runner: str, script: Path, args: list[str], tmp: Path, blend: Path | None = None,
        blend_flag: bool = True) -> subprocess.CompletedProcess:
    """Run a script the way its README says: `python script --blend F ...` or `blender -b F --python script -- ...`."""
    if runner == "bpy":
        cmd = [sys.executable, str(script), *(["--blend", str(blend)] if blend and blend_flag else []), *args]
    else:
        cmd = [blender_binary(), "-b", "--factory-startup", *([str(blend)] if blend else []),
               "--python", str(script), "--", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp, env=_env(tmp))


def inspect(runner: str, blend: Path, tmp: Path) -> dict:
    script = tmp / "inspect_blend.py"
    script.write_text(INSPECT)
    if runner == "bpy":
        proc = run("bpy", script, [str(blend)], tmp)
    else:
        proc = run("blender", script, [], tmp, blend=blend)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("INSPECT ")]
    assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    return json.loads(lines[-1][len("INSPECT "):])


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _build(runner: str, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp(f"scenes_{runner}")
    proc = run(runner, BUILD, ["--out", str(out / "scenes")], out)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    path = out / "scenes" / SCENE
    assert path.is_file() and f"wrote {path}" in proc.stdout, proc.stdout
    return path


class _Scenes(dict):
    """The example scene built by each runner, on first use: scenes["bpy"], scenes["blender"]."""

    def __init__(self, tmp_path_factory) -> None:
        super().__init__()
        self.factory = tmp_path_factory

    def __missing__(self, runner: str) -> Path:
        self[runner] = _build(runner, self.factory)
        return self[runner]


@pytest.fixture(scope="module")
def scenes(tmp_path_factory) -> dict:
    return _Scenes(tmp_path_factory)


@pytest.mark.parametrize("runner", RUNNERS)
def test_build_scenes_scene(scenes, runner, tmp_path):
    info = inspect(runner, scenes[runner], tmp_path)
    assert info["engine"] == "CYCLES" and info["camera"] == "camera"
    assert {"Suzanne", "ground", "camera"} <= set(info["objects"])
    forest = info["images"]["forest.exr"]
    assert forest["packed"] and forest["size"] == [1024, 512] and forest["has_data"]
    assert ["Environment Texture", "Color", "Background", "Color"] in info["links"]
    assert info["nodes"]["Environment Texture"] == ["ShaderNodeTexEnvironment", "forest.exr"]
    assert info["record"] is None


def _check_blurred(info: dict, out_dir: Path) -> None:
    record = info["record"]
    assert record is not None and record["scope"] == "BACKGROUND" and record["alpha"] == float(ALPHA)
    assert record["original"] == "forest.exr" and record.get("computed_fraction", 1.0) < 1.0
    original, result = info["images"]["forest.exr"], info["images"][record["result"]]
    assert original["packed"] and original["fake_user"], original  # the original image is kept
    assert not result["packed"] and result["filepath"].startswith("//cubefilt/"), result
    exr = Path(result["abspath"])
    assert exr.parent == out_dir / "cubefilt" and exr.suffix == ".exr" and exr.is_file(), result
    assert result["has_data"] and result["size"] == [1024, 512], result
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(exr.stat().st_mode) == 0o666 & ~umask  # readable like any new file, not 0600
    blurred, light_path, mix = record["added"]
    assert info["nodes"][blurred] == ["ShaderNodeTexEnvironment", record["result"]]
    links = info["links"]
    assert [light_path, "Is Camera Ray", mix, "Factor_Float"] in links
    assert ["Environment Texture", "Color", mix, "A_Color"] in links
    assert [blurred, "Color", mix, "B_Color"] in links
    assert [mix, "Result_Color", "Background", "Color"] in links
    assert ["Environment Texture", "Color", "Background", "Color"] not in links


@pytest.mark.parametrize(("runner", "built_by"), [("bpy", "bpy"),
                                                  pytest.param("blender", "blender", marks=pytest.mark.blender),
                                                  pytest.param("bpy", "blender", marks=pytest.mark.blender)])
def test_batch_blur_writes_output(scenes, runner, built_by, tmp_path):
    scene = scenes[built_by]
    before = digest(scene)
    listing = sorted(os.listdir(scene.parent))
    out_dir = tmp_path / "out"
    output = out_dir / "blurred.blend"
    proc = run(runner, BATCH, ["--alpha", ALPHA, "--output", str(output)], tmp_path, blend=scene)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert f"batch_blur: wrote {output}" in proc.stdout
    assert "cubefilt: Blurred 20° in" in proc.stdout  # the operator's report
    assert digest(scene) == before and sorted(os.listdir(scene.parent)) == listing  # the input is untouched
    assert sorted(os.listdir(out_dir)) == ["blurred.blend", "cubefilt"]  # no temporary .blend left behind
    assert len(os.listdir(out_dir / "cubefilt")) == 1
    assert not list((tmp_path / "temp").glob("blender_*"))  # Blender's session folder removed, bpy module too
    _check_blurred(inspect(runner, output, tmp_path), out_dir)


def test_batch_blur_animated_bakes_the_frames(scenes, tmp_path):
    focus_pull = scenes["bpy"].parent / "focus_pull.blend"
    output = tmp_path / "out" / "shot.blend"
    proc = run("bpy", BATCH, ["--animated", "--frames", "20-23", "--output", str(output)], tmp_path,
               blend=focus_pull)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "blurred per frame, frames 20-23 (4 distinct blurs" in proc.stdout, proc.stdout[-2000:]
    record = inspect("bpy", output, tmp_path)["record"]
    assert record["sequence"] == [20, 23, 4] and record["scope"] == "BACKGROUND"
    (folder,) = (tmp_path / "out" / "cubefilt" / "forest").iterdir()
    # each frame's blurred sky, and the camera plate its camera rays read (its own lens over the frame)
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [f"forest_blur_{f:04d}.exr" for f in range(20, 24)] + [f"forest_blur_plate_{f:04d}.exr" for f in range(20, 24)])


FAILURES = {
    # case: (arguments, whether to pass the scene, expected exit status, text in the message)
    "missing_input": (["--blend", "{tmp}/missing.blend", "--alpha", ALPHA, "--output", "{out}"], False, 1,
                      "input .blend not found"),
    "negative_alpha": (["--alpha", "-5", "--output", "{out}"], True, 2, "--alpha must be in (0, 180]"),
    "zero_alpha": (["--alpha", "0", "--output", "{out}"], True, 2, "--alpha must be in (0, 180]"),
    "alpha_not_a_number": (["--alpha", "wide", "--output", "{out}"], True, 2, "not a number"),
    "output_is_input": (["--alpha", ALPHA, "--output", "{scene}"], True, 2, "--output is the input .blend"),
    "alpha_twice": (["--alpha", ALPHA, "--alpha-from-camera", "--output", "{out}"], True, 2, "exactly one of"),
    "no_alpha": (["--output", "{out}"], True, 2, "exactly one of"),
    "animated_and_alpha": (["--animated", "--alpha", ALPHA, "--output", "{out}"], True, 2, "exactly one of"),
    "frames_without_animated": (["--alpha", ALPHA, "--frames", "1-3", "--output", "{out}"], True, 2,
                                "--frames is for --animated"),
    "animated_packed": (["--animated", "--storage", "packed", "--output", "{out}"], True, 2,
                        "--storage packed cannot hold it"),
    "bad_frames": (["--animated", "--frames", "3-1", "--output", "{out}"], True, 1, "ends before it starts"),
    # the scene's 35 mm camera at f/2.8 focused on Suzanne, 6.09 m away, blurs the sky by 0.12 degrees
    "camera_alpha_below_a_pixel": (["--alpha-from-camera", "--output", "{out}"], True, 1,
                                   "The lens blurs the sky by 0.12°, less than one pixel of this 1024-px HDRI: "
                                   "nothing to blur."),
    "operator_cancelled": (["--alpha", ALPHA, "--resolution", "300", "--output", "{out}"], True, 1,
                           "resolution must be 0"),
}


@pytest.mark.parametrize("case", sorted(FAILURES))
@pytest.mark.parametrize("runner", RUNNERS)
def test_batch_blur_failure(scenes, runner, case, tmp_path):
    args, with_scene, code, text = FAILURES[case]
    # a copy of the scene, in a folder of its own: nothing may appear beside it or at the output
    scene_dir = tmp_path / "in"
    scene_dir.mkdir()
    scene = scene_dir / SCENE
    shutil.copy2(scenes[runner], scene)
    before = digest(scene)
    out = tmp_path / "out" / "blurred.blend"
    args = [a.format(tmp=tmp_path, out=out, scene=scene) for a in args]
    proc = run(runner, BATCH, args, tmp_path, blend=scene if with_scene else None)
    assert proc.returncode == code, proc.stdout[-3000:] + proc.stderr[-3000:]
    messages = [line for line in proc.stderr.splitlines() if "batch_blur" in line]
    assert len(messages) == 1 and messages[0].startswith("batch_blur: error: "), proc.stderr
    assert text in messages[0], messages[0]
    assert digest(scene) == before and os.listdir(scene_dir) == [SCENE]
    assert not (tmp_path / "out").exists(), sorted((tmp_path / "out").rglob("*"))  # not even the folder


WIDE_OPEN = r'''
import json, math, sys
import bpy
from mathutils import Vector
argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
source, target = argv
bpy.ops.wm.open_mainfile(filepath=source)
camera = bpy.context.scene.camera
camera.data.dof.aperture_fstop = 0.05  # a very wide aperture: the sky blurs by several degrees
camera.data.dof.aperture_blades = 6  # the frame gets the camera's own hexagonal bokeh
forward = camera.matrix_world.to_3x3().normalized() @ Vector((0.0, 0.0, -1.0))
depth = (camera.data.dof.focus_object.matrix_world.translation - camera.matrix_world.translation).dot(forward)
bpy.ops.wm.save_as_mainfile(filepath=target)
print("EXPECTED " + json.dumps(math.degrees(2 * math.atan(camera.data.lens * 1e-3 / (2 * 0.05 * depth)))))
'''


@pytest.mark.parametrize("runner", RUNNERS)
def test_batch_blur_alpha_from_camera(scenes, runner, tmp_path):
    script = tmp_path / "wide_open.py"
    script.write_text(WIDE_OPEN)
    scene = tmp_path / "wide.blend"
    proc = run(runner, script, [str(scenes[runner]), str(scene)], tmp_path)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("EXPECTED ")]
    assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    expected = json.loads(lines[-1][len("EXPECTED "):])  # thin lens, focus object's depth along the view axis
    assert 3.0 < expected < 12.0
    output = tmp_path / "out" / "blurred.blend"
    proc = run(runner, BATCH, ["--alpha-from-camera", "--output", str(output)], tmp_path, blend=scene)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert f"batch_blur: wrote {output}" in proc.stdout
    found = inspect(runner, output, tmp_path)
    record = found["record"]
    assert record["alpha"] == pytest.approx(expected, abs=1e-4)
    # the camera's own lens (a static camera, Scope Background): its plate is wired in for camera rays
    assert record["method"] == "camera" and "cubefilt camera plate" in found["nodes"]
    plate = found["nodes"]["cubefilt camera plate"][1]
    assert found["images"][plate]["packed"] or found["images"][plate]["filepath"]


NO_CAMERA = r'''
import sys
import bpy
argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
source, target = argv
bpy.ops.wm.open_mainfile(filepath=source)
bpy.data.objects.remove(bpy.context.scene.camera)  # a world asset file, an HDRI library: no camera
bpy.ops.wm.save_as_mainfile(filepath=target)
'''


@pytest.mark.parametrize("runner", RUNNERS)
def test_batch_blur_without_a_camera_blurs_the_whole_sky(scenes, runner, tmp_path):
    script = tmp_path / "no_camera.py"
    script.write_text(NO_CAMERA)
    scene = tmp_path / "no_camera.blend"
    proc = run(runner, script, [str(scenes[runner]), str(scene)], tmp_path)  # Blender 3.4 cannot read 5.0's files
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    output = tmp_path / "out" / "blurred.blend"
    proc = run(runner, BATCH, ["--alpha", ALPHA, "--output", str(output)], tmp_path, blend=scene)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    record = inspect(runner, output, tmp_path)["record"]
    assert record["scope"] == "BACKGROUND" and record["computed_fraction"] == 1.0 and record["region"] is None
    assert "the scene has no camera: the whole sky is blurred (what any camera would see)." in record["notes"]
