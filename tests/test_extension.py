"""The Blender extension: `make extension` builds a valid zip that installs and works, with the core from its wheel.

The zip is built in a copy of the tree (the working tree's addon/wheels and
dist are left alone), installed with Blender's own operator into a user
repository under tmp_path (BLENDER_USER_* set before bpy is imported, in a
subprocess), enabled, and its operator run on a small world.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import tomllib

pytestmark = pytest.mark.addon  # the add-on under the bpy module: make test-matrix runs it under every bpy

REPO = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)  # the venv running the tests (make test: .venv)


def _version() -> str:
    with open(REPO / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["project"]["version"]


@pytest.fixture(scope="module")
def extension_zip(tmp_path_factory) -> Path:
    """`make extension` run in a copy of the tree; returns the zip."""
    tree = tmp_path_factory.mktemp("tree")
    for name in ("Makefile", "pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, tree / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "wheels")
    for name in ("cubefilt_core", "addon"):
        shutil.copytree(REPO / name, tree / name, ignore=ignore)
    # STAMP= : use this venv as it is (its install step would point the editable install at the copy)
    proc = subprocess.run(["make", "-C", str(tree), "extension", f"VENV={VENV}", "STAMP="],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Success" in proc.stdout, proc.stdout
    path = tree / "dist" / f"cubefilt-{_version()}.zip"
    assert path.is_file(), proc.stdout
    return path


def test_extension_versions_agree():
    version = _version()
    with open(REPO / "addon" / "blender_manifest.toml", "rb") as f:
        manifest = tomllib.load(f)
    assert manifest["version"] == version
    assert manifest["wheels"] == [f"./wheels/cubefilt_core-{version}-py3-none-any.whl"]
    text = (REPO / "addon" / "__init__.py").read_text()
    bl_version = re.search(r'"version":\s*\(([^)]*)\)', text).group(1)
    assert tuple(int(p) for p in bl_version.split(",")) == tuple(int(p) for p in version.split("."))


def test_extension_zip_contents(extension_zip):
    version = _version()
    with zipfile.ZipFile(extension_zip) as z:
        names = set(z.namelist())
        wheel = f"wheels/cubefilt_core-{version}-py3-none-any.whl"
        assert {"blender_manifest.toml", "__init__.py", "operators.py", wheel} <= names
        assert not any("__pycache__" in n or n.endswith(".pyc") for n in names), names
        with z.open(wheel) as w, zipfile.ZipFile(w) as inner:
            modules = set(inner.namelist())
    assert {"cubefilt_core/__init__.py", "cubefilt_core/filters/_exact.py", "cubefilt_core/data/forest.exr"} <= modules
    local = {p.relative_to(REPO).as_posix() for p in (REPO / "cubefilt_core").rglob("*.py")}
    assert local <= modules, f"wheel lacks {sorted(local - modules)}"
    assert not any(n.startswith(("tests/", "addon/")) for n in modules)


INSTALL_AND_RUN = r'''
import json, os, sys
import bpy  # BLENDER_USER_* are in the environment already
import numpy as np

zip_path, sky_path, blend_path = sys.argv[1:4]
result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
import cubefilt_core
scene = bpy.context.scene
world = bpy.data.worlds.new("sky")
if world.node_tree is None:
    world.use_nodes = True
tree = world.node_tree
env = tree.nodes.new("ShaderNodeTexEnvironment")
env.image = bpy.data.images.load(sky_path)
tree.links.new(env.outputs["Color"], next(n for n in tree.nodes if n.type == "BACKGROUND").inputs["Color"])
scene.world = world
camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
scene.collection.objects.link(camera)
scene.camera = camera
camera.rotation_euler = (1.4, 0.0, 0.3)
bpy.ops.wm.save_as_mainfile(filepath=blend_path)
blurred = bpy.ops.world.cubefilt_blur(alpha=20.0, scope="ALL")
record = json.loads(world["cubefilt_record"])
image = bpy.data.images[record["result"]]
packed_before_save = image.packed_file is not None
# the preference "Files beside the .blend": saving writes the result to //cubefilt/
bpy.context.preferences.addons["bl_ext.user_default.cubefilt"].preferences.storage = "EXTERNAL"
bpy.ops.wm.save_mainfile()
def rgb(im):
    buf = np.empty(im.size[0] * im.size[1] * im.channels, dtype=np.float32)
    im.pixels.foreach_get(buf)
    return buf.reshape(im.size[1], im.size[0], im.channels)[..., :3]
def roughness(a):
    return float(np.abs(np.diff(a, axis=1)).mean())
print("RESULT " + json.dumps({
    "install": sorted(result),
    "blur": sorted(blurred),
    "addons": sorted(bpy.context.preferences.addons.keys()),
    "operator_module": bpy.types.WORLD_OT_cubefilt_blur.__module__,
    "core_files": sorted({m.__file__ for n, m in sys.modules.items()
                          if n.startswith("cubefilt_core") and getattr(m, "__file__", None)}),
    "addon_imported": "addon" in sys.modules,
    "record": record,
    "packed_before_save": packed_before_save,
    "image_path": bpy.path.abspath(image.filepath),
    "image_size": list(image.size),
    "roughness": [roughness(rgb(bpy.data.images[record["original"]])), roughness(rgb(image))],
}))
sys.stdout.flush()
import shutil
if os.path.basename(os.path.normpath(bpy.app.tempdir)).startswith("blender_"):  # what the exit handlers remove
    shutil.rmtree(bpy.app.tempdir, ignore_errors=True)
os._exit(0)  # past the bpy module's exit handlers, which crash (4.2) or hang (4.5): see blend_examples/batch_blur.py
'''


@pytest.fixture(scope="module")
def installed(extension_zip, tmp_path_factory) -> dict:
    """The zip installed into a temporary user repository and its operator run (scope ALL) on a 256 x 128 sky."""
    from cubefilt_core.imageio import read_image, write_image

    tmp_path = tmp_path_factory.mktemp("installed")
    img, _ = read_image(str(REPO / "cubefilt_core" / "data" / "forest.exr"))
    small = img[..., :3].reshape(128, 4, 256, 4, 3).mean(axis=(1, 3)).astype(np.float32)
    sky = tmp_path / "sky.exr"
    write_image(str(sky), small)
    script = tmp_path / "install_and_run.py"
    script.write_text(INSTALL_AND_RUN)
    user = tmp_path / "user"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("BLENDER_", "PYTHON"))}
    env.update(BLENDER_USER_RESOURCES=str(user), BLENDER_USER_CONFIG=str(user / "config"),
               BLENDER_USER_SCRIPTS=str(user / "scripts"), BLENDER_USER_EXTENSIONS=str(user / "extensions"))
    proc = subprocess.run([sys.executable, str(script), str(extension_zip), str(sky), str(tmp_path / "scene.blend")],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path, env=env)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    return {"dir": tmp_path, "user": user, "env": env, "result": json.loads(lines[-1][len("RESULT "):])}


def test_extension_installs_and_blurs(installed):
    out, user, tmp_path = installed["result"], installed["user"], installed["dir"]
    assert out["install"] == ["FINISHED"] and out["blur"] == ["FINISHED"]
    assert "bl_ext.user_default.cubefilt" in out["addons"]
    assert out["operator_module"].startswith("bl_ext.user_default.cubefilt")
    # the core came from the extension's wheel, installed under the temporary user resources, not from the tree
    assert out["core_files"] and not out["addon_imported"]
    for path in out["core_files"]:
        assert Path(path).resolve().is_relative_to(user.resolve()), path
        assert not Path(path).resolve().is_relative_to(REPO), path
    record = out["record"]
    assert record["scope"] == "ALL" and record["original"] == "sky.exr" and record["alpha"] == 20.0
    assert record["width"] == 256 and record["method"] == "exact"
    exr = Path(out["image_path"])
    assert out["packed_before_save"] and exr.is_file() and exr.parent == tmp_path / "cubefilt"
    # it blurred: the blurred image is much smoother than the source (neighbour differences shrink)
    assert out["image_size"] == [256, 128]
    source, result = out["roughness"]
    assert result < 0.5 * source, out["roughness"]


def test_batch_blur_uses_installed_extension(installed):
    """batch_blur.py copied out of the repository enables the installed extension (bpy module: prefs not loaded)."""
    tmp_path = installed["dir"]
    alone = tmp_path / "alone"
    alone.mkdir()
    script = alone / "batch_blur.py"
    shutil.copy2(REPO / "blend_examples" / "batch_blur.py", script)
    output = tmp_path / "batch" / "out.blend"
    proc = subprocess.run(
        [sys.executable, str(script), "--blend", str(tmp_path / "scene.blend"), "--alpha", "20", "--scope", "ALL",
         "--output", str(output)],
        capture_output=True, text=True, timeout=300, cwd=alone, env=installed["env"],
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "with the installed cubefilt add-on (bl_ext.user_default.cubefilt)" in proc.stdout, proc.stdout
    assert output.is_file() and len(list((output.parent / "cubefilt").glob("*.exr"))) == 1


LEGACY_RUN = r'''
import json, sys
import addon_utils, bpy
zip_path, sky = sys.argv[sys.argv.index("--") + 1:]
result = {"install": sorted(bpy.ops.preferences.addon_install(filepath=zip_path))}
module = addon_utils.enable("cubefilt", default_set=True, handle_error=None)
import cubefilt_core
scene = bpy.context.scene
world = bpy.data.worlds.new("World")
scene.world = world
world.use_nodes = True
env = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
env.image = bpy.data.images.load(sky)
world.node_tree.links.new(env.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
result.update(
    enabled=module is not None and module.__file__,
    core=cubefilt_core.__file__,
    blur=sorted(bpy.ops.world.cubefilt_blur(alpha=20.0, scope="ALL")),
    record=json.loads(world["cubefilt_record"]),
    version=list(bpy.app.version),
)
print("RESULT " + json.dumps(result))
'''


@pytest.mark.blender
def test_legacy_zip_installs_and_blurs_in_blender_34(extension_zip, tmp_path):
    """Blender 3.4 (Debian's): the -legacy zip installs as an add-on; the core comes from its bundled wheel."""
    from conftest import blender_path

    blender = blender_path()
    legacy = extension_zip.with_name(extension_zip.stem + "-legacy.zip")
    assert legacy.is_file()
    from cubefilt_core.imageio import read_image, write_image

    img, _ = read_image(str(REPO / "cubefilt_core" / "data" / "forest.exr"))
    sky = tmp_path / "sky.exr"
    write_image(str(sky), img[..., :3].reshape(128, 4, 256, 4, 3).mean(axis=(1, 3)).astype(np.float32))
    script = tmp_path / "legacy_run.py"
    script.write_text(LEGACY_RUN)
    user = tmp_path / "user"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("BLENDER_", "PYTHON"))}
    env.update(BLENDER_USER_CONFIG=str(user / "config"), BLENDER_USER_SCRIPTS=str(user / "scripts"))
    proc = subprocess.run([blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(script),
                           "--", str(legacy), str(sky)], capture_output=True, text=True, timeout=300, env=env,
                          cwd=tmp_path)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = json.loads(lines[-1][len("RESULT "):])
    assert out["version"][:2] == [3, 4]
    assert out["install"] == ["FINISHED"] and out["blur"] == ["FINISHED"]
    assert Path(out["enabled"]).resolve().is_relative_to((user / "scripts" / "addons" / "cubefilt").resolve())
    assert ".whl" in out["core"] and Path(out["core"].split(".whl")[0]).is_relative_to(user), out["core"]
    assert out["record"]["scope"] == "ALL" and out["record"]["method"] == "exact"
