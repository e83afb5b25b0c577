"""The public blur entry points: `blur_cube` and `blur_equirect`.

Each method lives in its own module under `cubefilt_core.filters`; this module
validates, converts to float64, dispatches, and converts back.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from . import _validate
from .errors import InvalidCubeError
from .filters import FILTERS
from .geometry import cube_pixel_angle
from .progress import ProgressCallback, report, scaled
from .resample import cube_to_equirect, equirect_to_cube

__all__ = ["METHODS", "BlurInfo", "blur_cube", "blur_equirect", "default_face_size"]

#: Names accepted by ``method=``.
METHODS: tuple[str, ...] = tuple(FILTERS) + ("auto",)


@dataclasses.dataclass(frozen=True)
class BlurInfo:
    """What a blur did, returned with ``return_info=True``.

    Attributes
    ----------
    method : str
        The method that ran ("copy" when nothing needed doing).
    alpha_deg : float
        Full cone angle in degrees.
    face_size : int
        Face size N the filter ran at.
    seconds : float
        Wall time of the filter.
    notes : tuple of str
        Plain-language remarks for the user (e.g. why nothing was computed).
    stats : dict
        Method-specific figures (the block method's H0/H1/H2 counts).
    """

    method: str
    alpha_deg: float
    face_size: int
    seconds: float
    notes: tuple[str, ...] = ()
    stats: dict = dataclasses.field(default_factory=dict)


def _check_where(where: object, n: int) -> np.ndarray | None:
    if where is None:
        return None
    if not isinstance(where, np.ndarray) or where.dtype != np.bool_:
        raise TypeError(f"where must be a bool ndarray of shape (6, {n}, {n}) or None; got {type(where).__name__}"
                        + (f" of dtype {where.dtype}" if isinstance(where, np.ndarray) else "") + ".")
    if where.shape != (6, n, n):
        raise InvalidCubeError(f"where must have shape (6, {n}, {n}); got {where.shape}.")
    return where


def blur_cube(
    faces: np.ndarray,
    alpha_deg: float,
    method: str = "auto",
    *,
    where: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
    return_info: bool = False,
    **options: object,
) -> np.ndarray | tuple[np.ndarray, BlurInfo]:
    """Blur a cube map with a uniform disk (cone) of full opening angle alpha.

    Parameters
    ----------
    faces : (6, N, N, C) ndarray of float16, float32 or float64
        Cube map in the conventions of `cubefilt_core.geometry`, C in 1..4.
    alpha_deg : float
        Full cone opening angle in degrees, in (0, 180]; half-angle alpha / 2.
    method : str
        One of `METHODS`: "angular" (ФУМ, texel-centre inclusion), "block"
        (БМ, equal to "angular" to rounding), "imitation" (ИР, the paper's fast
        approximation), "auto" (the current default accurate method).
    where : (6, N, N) ndarray of bool, optional
        Only these output texels are computed; the rest are copied from `faces`.
    progress : callable, optional
        ``progress(fraction) -> bool | None``; returning False cancels
        (`cubefilt_core.Cancelled` is raised, nothing is modified).
    return_info : bool
        Also return a `BlurInfo`.
    **options
        Method-specific options: "block" takes ``lower`` and ``upper`` levels.

    Returns
    -------
    out : (6, N, N, C) ndarray, dtype of `faces`
        A new array; `faces` is not modified.
    info : BlurInfo
        Only with ``return_info=True``.

    Raises
    ------
    TypeError, InvalidCubeError (a ValueError)
        For a bad argument; the message names it and what is allowed.

    Examples
    --------
    >>> import numpy as np, cubefilt_core as cf
    >>> sky = np.ones((6, 8, 8, 3), dtype=np.float32)
    >>> out = cf.blur_cube(sky, 30.0, method="angular")
    >>> bool(np.allclose(out, 1.0)), out.dtype
    (True, dtype('float32'))
    """
    faces = _validate.check_cube(faces)
    alpha = _validate.check_alpha(alpha_deg)
    method = _validate.check_choice("method", method, METHODS)
    n = faces.shape[1]
    where = _check_where(where, n)
    notes: list[str] = []
    stats: dict = {}
    start = time.perf_counter()
    report(progress, 0.0)
    if method == "auto" and math.radians(alpha) < cube_pixel_angle(n):
        notes.append(
            f"alpha = {alpha:g} deg is below one texel ({math.degrees(cube_pixel_angle(n)):.3g} deg "
            f"at N = {n}): the input is returned unchanged."
        )
        out = faces.copy()
        ran = "copy"
    else:
        ran = "angular" if method == "auto" else method
        allowed = {"block": ("lower", "upper")}.get(ran, ())
        unknown = sorted(set(options) - set(allowed))
        if unknown:
            raise TypeError(
                f"method {ran!r} takes no option(s) {', '.join(unknown)}; "
                f"allowed: {', '.join(allowed) if allowed else 'none'}."
            )
        if ran == "block":
            options = dict(options, stats=stats)
        result = FILTERS[ran](faces.astype(np.float64), alpha, where=where, progress=progress, **options)
        out = result.astype(faces.dtype)
    report(progress, 1.0)
    info = BlurInfo(ran, alpha, n, time.perf_counter() - start, tuple(notes), stats)
    return (out, info) if return_info else out


def default_face_size(width: int) -> int:
    """Cube face size matching an equirect of the given width: width / 4 (>= 1).

    A face spans 90 degrees of the equator, as do width / 4 equirect pixels.
    """
    return max(1, width // 4)


def blur_equirect(
    img: np.ndarray,
    alpha_deg: float,
    method: str = "auto",
    *,
    face_size: int | None = None,
    progress: ProgressCallback | None = None,
    return_info: bool = False,
    **options: object,
) -> np.ndarray | tuple[np.ndarray, BlurInfo]:
    """Blur an equirect image: equirect -> cube -> `blur_cube` -> equirect.

    Parameters
    ----------
    img : (H, W, C) ndarray of float16, float32 or float64
        Blender-convention equirect (see `cubefilt_core.geometry`), W == 2 H.
    alpha_deg : float
        Full cone opening angle in degrees, in (0, 180].
    method : str
        See `blur_cube`.
    face_size : int, optional
        Cube face size the filter runs at; default `default_face_size(W)`.
    progress, return_info, **options
        See `blur_cube`.

    Returns
    -------
    out : (H, W, C) ndarray, dtype of `img`
    info : BlurInfo
        Only with ``return_info=True``.
    """
    img = _validate.check_equirect(img)
    alpha = _validate.check_alpha(alpha_deg)
    _validate.check_choice("method", method, METHODS)
    height, width = img.shape[:2]
    n = default_face_size(width) if face_size is None else _validate.check_size("face_size", face_size)
    faces = equirect_to_cube(img, n, progress=scaled(progress, 0.0, 0.1))
    blurred, info = blur_cube(
        faces, alpha, method, progress=scaled(progress, 0.1, 0.9), return_info=True, **options
    )
    if info.method == "copy":
        out = img.copy()
    else:
        out = cube_to_equirect(blurred, width, height, progress=scaled(progress, 0.9, 1.0))
    return (out, info) if return_info else out
