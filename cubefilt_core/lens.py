"""The cone angle alpha from a camera: the circle of confusion of the background.

A thin lens of focal length f and f-number N has an aperture (entrance pupil)
of diameter D = f / N. Focused at distance s, every ray from the aperture that
reaches a given pixel passes through the focus point at distance s along the
pixel's chief ray (the ray through the lens centre). A background at infinity
is therefore seen, at that pixel, through the cone of directions from the
aperture disk to the focus point: on the axis a cone of full opening angle

    alpha = 2 atan(D / (2 s)) = 2 atan(f / (2 N s)),

which is the disk `cubefilt_core.blur_equirect` blurs with. Units: focal length
in millimetres (as lenses and Blender give it), distances in metres, angles in
degrees (full cone angle, as everywhere in cubefilt).

This module has no Blender dependency; `camera_coc_angle_deg` turns Blender
camera values into alpha the way Cycles renders them.
"""

from __future__ import annotations

import math

from . import _validate
from .errors import InvalidCubeError

__all__ = [
    "CAMERA_MODELS",
    "camera_coc_angle_deg",
    "coc_angle_deg",
    "f_number_for_coc",
    "focus_distance_for_coc",
]

#: Values of `camera_coc_angle_deg`'s ``model``.
CAMERA_MODELS: tuple[str, ...] = ("cycles", "physical")

_MM = 1e-3  # metres per millimetre


def _check_focus(focus_distance_m: object, focal_length_m: float, name: str = "focus_distance_m") -> float:
    """A focus distance in metres beyond the focal length."""
    s = _validate.check_positive(name, focus_distance_m, "metres")
    if not s > focal_length_m:
        raise InvalidCubeError(
            f"{name} must exceed the focal length ({focal_length_m:g} m): a thin lens cannot focus "
            f"closer than its focal length (the image distance f·s/(s − f) is then infinite or "
            f"negative); got {focus_distance_m}."
        )
    return s


def _check_open_alpha(alpha_deg: object) -> float:
    """A full cone angle in (0, 180) degrees (180 has no finite aperture)."""
    alpha = _validate.check_alpha(alpha_deg)
    if alpha >= 180.0:
        raise InvalidCubeError(
            f"alpha_deg must be below 180 degrees for a lens (tan(alpha/2) is infinite at 180); got {alpha_deg}."
        )
    return alpha


def _focal_length_m(focal_length_mm: object) -> float:
    """The checked focal length, in metres."""
    return _validate.check_positive("focal_length_mm", focal_length_mm, "millimetres") * _MM


def _f_number(f_number: object) -> float:
    """The checked f-number."""
    return _validate.check_positive("f_number", f_number, "f-stops (focal length / aperture diameter)")


def coc_angle_deg(focal_length_mm: float, f_number: float, focus_distance_m: float) -> float:
    """Full cone angle (degrees) of the blur of the background at infinity, thin lens.

    Thin lens, chief ray: the aperture D = f / N seen from the focus point at
    distance s subtends alpha = 2 atan(D / (2 s)).

    Parameters
    ----------
    focal_length_mm : float
        Focal length f in millimetres, > 0.
    f_number : float
        f-number N (the "f/1.4" of a lens), > 0; aperture diameter D = f / N.
    focus_distance_m : float
        Focus distance s in metres, from the lens; must exceed f.

    Returns
    -------
    float
        alpha in degrees, in (0, 180): the `alpha_deg` of `blur_equirect`.

    Raises
    ------
    TypeError
        A value that is not a real number (or is a bool).
    InvalidCubeError
        A value that is not positive and finite, or s <= f.

    See also
    --------
    f_number_for_coc, focus_distance_for_coc : its inverses.
    camera_coc_angle_deg : the same from Blender camera values.

    Notes
    -----
    alpha is the blur on the optical axis. Off axis it depends on where the
    lens focuses: a lens that focuses on a plane (as Cycles' perspective camera
    does) sees the aperture obliquely, from a focus point farther away, and
    blurs by about alpha·cos²φ radially and alpha·cos φ tangentially at an
    angle φ off the axis. `blur_equirect` uses one alpha for every direction;
    `cubefilt_core.thin_lens.blur_for_camera` models the camera's own lens.

    Examples
    --------
    >>> round(coc_angle_deg(50, 1.4, 0.5), 3)
    4.091
    """
    f = _focal_length_m(focal_length_mm)
    n = _f_number(f_number)
    s = _check_focus(focus_distance_m, f)
    return math.degrees(2.0 * math.atan(f / (2.0 * n * s)))


def f_number_for_coc(alpha_deg: float, focal_length_mm: float, focus_distance_m: float) -> float:
    """The f-number that blurs the background by `alpha_deg` at this focal length and focus.

    N = f / (2 s tan(alpha / 2)). This function is the inverse of
    `coc_angle_deg` in its f-number.

    Parameters
    ----------
    alpha_deg : float
        Full cone angle in degrees, in (0, 180).
    focal_length_mm : float
        Focal length f in millimetres, > 0.
    focus_distance_m : float
        Focus distance s in metres; must exceed f.

    Returns
    -------
    float
        The f-number N, > 0 (may be below 1: a very wide aperture).

    Raises
    ------
    TypeError, InvalidCubeError
        As `coc_angle_deg`; also alpha_deg outside (0, 180).

    Examples
    --------
    >>> round(f_number_for_coc(coc_angle_deg(50, 2.8, 1.0), 50, 1.0), 12)
    2.8
    """
    alpha, f = _check_open_alpha(alpha_deg), _focal_length_m(focal_length_mm)
    s = _check_focus(focus_distance_m, f)
    return f / (2.0 * s * math.tan(math.radians(alpha) / 2.0))


