"""Build the example scene: Suzanne in focus on a small disk, in front of the bundled forest HDRI.

Run with Blender (3.4 or later) or with the `bpy` module::

    blender -b --factory-startup --python blend_examples/build_scenes.py -- --out out/scenes
    .venv/bin/python blend_examples/build_scenes.py --out out/scenes

Writes ``DIR/suzanne_forest.blend`` and ``DIR/focus_pull.blend`` (the same
scene as a 24-frame shot with a focus pull; default DIR: ``out/scenes``, relative to
the current directory): Cycles, a 35 mm camera at eye level looking at the
object with the trees behind it, and a world made of an Environment Texture
with ``cubefilt_core/data/forest.exr`` **packed** into the .blend, so the file
works wherever it is copied. The camera's own depth of field is off: the
background blur is what `bpy.ops.world.cubefilt_blur` (or
``blend_examples/batch_blur.py``) adds.

Exit status 0 on success, 1 with a one-line message on failure.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

# isort: off
import bpy  # first: under the bpy module, bmesh and mathutils exist only once bpy is imported
import bmesh
from mathutils import Vector
# isort: on

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HDRI = os.path.join(REPO, "cubefilt_core", "data", "forest.exr")
PROG = "build_scenes"


def script_argv() -> list[str]:
    """The script's own arguments: after ``--`` under the blender binary, argv[1:] under the bpy module."""
    if not bpy.app.binary_path:  # the bpy module: argv is this script's
        return sys.argv[1:]
    return sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []


def _material(name: str, color: tuple[float, float, float], roughness: float):
    material = bpy.data.materials.new(name)
    if material.node_tree is None:  # Blender < 5.0 (use_nodes is deprecated in 5.0, where it is always on)
        material.use_nodes = True
    bsdf = next(n for n in material.node_tree.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled")
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    material.diffuse_color = (*color, 1.0)
    return material


def _mesh_object(name: str, build, material, smooth: bool):
    """A new object whose mesh `build(bm)` fills (bmesh: no operator context needed)."""
    mesh = bpy.data.meshes.new(name)
    bm = bmesh.new()
    try:
        build(bm)
        bm.to_mesh(mesh)
    finally:
        bm.free()
    mesh.polygons.foreach_set("use_smooth", [smooth] * len(mesh.polygons))
    mesh.materials.append(material)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _look_at(obj, target: Vector) -> None:
    obj.rotation_euler = (target - obj.location).to_track_quat("-Z", "Y").to_euler()


def build_world(scene, hdri: str):
    """World = Environment Texture (the HDRI, packed) -> Background -> World Output."""
    world = bpy.data.worlds.new("forest")
    if world.node_tree is None:  # Blender < 5.0
        world.use_nodes = True
    tree = world.node_tree
    background = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeBackground")
    output = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputWorld")
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.location = (background.location.x - 300, background.location.y)
    image = bpy.data.images.load(hdri, check_existing=False)
    image.pack()
    env.image = image
    tree.links.new(env.outputs["Color"], background.inputs["Color"])
    if not output.inputs["Surface"].is_linked:
        tree.links.new(background.outputs["Background"], output.inputs["Surface"])
    scene.world = world
    return world


def build_suzanne_forest(hdri: str = HDRI):
    """The scene in the current (emptied) file; returns it."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.name = "suzanne_forest"
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 128
    scene.render.resolution_x, scene.render.resolution_y = 960, 540
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.frame_start = scene.frame_end = scene.frame_current = 1

    build_world(scene, hdri)

    ground = _mesh_object(
        "ground", lambda bm: bmesh.ops.create_circle(bm, cap_ends=True, radius=1.8, segments=64),
        _material("ground", (0.12, 0.11, 0.10), 0.8), smooth=False,
    )
    ground.location = (0.0, 0.0, 0.0)

    suzanne = _mesh_object(
        "Suzanne", lambda bm: bmesh.ops.create_monkey(bm), _material("clay", (0.8, 0.35, 0.12), 0.5), smooth=True,
    )
    suzanne.rotation_euler = (math.radians(12.0), 0.0, math.radians(-80.0))  # faces the camera, turned a little
    suzanne.scale = (0.7, 0.7, 0.7)
    bpy.context.view_layer.update()
    lowest = min((suzanne.matrix_world @ v.co).z for v in suzanne.data.vertices)
    suzanne.location = (0.0, 0.0, -lowest)  # resting on the disk
    subsurf = suzanne.modifiers.new("subdivision", "SUBSURF")
    subsurf.levels = subsurf.render_levels = 2

    camera_data = bpy.data.cameras.new("camera")
    camera_data.lens = 35.0
    camera_data.dof.use_dof = False  # the background blur comes from cubefilt
    camera_data.dof.focus_object = suzanne  # in focus (if the renderer's DOF is switched on)
    camera = bpy.data.objects.new("camera", camera_data)
    scene.collection.objects.link(camera)
    camera.location = (-6.0, 1.0, 0.95)  # looks towards +X: the trees, the sun just off the right edge
    _look_at(camera, Vector((0.0, 0.0, 0.7)))
    scene.camera = camera
    return scene


def build_focus_pull(hdri: str = HDRI):
    """The Suzanne scene as a 24-frame shot with a focus pull: the background's blur changes on every frame.

    A 50 mm f/1.4 lens pulls focus from Suzanne (6.1 m: the sky blurred by
    0.17 degrees, under a pixel) at frame 1 to 0.5 m (4.1 degrees) at frame 24.
    The camera's own depth of field is off: ``batch_blur.py --animated`` bakes
    each frame's background blur.
    """
    scene = build_suzanne_forest(hdri)
    scene.name = "focus_pull"
    scene.frame_start, scene.frame_end = 1, 24
    camera = scene.camera.data
    camera.lens = 50.0
    camera.dof.aperture_fstop = 1.4
    camera.dof.focus_object = None
    for frame, distance in ((1, 6.1), (24, 0.5)):
        camera.dof.focus_distance = distance
        camera.dof.keyframe_insert("focus_distance", frame=frame)
    scene.frame_set(1)
    return scene


SCENES = {"suzanne_forest": build_suzanne_forest, "focus_pull": build_focus_pull}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not usage + message
        raise SystemExit(_fail(f"{message} (see --help)", code=2))


def _fail(message: str, code: int = 1) -> int:
    sys.stdout.flush()
    print(f"{PROG}: error: {' '.join(str(message).split())}", file=sys.stderr, flush=True)
    return code


def main(argv: list[str] | None = None) -> int:
    parser = _Parser(prog=PROG, description="Build the cubefilt example scene(s) as .blend files.")
    parser.add_argument("--out", default=os.path.join("out", "scenes"),
                        help="folder for the .blend files (created; default: out/scenes)")
    args = parser.parse_args(script_argv() if argv is None else argv)
    if not os.path.isfile(HDRI):
        return _fail(f"the bundled HDRI is missing: {HDRI}")
    out = os.path.abspath(args.out)
    try:
        os.makedirs(out, exist_ok=True)
        for name, build in SCENES.items():
            build()
            path = os.path.join(out, name + ".blend")
            bpy.ops.wm.save_as_mainfile(filepath=path, check_existing=False)
            print(f"{PROG}: wrote {path} (Blender {bpy.app.version_string})", flush=True)
    except (OSError, RuntimeError) as exc:
        return _fail(exc)
    return 0


if __name__ == "__main__":
    code = main()
    if code or not bpy.app.binary_path:  # under blender, exit only on failure (the rest of its command line runs)
        sys.stdout.flush()
        sys.exit(code)
