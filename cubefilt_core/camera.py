"""A camera as plain numbers: what Cycles' thin lens needs to blur the background it sees.

Blender's conventions throughout, so a camera reads off the Properties
editor (or a .blend, `addon`) number for number:

- orientation: ``rotation`` is the camera object's world rotation (3, 3),
  columns its local axes in world coordinates (Blender's world, +Z up): local
  +x is the frame's right, +y its up, and the camera looks along local -z;
- the frame: ``lens_mm``, ``sensor_width_mm`` / ``sensor_height_mm``,
  ``sensor_fit`` ("AUTO", "HORIZONTAL", "VERTICAL"), the render resolution
  and pixel aspect, and ``shift_x`` / ``shift_y`` (fractions of the fitted
  sensor dimension), as ``BKE_camera_params_compute_viewplane``;
- depth of field: ``focus_distance`` (scene units), ``fstop``, and the
  aperture's ``blades``, ``blade_rotation_deg`` and ``ratio``.

Camera space here is Cycles': x right, y up, z forward. A pixel's chief ray
meets the plane z = 1 at its window point p = (x, y); `window` gives the
frame's rectangle there. For a sky at infinity the thin lens sees, at p, the
directions (p - u / F, 1) for u uniform over the aperture of radius R =
lens_mm * 1e-3 / (2 fstop) (scene units, `lens.camera_coc_angle_deg`) and F
the focus distance: the aperture shape point-mirrored and scaled by R / F, the
same at every p (``kernel/camera/camera.h``, ``camera_sample_perspective``).
A panoramic camera focuses on a sphere instead, and sees a cone of the same
angle around every chief ray.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from . import _validate
from .aperture import ApertureLike, aperture_from_camera
from .errors import InvalidCubeError

__all__ = ["CAMERA_TYPES", "SENSOR_FITS", "Camera", "euler_xyz_matrix", "load_camera"]

#: Camera types the thin-lens path takes (Blender's ``camera.data.type``; orthographic has no use here).
CAMERA_TYPES: tuple[str, ...] = ("PERSP", "PANO")

#: Blender's ``camera.data.sensor_fit``.
SENSOR_FITS: tuple[str, ...] = ("AUTO", "HORIZONTAL", "VERTICAL")

_MM = 1e-3


def euler_xyz_matrix(degrees: tuple[float, float, float]) -> np.ndarray:
    """Blender's XYZ Euler rotation (degrees, the Properties editor's Rotation) as a (3, 3) matrix: Rz Ry Rx."""
    x, y, z = (math.radians(float(d)) for d in degrees)
    cx, sx, cy, sy, cz, sz = math.cos(x), math.sin(x), math.cos(y), math.sin(y), math.cos(z), math.sin(z)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


@dataclasses.dataclass(frozen=True)
class Camera:
    """A Blender camera's values that decide the background it renders (see the module's docstring).

    Attributes
    ----------
    rotation : (3, 3) ndarray
        World rotation of the camera object, columns = local x (right), y (up),
        z (backward); orthonormalised on construction.
    lens_mm, sensor_width_mm, sensor_height_mm : float
        Focal length and sensor size in millimetres.
    sensor_fit : str
        One of `SENSOR_FITS`.
    resolution_x, resolution_y : int
        Render size in pixels (after the resolution percentage).
    pixel_aspect_x, pixel_aspect_y : float
    shift_x, shift_y : float
        Lens shift, in fractions of the fitted sensor dimension.
    focus_distance : float
        Scene units from the lens, > 0 (a focus object's distance along the view axis).
    fstop : float
    blades : int
        < 3: round; >= 3: that many blades.
    blade_rotation_deg : float
        ``dof.aperture_rotation`` in degrees.
    ratio : float
        ``dof.aperture_ratio``, > 0.
    type : str
        "PERSP" or "PANO".
    """

    rotation: np.ndarray
    lens_mm: float = 50.0
    sensor_width_mm: float = 36.0
    sensor_height_mm: float = 24.0
    sensor_fit: str = "AUTO"
    resolution_x: int = 1920
    resolution_y: int = 1080
    pixel_aspect_x: float = 1.0
    pixel_aspect_y: float = 1.0
    shift_x: float = 0.0
    shift_y: float = 0.0
    focus_distance: float = 10.0
    fstop: float = 2.8
    blades: int = 0
    blade_rotation_deg: float = 0.0
    ratio: float = 1.0
    type: str = "PERSP"

    def __post_init__(self) -> None:
        rotation = np.asarray(self.rotation, dtype=np.float64)
        if rotation.shape != (3, 3) or not np.isfinite(rotation).all():
            raise InvalidCubeError(f"rotation must be a finite (3, 3) matrix; got shape {rotation.shape}.")
        u, _, vt = np.linalg.svd(rotation)
        if abs(np.linalg.det(rotation)) < 1e-6:
            raise InvalidCubeError("rotation must be a rotation matrix (the camera's world orientation); "
                                   "it is singular.")
        object.__setattr__(self, "rotation", u @ vt)
        for name, unit in (("lens_mm", "millimetres"), ("sensor_width_mm", "millimetres"),
                           ("sensor_height_mm", "millimetres"), ("pixel_aspect_x", "(a ratio)"),
                           ("pixel_aspect_y", "(a ratio)"), ("focus_distance", "scene units"),
                           ("fstop", "f-stops"), ("ratio", "(the aperture's height / width)")):
            object.__setattr__(self, name, _validate.check_positive(name, getattr(self, name), unit))
        for name in ("resolution_x", "resolution_y"):
            object.__setattr__(self, name, _validate.check_size(name, getattr(self, name)))
        for name in ("shift_x", "shift_y", "blade_rotation_deg"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(value):
                raise InvalidCubeError(f"{name} must be a finite real number; got {value!r}.")
            object.__setattr__(self, name, float(value))
        _validate.check_choice("sensor_fit", self.sensor_fit, SENSOR_FITS)
        _validate.check_choice("type", self.type, CAMERA_TYPES)
        aperture_from_camera(self.blades, self.blade_rotation_deg, self.ratio)  # checks blades

    @property
    def aperture(self) -> ApertureLike:
        """The aperture's shape, unit radius (`cubefilt_core.aperture`)."""
        return aperture_from_camera(self.blades, self.blade_rotation_deg, self.ratio)

    @property
    def aperture_radius(self) -> float:
        """R = lens_mm * 1e-3 / (2 fstop), scene units (Cycles' ``aperturesize``)."""
        return self.lens_mm * _MM / (2.0 * self.fstop)

    @property
    def kernel_radius(self) -> float:
        """R / F: the aperture's radius on the window plane z = 1 (the background's blur there)."""
        return self.aperture_radius / self.focus_distance

    @property
    def alpha_deg(self) -> float:
        """The full cone angle of the blur on the optical axis, 2 atan(R / F), degrees."""
        return math.degrees(2.0 * math.atan(self.kernel_radius))

    @property
    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(right, up, forward): camera space's x, y, z axes in world coordinates, unit (3,) each."""
        return self.rotation[:, 0], self.rotation[:, 1], -self.rotation[:, 2]

    def window(self) -> tuple[float, float, float, float]:
        """The frame on the plane z = 1 of camera space: (x_min, x_max, y_min, y_max).

        Blender's viewplane (``BKE_camera_params_compute_viewplane``): the fit
        is horizontal when AUTO and resolution_x * pixel_aspect_x >=
        resolution_y * pixel_aspect_y, or HORIZONTAL; the fitted dimension
        spans sensor / lens (AUTO and HORIZONTAL use the sensor width,
        VERTICAL the height), the other in proportion, and the shift moves the
        frame by shift * sensor / lens.
        """
        if self.type != "PERSP":
            raise InvalidCubeError("a panoramic camera has no window plane: it sees every direction.")
        width = self.resolution_x * self.pixel_aspect_x
        height = self.resolution_y * self.pixel_aspect_y
        horizontal = self.sensor_fit == "HORIZONTAL" or (self.sensor_fit == "AUTO" and width >= height)
        sensor = self.sensor_height_mm if self.sensor_fit == "VERTICAL" else self.sensor_width_mm
        scale = sensor / self.lens_mm
        half_x, half_y = (0.5, 0.5 * height / width) if horizontal else (0.5 * width / height, 0.5)
        return (scale * (self.shift_x - half_x), scale * (self.shift_x + half_x),
                scale * (self.shift_y - half_y), scale * (self.shift_y + half_y))

    def corner_directions(self) -> np.ndarray:
        """(4, 3) unit world directions through the frame's corners (a perspective camera)."""
        x0, x1, y0, y1 = self.window()
        right, up, forward = self.axes
        corners = np.array([[x, y] for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))])
        dirs = corners[:, :1] * right + corners[:, 1:] * up + forward
        return dirs / np.linalg.norm(dirs, axis=1, keepdims=True)

    def pixel_size(self) -> float:
        """A render pixel's width on the window plane (the larger of its two sides)."""
        x0, x1, y0, y1 = self.window()
        return max((x1 - x0) / self.resolution_x, (y1 - y0) / self.resolution_y)

    def to_dict(self) -> dict:
        """The values as JSON-ready plain numbers (`load_camera` reads them back)."""
        values = dataclasses.asdict(self)
        values["rotation"] = np.asarray(self.rotation).tolist()
        return values

    def describe(self) -> str:
        """The lens in an artist's words, e.g. "24 mm f/1.4, 6 blades"."""
        shape = "round" if self.blades < 3 else f"{self.blades} blades"
        text = f"{self.lens_mm:g} mm f/{self.fstop:g}, {shape}"
        return text if self.ratio == 1.0 else f"{text}, ratio {self.ratio:g}"