def focus_distance_for_coc(alpha_deg: float, focal_length_mm: float, f_number: float) -> float:
    """The focus distance (metres) that blurs the background by `alpha_deg` with this lens.

    s = f / (2 N tan(alpha / 2)). This function is the inverse of
    `coc_angle_deg` in its focus distance.

    Parameters
    ----------
    alpha_deg, focal_length_mm : float
        As for `f_number_for_coc`.
    f_number : float
        f-number N, > 0.

    Returns
    -------
    float
        Focus distance s in metres, > f.

    Raises
    ------
    TypeError, InvalidCubeError
        As `coc_angle_deg`; also when alpha_deg is beyond what the lens can
        give: focusing can only come as close as f, where alpha reaches
        2 atan(1 / (2 N)).

    Examples
    --------
    >>> round(focus_distance_for_coc(coc_angle_deg(85, 1.8, 2.0), 85, 1.8), 12)
    2.0
    """
    alpha, f, n = _check_open_alpha(alpha_deg), _focal_length_m(focal_length_mm), _f_number(f_number)
    s = f / (2.0 * n * math.tan(math.radians(alpha) / 2.0))
    if not s > f:
        widest = math.degrees(2.0 * math.atan(1.0 / (2.0 * n)))
        raise InvalidCubeError(
            f"alpha_deg must be below {widest:.6g} degrees at f/{n:g}: that is the blur when focused "
            f"at the focal length, as close as a lens can focus; got {alpha_deg}."
        )
    return s


def camera_coc_angle_deg(
    lens_mm: float,
    fstop: float,
    focus_distance: float,
    unit_scale: float = 1.0,
    *,
    model: str = "cycles",
) -> float:
    """alpha (degrees) from a Blender camera's depth-of-field values, as Cycles renders it.

    Parameters
    ----------
    lens_mm : float
        ``camera.data.lens``: focal length in millimetres, > 0.
    fstop : float
        ``camera.data.dof.aperture_fstop``, > 0.
    focus_distance : float
        ``camera.data.dof.focus_distance`` in scene units, > 0. With a focus
        object, Cycles uses that object's distance along the camera's view
        axis (its local -Z); pass that.
    unit_scale : float
        ``scene.unit_settings.scale_length``: metres per scene unit, > 0. Only
        ``model="physical"`` uses it.
    model : {"cycles", "physical"}
        "cycles" (default): what Cycles renders. "physical": a real lens of
        that focal length and f-number focused at ``focus_distance *
        unit_scale`` metres (`coc_angle_deg`).

    Returns
    -------
    float
        alpha in degrees, in (0, 180).

    Raises
    ------
    TypeError, InvalidCubeError
        A value that is not a positive finite real number, an unknown model,
        or (``model="physical"``) a focus distance within the focal length.

    Notes
    -----
    Cycles (``intern/cycles/blender/camera.cpp``, ``blender_camera_from_object``,
    read in Blender 5.0's source; older versions have the same formula) sets
    the aperture radius of a perspective or panoramic camera, in scene units,
    to ``lens * 1e-3 / (2 * fstop)`` (f-stop clamped to >= 1e-5; an
    orthographic camera uses ``1 / (2 * fstop)``), and the kernel
    (``kernel/camera/camera.h``) samples a disk of that radius (blades < 3;
    otherwise a polygon) in the lens plane and aims each ray at the focus
    point. The unit scale does not enter: Cycles treats the millimetres of
    the lens as 1e-3 scene units, so its blur is
    alpha = 2 atan(lens * 1e-3 / (2 * fstop * focus_distance)) whatever
    `unit_scale` is, and equals the physical lens's only when 1 unit = 1 m
    (``tests/test_cycles_dof.py`` renders with unit scales 1 and 0.01 and
    gets identical images). Cycles also does not require focus_distance >
    lens * 1e-3, so neither does this model. Its perspective camera focuses
    on the plane at focus_distance (see `coc_angle_deg`'s notes for the
    off-axis blur); its panoramic cameras focus along each chief ray,
    exactly cubefilt's model.
    An ``aperture_ratio`` other than 1 (anamorphic) or ``aperture_blades`` >= 3
    make the bokeh an ellipse or a polygon, which the disk only approximates.

    Examples
    --------
    >>> round(camera_coc_angle_deg(50, 1.4, 0.5), 3)
    4.091
    >>> round(camera_coc_angle_deg(50, 1.4, 50.0, unit_scale=0.01, model="physical"), 3)
    4.091
    """
    _validate.check_choice("model", model, CAMERA_MODELS)
    lens = _validate.check_positive("lens_mm", lens_mm, "millimetres")
    n = _validate.check_positive("fstop", fstop, "f-stops (focal length / aperture diameter)")
    distance = _validate.check_positive("focus_distance", focus_distance, "scene units")
    scale = _validate.check_positive("unit_scale", unit_scale, "metres per scene unit")
    if model == "physical":
        distance = _check_focus(distance * scale, lens * _MM, "focus_distance * unit_scale")
    return math.degrees(2.0 * math.atan(lens * _MM / (2.0 * n * distance)))
