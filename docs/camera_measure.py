"""Measure the camera path against Cycles' own depth of field (docs/camera.md): run under the `bpy` module.

    .venv/bin/python docs/camera_measure.py --out out/camera [--samples 1024] [--case NAME ...]
    .venv/bin/python docs/camera_measure.py --grid     # the grid's spacing against a quadrature (no Blender)
    .venv/bin/python docs/camera_measure.py --interpolation  # Linear and Cubic reading (no Blender)
    .venv/bin/python docs/camera_measure.py --crop 120 80 [--frame 3840 2160] --case NAME ...  # a crop on the light
    .venv/bin/python docs/camera_measure.py --enlarge 4 --case NAME ...    # the source enlarged 4 x first
    .venv/bin/python docs/camera_measure.py --half     # the plate in 16-bit floats, as a bake stores it
    .venv/bin/python docs/camera_measure.py --speed    # the camera path's wall time, 1 K and 8K (no Blender)

For each case: one of Blender's studio HDRIs as the world, a camera (`cubefilt_core.camera.Camera`)
aimed near its brightest pixel; Cycles renders the sharp world with the camera's depth of field
(two seeds, `--samples` each, box pixel filter 1 px, no denoising), and the prefiltered worlds
without it: today's cap of the on-axis alpha (`blur_equirect`), and the camera path
(`blur_for_camera`) stored at the source's width and at twice it, and the equirect with a
`WindowPlate` that camera rays read through world nodes (`Stage.set_plate`), at the default
grid and a coarser one. Relative L1 over the frame and
over its outer 30 % (pixels farther than 70 % of the half-diagonal from the centre), against
each seed's render in turn (averaged); the noise is the two seeds' difference / sqrt(2), so a
perfect prefilter scores about the noise. Prints a Markdown table.

``--grid``: the camera path's error on the window grid against a quadrature over the aperture
(160 000 stratified points of Cycles' own samplers, each read bilinearly) at 60 random frame
pixels of the bundled forest, for several `radius_nodes`, with the time of each run.
``--interpolation``: at the same pixels, the source read as Linear and as Cubic (Cycles' B-spline)
by the engine and by the quadrature, each pair.
``--crop W H``: the frame at the bundled scene's 960 x 540 (``--frame``: another size), of which Cycles
renders only a W x H crop centred on the light (where a bokeh's edges are); the plate against the plate
no finer than an eighth of a texel and the plate without the million-node budget. ``--enlarge N``: the
source enlarged N times (bilinear) first, so that the frame cannot show its texels; the plate (each node
the mean of reads over its cell) against the plate read once a node.
``--half``: every case, the plate against the plate rounded to 16-bit floats (an animated bake's files).
``--speed``: the camera path end to end (a fresh request each call), 24 mm f/1.4 round on the 150 x 100
frame, on the bundled forest and on it enlarged 8 x (each pixel 8 x 8 times), with and without its
plate, beside the cap of the same alpha by Auto.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path

import numpy as np

import cubefilt_core as cf
from cubefilt_core.camera import Camera
from cubefilt_core.data import studio_hdri
from cubefilt_core.geometry import equirect_uv_to_directions
from cubefilt_core.imageio import read_image
from cubefilt_core.thin_lens import blur_for_camera
from cubefilt_core.tools.thin_lens_reference import thin_lens_background
from cubefilt_core.window_grid import RADIUS_NODES

FRAME = dict(resolution_x=150, resolution_y=100)

#: name: (studio HDRI, yaw and pitch of the camera from the HDRI's brightest pixel in degrees, Camera values)
CASES = {
    "24mm f/1.4 round, forest": ("forest", (12, -6), dict(lens_mm=24, fstop=1.4, focus_distance=0.3)),
    "24mm f/1.4 6 blades 20° ratio 1.6, forest": ("forest", (12, -6), dict(
        lens_mm=24, fstop=1.4, focus_distance=0.3, blades=6, blade_rotation_deg=20, ratio=1.6)),
    "24mm f/1.4 6 blades 20° ratio 1.6, night": ("night", (10, -5), dict(
        lens_mm=24, fstop=1.4, focus_distance=0.3, blades=6, blade_rotation_deg=20, ratio=1.6)),
    "18mm f/1.4 6 blades ratio 1.6, night": ("night", (10, -5), dict(
        lens_mm=18, fstop=1.4, focus_distance=0.3, blades=6, ratio=1.6)),
    "100mm f/2.8 round, the sun in the frame": ("forest", (2, 1), dict(lens_mm=100, fstop=2.8, focus_distance=0.6)),
    "100mm f/2 5 blades, night": ("night", (2, 1), dict(lens_mm=100, fstop=2, focus_distance=1.0, blades=5,
                                                         blade_rotation_deg=15)),
    "50mm f/1.4 8 blades 10°, forest": ("forest", (6, 3), dict(lens_mm=50, fstop=1.4, focus_distance=0.4, blades=8,
                                                               blade_rotation_deg=10)),
    "135mm f/2 3 blades 45°, night": ("night", (1, 0.5), dict(lens_mm=135, fstop=2, focus_distance=1.5, blades=3,
                                                              blade_rotation_deg=45)),
    "24mm f/1.4 round ratio 0.5, night": ("night", (10, -5), dict(lens_mm=24, fstop=1.4, focus_distance=0.3,
                                                                  ratio=0.5)),
    "24mm f/1.4 round ratio 2, forest": ("forest", (12, -6), dict(lens_mm=24, fstop=1.4, focus_distance=0.3,
                                                                  ratio=2.0)),
    "35mm f/2 5 blades, shift 0.1 / -0.05, vertical fit 100 × 150, forest": ("forest", (8, 4), dict(
        lens_mm=35, fstop=2, focus_distance=0.3, blades=5, shift_x=0.1, shift_y=-0.05, sensor_fit="VERTICAL",
        resolution_x=100, resolution_y=150)),
    "panoramic equirect f/1.4 round, forest": ("forest", (0, 0), dict(lens_mm=50, fstop=1.4, focus_distance=0.5,
                                                                      type="PANO", resolution_x=160,
                                                                      resolution_y=80)),
}


def _aim(img: np.ndarray, yaw: float, pitch: float) -> np.ndarray:
    """Camera rotation (3, 3): looking at the brightest pixel turned by yaw (about +Z) and pitch, level."""
    height, width = img.shape[:2]
    row, col = np.unravel_index(int(np.argmax(img @ np.array([0.2126, 0.7152, 0.0722]))), img.shape[:2])
    d = equirect_uv_to_directions(np.array([(col + 0.5) / width]), np.array([1.0 - (row + 0.5) / height]))[0]
    lon = math.atan2(d[1], d[0]) + math.radians(yaw)
    lat = math.asin(d[2]) + math.radians(pitch)
    forward = np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return np.stack([right, up, -forward], axis=1)


class Stage:
    """A Cycles scene: a world with one equirect image seen by one camera."""

    def __init__(self, bpy, camera: Camera, folder: Path) -> None:
        from mathutils import Matrix

        self.bpy, self.folder = bpy, folder
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = self.scene = bpy.context.scene
        scene.render.engine = "CYCLES"
        c = scene.cycles
        c.device, c.use_denoising, c.use_adaptive_sampling = "CPU", False, False
        c.pixel_filter_type, c.filter_width, c.max_bounces = "BOX", 1.0, 0
        scene.render.resolution_x, scene.render.resolution_y = camera.resolution_x, camera.resolution_y
        scene.render.resolution_percentage = 100
        scene.render.pixel_aspect_x, scene.render.pixel_aspect_y = camera.pixel_aspect_x, camera.pixel_aspect_y
        scene.view_settings.view_transform = "Standard"
        scene.render.image_settings.file_format = "OPEN_EXR"
        scene.render.image_settings.color_depth = "32"
        world = scene.world = bpy.data.worlds.new("measure")
        if world.node_tree is None:
            world.use_nodes = True
        world.cycles.sampling_method = "NONE"
        self.env = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
        world.node_tree.links.new(self.env.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
        data = self.data = bpy.data.cameras.new("measure")
        obj = bpy.data.objects.new("measure", data)
        scene.collection.objects.link(obj)
        scene.camera = obj
        data.lens = camera.lens_mm
        data.sensor_width, data.sensor_height = camera.sensor_width_mm, camera.sensor_height_mm
        data.sensor_fit, data.shift_x, data.shift_y = camera.sensor_fit, camera.shift_x, camera.shift_y
        if camera.type == "PANO":
            data.type = "PANO"
            data.panorama_type = "EQUIRECTANGULAR"
        dof = data.dof
        dof.focus_distance, dof.aperture_fstop = camera.focus_distance, camera.fstop
        dof.aperture_blades, dof.aperture_rotation = camera.blades, math.radians(camera.blade_rotation_deg)
        dof.aperture_ratio = camera.ratio
        matrix = Matrix.Identity(4)
        for i in range(3):
            for j in range(3):
                matrix[i][j] = float(camera.rotation[i, j])
        obj.matrix_world = matrix

    def set_world(self, img: np.ndarray) -> None:
        height, width = img.shape[:2]
        image = self.bpy.data.images.new("sky", width, height, alpha=True, float_buffer=True)
        image.colorspace_settings.name = "Linear Rec.709"
        rgba = np.ones((height, width, 4), np.float32)
        rgba[..., :3] = img
        image.pixels.foreach_set(rgba[::-1].ravel())
        old, self.env.image = self.env.image, image
        if old is not None:
            self.bpy.data.images.remove(old)

    def _image(self, name: str, img: np.ndarray):
        height, width = img.shape[:2]
        image = self.bpy.data.images.new(name, width, height, alpha=True, float_buffer=True)
        image.colorspace_settings.name = "Linear Rec.709"
        rgba = np.ones((height, width, 4), np.float32)
        rgba[..., :3] = img
        image.pixels.foreach_set(rgba[::-1].ravel())
        return image

    def set_plate(self, plate) -> None:
        """Camera rays read `plate` (a `WindowPlate`) where it covers them, the equirect elsewhere (world nodes)."""
        tree = self.scene.world.node_tree
        nodes, links = tree.nodes, tree.links
        coord = nodes.new("ShaderNodeTexCoord")

        def dot(axis):
            node = nodes.new("ShaderNodeVectorMath")
            node.operation = "DOT_PRODUCT"
            links.new(coord.outputs["Generated"], node.inputs[0])
            node.inputs[1].default_value = [float(a) for a in axis]
            return node.outputs["Value"]

        def math_node(operation, a, b=None, c=None):
            node = nodes.new("ShaderNodeMath")
            node.operation = operation
            for i, value in enumerate((a, b, c)):
                if value is None:
                    continue
                if isinstance(value, float):
                    node.inputs[i].default_value = value
                else:
                    links.new(value, node.inputs[i])
            return node.outputs[0]

        x, y, z = dot(plate.right), dot(plate.up), dot(plate.forward)
        x0, x1, y0, y1 = plate.bounds
        u = math_node("MULTIPLY_ADD", math_node("DIVIDE", x, z), 1.0 / (x1 - x0), -x0 / (x1 - x0))
        v = math_node("MULTIPLY_ADD", math_node("DIVIDE", y, z), 1.0 / (y1 - y0), -y0 / (y1 - y0))
        combine = nodes.new("ShaderNodeCombineXYZ")
        links.new(u, combine.inputs[0])
        links.new(v, combine.inputs[1])
        texture = nodes.new("ShaderNodeTexImage")
        texture.image = self._image("plate", plate.pixels)
        texture.interpolation, texture.extension = "Linear", "CLIP"
        links.new(combine.outputs[0], texture.inputs["Vector"])
        fac = math_node("MULTIPLY", texture.outputs["Alpha"], math_node("GREATER_THAN", z, 0.0))
        mix = nodes.new("ShaderNodeMix")
        mix.data_type = "RGBA"
        sockets = {s.identifier: s for s in mix.inputs}
        links.new(fac, sockets["Factor_Float"])
        links.new(self.env.outputs["Color"], sockets["A_Color"])
        links.new(texture.outputs["Color"], sockets["B_Color"])
        result = {s.identifier: s for s in mix.outputs}["Result_Color"]
        links.new(result, tree.nodes["Background"].inputs["Color"])
        self.plate_nodes = [coord, combine, texture, mix] + [n for n in nodes if n.bl_idname == "ShaderNodeMath"
                                                              or n.bl_idname == "ShaderNodeVectorMath"]

    def clear_plate(self) -> None:
        tree = self.scene.world.node_tree
        for node in getattr(self, "plate_nodes", []):
            tree.nodes.remove(node)
        self.plate_nodes = []
        tree.links.new(self.env.outputs["Color"], tree.nodes["Background"].inputs["Color"])

    def render(self, name: str, dof: bool, samples: int, seed: int = 0) -> np.ndarray:
        self.data.dof.use_dof = dof
        self.scene.cycles.samples, self.scene.cycles.seed = samples, seed
        path = self.folder / f"{name}.exr"
        self.scene.render.filepath = str(path)
        self.bpy.ops.render.render(write_still=True)
        return read_image(path)[0][..., :3].astype(np.float64)


def _weights(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel solid-angle weights of the frame, and the mask of its outer 30 % (a panorama: beyond 45°)."""
    if camera.type == "PANO":  # an equirect panorama: rows of cos(latitude), the "outer" part near the poles
        lat = (0.5 - (np.arange(camera.resolution_y) + 0.5) / camera.resolution_y) * np.pi
        weights = np.repeat(np.cos(lat)[:, None], camera.resolution_x, axis=1)
        return weights, np.abs(lat)[:, None].repeat(camera.resolution_x, axis=1) > np.pi / 4
    x0, x1, y0, y1 = camera.window()
    x = x0 + (np.arange(camera.resolution_x) + 0.5) / camera.resolution_x * (x1 - x0)
    y = y1 - (np.arange(camera.resolution_y) + 0.5) / camera.resolution_y * (y1 - y0)
    r2 = x[None, :] ** 2 + y[:, None] ** 2
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    radius = np.hypot(x[None, :] - cx, y[:, None] - cy) / math.hypot(0.5 * (x1 - x0), 0.5 * (y1 - y0))
    return (1.0 + r2) ** -1.5, radius > 0.7


