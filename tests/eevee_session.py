"""EEVEE renders of scope Background and All (run by tests/test_eevee.py, not by pytest).

    python tests/eevee_session.py OUT_DIR                   # the bpy module (EEVEE Next, Blender 5.0)
    xvfb-run blender -b --python tests/eevee_session.py -- OUT_DIR   # Blender 3.4's EEVEE

A sphere in front of the camera in the forest HDRI, 48 x 48 pixels: renders
with the sharp world, after Blur with scope Background (film opaque), and
after Blur with scope All (film transparent: its alpha marks the sphere).
Writes the renders and RESULT.json (the relative changes) into OUT_DIR.
"""

import json
import os
import sys

import bpy

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
import numpy as np  # noqa: E402

import addon  # noqa: E402

OUT = (sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])[0]


def render(scene, name: str, transparent: bool) -> np.ndarray:
    scene.render.film_transparent = transparent
    scene.render.filepath = os.path.join(OUT, name + ".exr")
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(scene.render.filepath)
    pixels = np.array(image.pixels[:], dtype=np.float64).reshape(image.size[1], image.size[0], 4)
    bpy.data.images.remove(image)
    return pixels


def main() -> None:
    os.makedirs(OUT, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    scene = bpy.context.scene
    world = scene.world = bpy.data.worlds.new("World")
    world.use_nodes = True
    tree = world.node_tree
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(os.path.join(REPO, "cubefilt_core", "data", "forest.exr"))
    tree.links.new(env.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, location=(0.0, 4.0, 0.0))
    material = bpy.data.materials.new("sphere")
    material.use_nodes = True
    bsdf = material.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Metallic"].default_value = 1.0  # a mirror-like ball: its reflection shows the lighting's sky
    bsdf.inputs["Roughness"].default_value = 0.05
    bpy.context.active_object.data.materials.append(material)
    camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(camera)
    scene.camera = camera
    camera.rotation_euler = (1.5708, 0.0, 0.0)  # looking along +Y, at the sphere
    camera.data.lens = 35.0
    scene.render.engine = "BLENDER_EEVEE"
    scene.render.resolution_x = scene.render.resolution_y = 48
    scene.render.image_settings.file_format = "OPEN_EXR"
    sharp = render(scene, "sharp", transparent=False)
    assert bpy.ops.world.cubefilt_blur(alpha=20.0, scope="BACKGROUND") == {"FINISHED"}
    background = render(scene, "background", transparent=False)
    assert bpy.ops.world.cubefilt_revert() == {"FINISHED"}
    assert bpy.ops.world.cubefilt_blur(alpha=20.0, scope="ALL") == {"FINISHED"}
    everything = render(scene, "all", transparent=True)
    sphere = everything[..., 3] > 0.999

    def change(a, b, where):
        return float(np.abs(a[where][:, :3] - b[where][:, :3]).sum() / np.abs(b[where][:, :3]).sum())

    result = {"version": list(bpy.app.version), "sphere_pixels": int(sphere.sum()),
              "sky_background": change(background, sharp, ~sphere),
              "sphere_background": change(background, sharp, sphere),
              "sphere_all": change(everything, sharp, sphere)}
    with open(os.path.join(OUT, "RESULT.json"), "w") as handle:
        json.dump(result, handle)


main()
