"""cubefilt_core: depth-of-field prefiltering of HDRI environment maps.

Blurs an environment map on the sphere with a uniform disk, a cone of full
opening angle alpha (the circle of confusion of a lens focused near), for cube
maps (6, N, N, C) and Blender equirect images (H, W, C); an equirect is
filtered on its own grid ("exact", "auto"), or through a cube by the paper's
methods. `blur_for_camera` blurs what a `Camera` sees as its own thin lens
renders it (plane of focus, aperture blades and ratio). No Blender needed;
OpenImageIO is only needed by `cubefilt_core.imageio`.

Conventions: `cubefilt_core.geometry`. Error types: `cubefilt_core.errors`.
"""

from __future__ import annotations

from .blur import EQUIRECT_METHODS, METHODS, BlurInfo, blur_cube, blur_equirect, default_face_size
from .camera import Camera
from .errors import Cancelled, CubefiltError, ImageIOError, InsufficientMemoryError, InvalidCubeError
from .geometry import (
    Face,
    directions_to_equirect_uv,
    directions_to_face_st,
    equirect_directions,
    equirect_solid_angles,
    face_directions,
    texel_solid_angles,
)
from .lens import camera_coc_angle_deg, coc_angle_deg, f_number_for_coc, focus_distance_for_coc
from .profiles import PROFILES, Profile, check_profile
from .resample import cube_to_equirect, downsample_cube, equirect_to_cube, sample_cube, sample_equirect
from .thin_lens import blur_for_camera

__version__ = "0.1.0"

__all__ = [
    "EQUIRECT_METHODS",
    "METHODS",
    "PROFILES",
    "BlurInfo",
    "Camera",
    "Cancelled",
    "CubefiltError",
    "Face",
    "ImageIOError",
    "InsufficientMemoryError",
    "InvalidCubeError",
    "Profile",
    "blur_cube",
    "blur_equirect",
    "blur_for_camera",
    "camera_coc_angle_deg",
    "check_profile",
    "coc_angle_deg",
    "cube_to_equirect",
    "default_face_size",
    "directions_to_equirect_uv",
    "directions_to_face_st",
    "downsample_cube",
    "equirect_directions",
    "equirect_solid_angles",
    "equirect_to_cube",
    "f_number_for_coc",
    "face_directions",
    "focus_distance_for_coc",
    "sample_cube",
    "sample_equirect",
    "texel_solid_angles",
]