def _l1(a: np.ndarray, b: np.ndarray, w: np.ndarray, mask: np.ndarray) -> float:
    w = (w * mask)[..., None]
    return float((w * np.abs(a - b)).sum() / (w * np.abs(b)).sum())


def _with_plate(img: np.ndarray, camera: Camera, radius_nodes: float = RADIUS_NODES, interpolation: str = "Linear"):
    out, info = blur_for_camera(img, camera, plate=True, radius_nodes=radius_nodes, return_info=True,
                                interpolation=interpolation)
    return out, info.plate


def _crop_around_light(stage: Stage, img: np.ndarray, camera: Camera, size: tuple[int, int]) -> tuple[int, int]:
    """Render only a `size` (w, h) crop of the frame centred on the source's brightest pixel; its top-left pixel."""
    right, up, forward = camera.axes
    row, col = np.unravel_index(int(np.argmax(img @ np.array([0.2126, 0.7152, 0.0722]))), img.shape[:2])
    d = equirect_uv_to_directions(np.array([(col + 0.5) / img.shape[1]]), np.array([1.0 - (row + 0.5) / img.shape[0]]))
    x, y = float(d[0] @ right / (d[0] @ forward)), float(d[0] @ up / (d[0] @ forward))
    x0, x1, y0, y1 = camera.window()
    width, height = camera.resolution_x, camera.resolution_y
    left = min(max(int((x - x0) / (x1 - x0) * width) - size[0] // 2, 0), width - size[0])
    top = min(max(int((y1 - y) / (y1 - y0) * height) - size[1] // 2, 0), height - size[1])
    render = stage.scene.render
    render.use_border = render.use_crop_to_border = True
    render.border_min_x, render.border_max_x = left / width, (left + size[0]) / width
    render.border_min_y, render.border_max_y = 1 - (top + size[1]) / height, 1 - top / height
    return left, top


def _with_module_value(name: str, value: float, make):
    """`make()` with `window_grid.<name>` set to `value` for the call."""
    import cubefilt_core.window_grid as window_grid

    saved = getattr(window_grid, name)
    setattr(window_grid, name, value)
    try:
        return make()
    finally:
        setattr(window_grid, name, saved)


def _in_half_floats(made):
    """A (world, plate) with the plate's values rounded to 16-bit floats, as an animated bake stores them (a
    panoramic camera: no plate)."""
    world, plate = made
    if plate is None:
        return world, None
    return world, dataclasses.replace(plate, pixels=plate.pixels.astype(np.float16).astype(np.float32))


def measure(name: str, samples: int, folder: Path, interpolation: str = "Linear", crop: tuple[int, int] | None = None,
            enlarge: int = 1, half: bool = False, frame: tuple[int, int] = (960, 540)) -> dict:
    """One case's row; with `interpolation` "Cubic" the world's node reads Cubic in every render, and
    the worlds are the plate computed reading Cubic against the one reading Linear. With `crop` the frame is
    `frame` (w, h) and only a crop of it around the light is rendered: the plate against the plate whose
    finest spacing is `WIDE_SPACING` and the plate without the million-node budget (`WIDE_NODES`). With
    `enlarge` the source is enlarged that many times (bilinear) first: the plate against the plate read once
    a node. With `half`: the plate against the plate in 16-bit floats."""
    import bpy

    from cubefilt_core._resampling import upsample_equirect
    from cubefilt_core.window_grid import WIDE_SPACING

    hdri, (yaw, pitch), values = CASES[name]
    img = read_image(studio_hdri(hdri))[0][..., :3].astype(np.float32)
    crop_frame = dict(resolution_x=frame[0], resolution_y=frame[1])
    camera = Camera(_aim(img, yaw, pitch), **{**FRAME, **values, **(crop_frame if crop else {})})
    if enlarge > 1:
        img = upsample_equirect(img, enlarge * img.shape[1], enlarge * img.shape[0])
    stage = Stage(bpy, camera, folder)
    stage.env.interpolation = interpolation
    weights, outer = _weights(camera)
    if crop:
        left, top = _crop_around_light(stage, img, camera, crop)
        weights, outer = weights[top:top + crop[1], left:left + crop[0]], np.ones(crop[::-1], bool)
    whole = np.ones_like(outer)
    stage.set_world(img)
    start = time.perf_counter()
    seeds = [stage.render(f"dof{seed}", True, samples, seed) for seed in (0, 1)]
    render_seconds = time.perf_counter() - start
    row = {"case": name, "alpha": camera.alpha_deg, "render_s": render_seconds}
    for part, mask in (("whole", whole), ("outer", outer)):
        row[f"noise_{part}"] = _l1(seeds[0], seeds[1], weights, mask) / math.sqrt(2.0)
    if interpolation == "Cubic":
        worlds = {
            "plate read as Cubic": lambda: _with_plate(img, camera, interpolation="Cubic"),
            "plate read as Linear": lambda: _with_plate(img, camera),
        }
    elif crop:
        worlds = {
            "plate": lambda: _with_plate(img, camera),
            "plate, finest 1/8": lambda: _with_module_value("FINEST_SPACING", WIDE_SPACING,
                                                            lambda: _with_plate(img, camera)),
            "plate, no node budget": lambda: _with_module_value("WIDE_NODES", math.inf,
                                                                lambda: _with_plate(img, camera)),
        }
    elif half:
        worlds = {
            "plate": lambda: _with_plate(img, camera),
            "plate in half floats": lambda: _in_half_floats(_with_plate(img, camera)),
        }
    elif enlarge > 1:
        worlds = {
            "plate": lambda: _with_plate(img, camera),
            "plate, one read a node": lambda: _with_module_value("READ_SPACING", math.inf,
                                                                 lambda: _with_plate(img, camera)),
        }
    else:
        worlds = {
            "cap": lambda: (cf.blur_equirect(img, camera.alpha_deg), None),
            "camera": lambda: (blur_for_camera(img, camera), None),
            "camera 2x": lambda: (blur_for_camera(img, camera, width=2 * img.shape[1]), None),
            "plate 40": lambda: _with_plate(img, camera, radius_nodes=40.0),
            "plate": lambda: _with_plate(img, camera),
        }
    for label, make in worlds.items():
        start = time.perf_counter()
        world, plate = make()
        row[f"{label}_s"] = time.perf_counter() - start
        stage.set_world(world.astype(np.float32))
        if plate is not None:
            stage.set_plate(plate)
        sharp = stage.render(f"prefiltered_{label}", False, max(64, samples // 8))
        stage.clear_plate()
        row[f"{label}_pixels"] = None if plate is None else plate.pixels.shape[:2]
        for part, mask in (("whole", whole), ("outer", outer)):
            row[f"{label}_{part}"] = float(np.mean([_l1(sharp, s, weights, mask) for s in seeds]))
    return row


#: The cameras of ``--grid`` and ``--interpolation`` (FRAME, aimed near the forest's sun).
GRID_CAMERAS = {
    "24 mm f/1.4 round": dict(lens_mm=24, fstop=1.4, focus_distance=0.3),
    "24 mm f/1.4 6 blades ratio 1.6": dict(lens_mm=24, fstop=1.4, focus_distance=0.3, blades=6, ratio=1.6),
    "18 mm f/2 5 blades ratio 0.5": dict(lens_mm=18, fstop=2, focus_distance=0.4, blades=5, ratio=0.5),
    "100 mm f/2 3 blades": dict(lens_mm=100, fstop=2, focus_distance=1.0, blades=3),
}


def _frame_points(img: np.ndarray, camera: Camera, count: int = 60) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`count` random equirect pixels whose centres the frame holds: rows, cols, window points (count, 2)."""
    height, width = img.shape[:2]
    dirs = cf.equirect_directions(width, height)
    right, up, forward = camera.axes
    z = dirs @ forward
    x = np.where(z > 0, dirs @ right / np.where(z > 0, z, 1), np.inf)
    y = np.where(z > 0, dirs @ up / np.where(z > 0, z, 1), np.inf)
    x0, x1, y0, y1 = camera.window()
    rows, cols = np.nonzero((x > x0) & (x < x1) & (y > y0) & (y < y1))
    pick = np.random.default_rng(0).choice(len(rows), count, replace=False)
    rows, cols = rows[pick], cols[pick]
    return rows, cols, np.stack([x[rows, cols], y[rows, cols]], axis=1)


def _forest() -> np.ndarray:
    from cubefilt_core.data import EXAMPLE_HDRI

    return read_image(EXAMPLE_HDRI)[0][..., :3].astype(np.float32)


def grid_table() -> None:
    img = _forest()
    nodes = (5.0, 10.0, 20.0, 40.0)
    print("| camera | " + " | ".join(f"radius_nodes {n:g}" for n in nodes) + " |")
    print("|---|" + "---|" * len(nodes))
    for name, values in GRID_CAMERAS.items():
        camera = Camera(_aim(img, 12, -6), **FRAME, **values)
        rows, cols, points = _frame_points(img, camera)
        reference = thin_lens_background(img, camera, points)
        cells = []
        for n in nodes:
            start = time.perf_counter()
            out = blur_for_camera(img, camera, radius_nodes=n, outside="source")
            seconds = time.perf_counter() - start
            error = np.abs(out[rows, cols] - reference).sum() / np.abs(reference).sum()
            cells.append(f"{100 * error:.3f} % ({seconds:.2f} s)")
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


def interpolation_table() -> None:
    """The engine read as Linear and as Cubic, each against the quadrature read either way."""
    img = _forest()
    pairs = [(engine, reference) for engine in ("Linear", "Cubic") for reference in ("Linear", "Cubic")]
    print("| camera | " + " | ".join(f"engine {e}, quadrature {r}" for e, r in pairs) + " |")
    print("|---|" + "---|" * len(pairs))
    for name, values in GRID_CAMERAS.items():
        camera = Camera(_aim(img, 12, -6), **FRAME, **values)
        rows, cols, points = _frame_points(img, camera)
        references = {r: thin_lens_background(img, camera, points, interpolation=r) for r in ("Linear", "Cubic")}
        outs = {e: blur_for_camera(img, camera, interpolation=e, outside="source")[rows, cols] for e in references}
        cells = [f"{100 * np.abs(outs[e] - references[r]).sum() / np.abs(references[r]).sum():.3f} %"
                 for e, r in pairs]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


def speed_table(runs: int = 3) -> None:
    """Wall times of `blur_for_camera` (no grid kept between calls) and of the cap by Auto."""
    import cubefilt_core.window_grid as window_grid

    small = _forest()
    camera = Camera(_aim(small, 12, -6), **FRAME, lens_mm=24, fstop=1.4, focus_distance=0.3)
    print("| source | camera path | with its plate | cap by Auto |\n|---|---|---|---|")
    for img in (small, np.repeat(np.repeat(small, 8, axis=0), 8, axis=1)):
        cells = []
        for make in (lambda: blur_for_camera(img, camera), lambda: blur_for_camera(img, camera, plate=True),
                     lambda: cf.blur_equirect(img, camera.alpha_deg)):
            seconds = []
            for _ in range(runs):
                window_grid._LAST_GRID.clear()
                start = time.perf_counter()
                make()
                seconds.append(time.perf_counter() - start)
            cells.append(f"{min(seconds):.2f}–{max(seconds):.2f} s")
        print(f"| {img.shape[1]} × {img.shape[0]} | " + " | ".join(cells) + " |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/camera")
    parser.add_argument("--samples", type=int, default=1024)
    parser.add_argument("--case", action="append", choices=list(CASES), help="default: every case")
    parser.add_argument("--grid", action="store_true", help="the grid's spacing against a quadrature instead")
    parser.add_argument("--interpolation", action="store_true",
                        help="Linear and Cubic reading against a quadrature reading either way instead")
    parser.add_argument("--cubic", action="store_true",
                        help="the world's node reads Cubic: the plates read as Cubic and as Linear against Cycles")
    parser.add_argument("--crop", type=int, nargs=2, metavar=("W", "H"),
                        help="a 960 x 540 frame, rendered only in a W x H crop around the light")
    parser.add_argument("--frame", type=int, nargs=2, default=(960, 540), metavar=("W", "H"),
                        help="with --crop: the whole frame's size (default the bundled scene's 960 x 540)")
    parser.add_argument("--enlarge", type=int, default=1, help="the source enlarged this many times first")
    parser.add_argument("--half", action="store_true",
                        help="the plate against the plate in 16-bit floats (an animated bake's), every case")
    parser.add_argument("--speed", action="store_true", help="the camera path's wall time instead (no Blender)")
    args = parser.parse_args()
    if args.grid or args.interpolation or args.speed:
        (grid_table if args.grid else interpolation_table if args.interpolation else speed_table)()
        return
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    if args.cubic or args.crop or args.enlarge > 1 or args.half:
        labels = (("plate read as Cubic", "plate read as Linear") if args.cubic else
                  ("plate", "plate, finest 1/8", "plate, no node budget") if args.crop else
                  ("plate", "plate in half floats") if args.half else ("plate", "plate, one read a node"))
        print(f"| case | noise whole / outer | {' | '.join(labels)} |\n|---|---|" + "---|" * len(labels))
        for name in args.case or list(CASES)[:None if args.half else 6]:
            r = measure(name, args.samples, folder, "Cubic" if args.cubic else "Linear",
                        tuple(args.crop) if args.crop else None, args.enlarge, args.half, tuple(args.frame))
            cells = [f"{100 * r[f'{k}_whole']:.2f} % / {100 * r[f'{k}_outer']:.2f} %" for k in ("noise",) + labels]
            print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
            times = ", ".join(f"{k} {r[f'{k}_s']:.2f} s, {r[f'{k}_pixels']} px" for k in labels)
            print(f"<!-- {name}: {times} -->", flush=True)
        return
    labels = ("cap", "camera", "camera 2x", "plate 40", "plate")
    print("| case | alpha ° | noise whole / outer | cap | camera path | stored 2× | plate, radius_nodes 40 | plate |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.case or list(CASES):
        r = measure(name, args.samples, folder)
        cells = [f"{100 * r[f'{k}_whole']:.2f} % / {100 * r[f'{k}_outer']:.2f} %" for k in labels]
        print(f"| {name} | {r['alpha']:.3g} | {100 * r['noise_whole']:.2f} % / {100 * r['noise_outer']:.2f} % | "
              + " | ".join(cells) + " |", flush=True)
        times = ", ".join(f"{k} {r[f'{k}_s']:.2f} s" for k in labels)
        print(f"<!-- {name}: DOF renders {r['render_s']:.0f} s; {times}; plates {r['plate 40_pixels']} and "
              f"{r['plate_pixels']} px -->", flush=True)


if __name__ == "__main__":
    main()