def load_camera(path: str | Path) -> Camera:
    """A `Camera` from a JSON file: the attribute names as keys; ``rotation`` or ``rotation_euler_deg``.

    ``rotation_euler_deg`` is Blender's XYZ Euler in degrees (the Properties
    editor's Rotation of the camera object); keys left out take the
    defaults of `Camera` (Blender's default camera's lens, sensor and
    resolution). Unknown keys are an error.
    """
    try:
        values = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise InvalidCubeError(f"cannot read the camera file {str(path)!r}: {error}") from None
    if not isinstance(values, dict):
        raise InvalidCubeError(f"the camera file {str(path)!r} must hold a JSON object; got {type(values).__name__}.")
    if "rotation_euler_deg" in values:
        if "rotation" in values:
            raise InvalidCubeError("give the camera's rotation or rotation_euler_deg, not both.")
        euler = values.pop("rotation_euler_deg")
        if not (isinstance(euler, list) and len(euler) == 3):
            raise InvalidCubeError(f"rotation_euler_deg must be three angles in degrees (X, Y, Z); got {euler!r}.")
        values["rotation"] = euler_xyz_matrix(tuple(euler))
    if "rotation" not in values:
        raise InvalidCubeError("the camera file needs rotation (a 3 x 3 matrix) or rotation_euler_deg (X, Y, Z).")
    known = {f.name for f in dataclasses.fields(Camera)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise InvalidCubeError(f"unknown camera value(s) {', '.join(unknown)}; allowed: {', '.join(sorted(known))}, "
                               f"rotation_euler_deg.")
    return Camera(**values)
