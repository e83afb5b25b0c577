"""The prefilter against a real renderer: Cycles' thin-lens depth of field (runs under `bpy`).

Cycles' perspective camera with depth of field is a thin lens: each camera ray
starts on the aperture disk and is aimed at the focus point. Its render of a
sharp HDRI background is the ground truth of what the prefilter should give:
the same camera without depth of field, looking at the world blurred by
alpha = `coc_angle_deg(lens, fstop, focus)`, must render the same image.

Setup: the bundled forest HDRI, camera aimed at its brightest pixel (the sun
in the trees), 50 mm f/1.4 focused at 0.25 m (alpha = 8.17 degrees, 23
equirect pixels), a 12 degree field of view on 64 x 64 pixels, round aperture
(blades 0), 8192 samples, no denoising, CPU, a box pixel filter of 0.01 px
(each pixel sees its centre direction). The blurred world is the default
path, `blur_equirect(img, alpha)` (on the equirect grid), with the filter
restricted (``where=``) to the cone the camera sees, to keep the test fast;
the test also renders the full-resolution equirect exact and the old cube
round trip (equirect -> cube at N = W / 4 -> exact -> equirect) at alpha.

Off axis, Cycles focuses on a plane, not along each chief ray, so its blur at
an angle phi off the axis is narrower by about cos^2(phi) radially: at the
bokeh's edge (phi = alpha / 2 = 4.1 degrees) 0.5 %, against the 10 % changes
of alpha the test must tell apart.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core.data import EXAMPLE_HDRI
from cubefilt_core.geometry import equirect_uv_to_directions
from cubefilt_core.imageio import read_image
from cubefilt_core.metrics import relative_l1

pytestmark = [pytest.mark.render, pytest.mark.slow, pytest.mark.addon]

LENS_MM, FSTOP, FOCUS_M = 50.0, 1.4, 0.25
RESOLUTION = 64
FOV_DEG = 12.0
DOF_SAMPLES = 8192
SHARP_SAMPLES = 4  # without depth of field a 0.01 px box filter converges at once


class CyclesStage:
    """A Cycles scene: a world with one equirect image, a camera aimed at `aim`."""

    def __init__(self, bpy, aim: np.ndarray, folder) -> None:
        from mathutils import Vector

        self.bpy = bpy
        self.folder = folder
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = self.scene = bpy.context.scene
        scene.render.engine = "CYCLES"
        cycles = scene.cycles
        cycles.device = "CPU"
        cycles.use_denoising = False
        cycles.use_adaptive_sampling = False
        cycles.pixel_filter_type = "BOX"
        cycles.filter_width = 0.01
        cycles.max_bounces = 0
        scene.render.resolution_x = scene.render.resolution_y = RESOLUTION
        scene.render.resolution_percentage = 100
        scene.view_settings.view_transform = "Standard"
        scene.render.image_settings.file_format = "OPEN_EXR"
        scene.render.image_settings.color_depth = "32"

        world = scene.world = bpy.data.worlds.new("cubefilt test")
        if world.node_tree is None:  # Blender < 5.0 (use_nodes is deprecated in 5.0, where it is always on)
            world.use_nodes = True
        world.cycles.sampling_method = "NONE"  # no importance map: camera rays only
        nodes = world.node_tree.nodes
        self.env = nodes.new("ShaderNodeTexEnvironment")
        world.node_tree.links.new(self.env.outputs["Color"], nodes["Background"].inputs["Color"])

        self.camera = bpy.data.cameras.new("cubefilt test")
        obj = bpy.data.objects.new("cubefilt test", self.camera)
        scene.collection.objects.link(obj)
        scene.camera = obj
        self.camera.lens = LENS_MM
        self.camera.sensor_fit = "HORIZONTAL"
        self.camera.sensor_width = 2.0 * LENS_MM * math.tan(math.radians(FOV_DEG / 2))
        self.camera.dof.focus_distance = FOCUS_M
        self.camera.dof.aperture_fstop = FSTOP
        self.camera.dof.aperture_blades = 0
        obj.rotation_mode = "QUATERNION"
        obj.rotation_quaternion = Vector(aim.tolist()).to_track_quat("-Z", "Y")

    def set_world(self, img: np.ndarray, interpolation: str = "Linear") -> None:
        """Use the (H, W, 3) scene-linear equirect `img` (row 0 at the top) as the world."""
        height, width = img.shape[:2]
        image = self.bpy.data.images.new("sky", width, height, alpha=True, float_buffer=True)
        image.colorspace_settings.name = "Linear Rec.709"
        rgba = np.ones((height, width, 4), np.float32)
        rgba[..., :3] = img
        image.pixels.foreach_set(rgba[::-1].ravel())  # Blender's rows run bottom first
        old, self.env.image = self.env.image, image
        self.env.interpolation = interpolation
        if old is not None:
            self.bpy.data.images.remove(old)

    def render(self, name: str, *, dof: bool, samples: int, seed: int = 0, unit_scale: float = 1.0) -> np.ndarray:
        """Render to an OpenEXR float file and read it back: (RES, RES, 3) float64."""
        self.camera.dof.use_dof = dof
        self.scene.cycles.samples = samples
        self.scene.cycles.seed = seed
        self.scene.unit_settings.scale_length = unit_scale
        path = self.folder / f"{name}.exr"
        self.scene.render.filepath = str(path)
        self.bpy.ops.render.render(write_still=True)
        return read_image(path)[0][..., :3].astype(np.float64)


def pixel_solid_angles() -> np.ndarray:
    """Relative solid angle of the pixels of the square perspective view, cos^3 of the off-axis angle."""
    half = math.tan(math.radians(FOV_DEG / 2))
    x = ((np.arange(RESOLUTION) + 0.5) / RESOLUTION * 2.0 - 1.0) * half
    return (1.0 + x[:, None] ** 2 + x[None, :] ** 2) ** -1.5


@pytest.fixture(scope="module")
def stage(tmp_path_factory):
    import bpy  # a test dependency (requirements.txt): never skipped

    img = read_image(EXAMPLE_HDRI)[0][..., :3].astype(np.float32)
    height, width = img.shape[:2]
    luminance = img @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    row, col = np.unravel_index(int(np.argmax(luminance)), luminance.shape)
    aim = equirect_uv_to_directions(np.array([(col + 0.5) / width]), np.array([1.0 - (row + 0.5) / height]))[0]
    stage = CyclesStage(bpy, aim, tmp_path_factory.mktemp("cycles"))
    stage.img, stage.aim = img, aim
    yield stage
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _camera_cone(aim: np.ndarray) -> tuple:
    """The cone the camera sees (its frame's diagonal) plus 2 degrees."""
    diagonal = math.degrees(math.atan(math.sqrt(2.0) * math.tan(math.radians(FOV_DEG / 2))))
    return aim, diagonal + 2.0


def prefiltered(img: np.ndarray, alpha: float, aim: np.ndarray, path: str = "default") -> np.ndarray:
    """The world blurred by alpha, computed only in the cone the camera sees.

    "default": `blur_equirect(img, alpha)` (method auto, on the equirect grid);
    "exact": method exact on the equirect grid, full resolution;
    "cube": the old cube round trip, equirect -> cube at N = W / 4 -> the cube
    engine's exact filter -> equirect.
    """
    height, width = img.shape[:2]
    cone = _camera_cone(aim)
    if path == "cube":
        faces = cf.equirect_to_cube(img, cf.default_face_size(width))
        return cf.cube_to_equirect(cf.blur_cube(faces, alpha, "exact", where=cone), width, height)
    return cf.blur_equirect(img, alpha, "auto" if path == "default" else "exact", where=cone)


def test_cycles_dof_matches_the_prefilter_at_coc_angle(stage):
    alpha = cf.coc_angle_deg(LENS_MM, FSTOP, FOCUS_M)
    assert alpha / (360.0 / stage.img.shape[1]) > 20  # many equirect pixels wide
    weights = pixel_solid_angles()

    stage.set_world(stage.img)
    dof = [stage.render(f"dof{seed}", dof=True, samples=DOF_SAMPLES, seed=seed) for seed in (0, 1)]
    noise_floor = relative_l1(dof[1], dof[0], weights)
    truth = (dof[0] + dof[1]) / 2.0  # its own noise is about noise_floor / 2

    def residual(scale: float, path: str) -> float:
        stage.set_world(prefiltered(stage.img, scale * alpha, stage.aim, path).astype(np.float32))
        sharp = stage.render(f"prefiltered_{path}_{scale:g}", dof=False, samples=SHARP_SAMPLES)
        return relative_l1(sharp, truth, weights)

    errors = {scale: residual(scale, "default") for scale in (0.9, 1.0, 1.1)}
    exact, cube = residual(1.0, "exact"), residual(1.0, "cube")
    print(
        f"\nalpha = {alpha:.4f} deg; relative L1 against Cycles DOF (mean of 2 seeds): "
        + ", ".join(f"{scale:g} alpha {error:.4f}" for scale, error in errors.items())
        + f"; at alpha: default path {errors[1.0]:.4f}, equirect exact {exact:.4f}, cube round trip {cube:.4f}"
        + f"; noise floor (seed 0 vs seed 1) {noise_floor:.4f}"
    )
    # the renders are good enough to tell 10 % of alpha apart
    assert noise_floor < 0.2 * min(errors[0.9], errors[1.1])
    # the prefilter at alpha agrees with the thin lens, to a few times the noise
    assert errors[1.0] < 4.0 * noise_floor
    # and measurably better than at 0.9 alpha or 1.1 alpha
    assert errors[1.0] < 0.25 * min(errors[0.9], errors[1.1])
    # the default path is as good as full-resolution exact, and both beat the cube round trip
    assert errors[1.0] <= 1.3 * exact and exact < cube and errors[1.0] < cube


def test_cycles_dof_ignores_unit_scale(stage):
    # camera_coc_angle_deg(model="cycles") rests on this: Cycles' aperture is
    # lens * 1e-3 / (2 fstop) scene units, whatever scene.unit_settings.scale_length is
    stage.set_world(stage.img)
    metre = stage.render("unit1", dof=True, samples=256, seed=3, unit_scale=1.0)
    centimetre = stage.render("unit001", dof=True, samples=256, seed=3, unit_scale=0.01)
    sharp = stage.render("nodof", dof=False, samples=SHARP_SAMPLES)
    np.testing.assert_array_equal(metre, centimetre)
    assert relative_l1(sharp, metre, pixel_solid_angles()) > 0.1  # the depth of field is there
