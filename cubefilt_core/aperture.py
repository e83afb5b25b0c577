"""Apertures: the shape of a lens opening, which every out-of-focus point takes on.

An aperture is a plane shape of unit radius in the lens plane (camera space:
x right, y up, as Cycles' lens sample ``lensuv``), scaled by the aperture
radius R in use. Two shapes, as Cycles' ``camera_sample_aperture``
(``kernel/camera/camera.h``) draws them:

- `Disk`: the unit disk, ``aperture_blades`` < 3;
- `Polygon`: the regular N-gon inscribed in the unit circle, an edge's
  midpoint at angle ``rotation_deg`` from +x (counter-clockwise), N =
  ``aperture_blades`` >= 3 (``kernel/sample/mapping.h``,
  ``regular_polygon_sample``: corners at ``rotation + (2k + 1) pi / N``).

Both take the anamorphic ``ratio``: the sample's x is divided by it after the
rotation (``bokeh.x *= inv_aperture_ratio``), so a ratio of 2 makes a shape
half as wide as it is tall. Samples are uniform in area.

The one thing an engine asks of a shape is `quadrant_area`: the area of the
shape inside ``{X <= x, Y <= y}``, exact (closed form for the disk, exact
piecewise-linear integration for the polygon). `cell_weights` differences it
into the exact area of the shape in every cell of a grid, so a kernel on any
grid is exact cell by cell. A new shape is one class with ``area``,
``half_extent`` and ``quadrant_area``.

A radial `Profile` (`cubefilt_core.profiles`) applies to an aperture as
nested copies of the shape: ring k of K covers the shape scaled by k / K minus
the shape scaled by (k - 1) / K, with weight w_k (the same summation by parts
as on the sphere: `Profile.disks`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Protocol, Union

import numpy as np

from . import _validate
from .errors import InvalidCubeError
from .profiles import UNIFORM, Profile

__all__ = ["Aperture", "Disk", "Polygon", "aperture_from_camera", "cell_weights", "check_aperture"]


class Aperture(Protocol):
    """What an engine needs of an aperture shape of unit radius."""

    @property
    def area(self) -> float:
        """Area of the shape (unit radius)."""

    @property
    def half_extent(self) -> tuple[float, float]:
        """(hx, hy): the shape lies in [-hx, hx] x [-hy, hy]."""

    def quadrant_area(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Area of the shape in {X <= x, Y <= y}; `x` (nx,), `y` (ny,) -> (ny, nx) float64."""


def _check_ratio(ratio: object) -> float:
    return _validate.check_positive("ratio", ratio, "(the aperture's height / width; 1 is round)")


@dataclasses.dataclass(frozen=True)
class Disk:
    """The round aperture: the unit disk, squeezed across by `ratio` (an ellipse of semi-axes 1/ratio, 1)."""

    ratio: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "ratio", _check_ratio(self.ratio))

    @property
    def area(self) -> float:
        return math.pi / self.ratio

    @property
    def half_extent(self) -> tuple[float, float]:
        return 1.0 / self.ratio, 1.0

    def quadrant_area(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        a = 1.0 / self.ratio
        return a * _disk_quadrant_area(np.asarray(x, dtype=np.float64) / a, np.asarray(y, dtype=np.float64))

    def __str__(self) -> str:
        return "round" if self.ratio == 1.0 else f"round, ratio {self.ratio:g}"


def _primitive_h(s: np.ndarray) -> np.ndarray:
    """The integral of sqrt(1 - t^2) from 0 to s, |s| <= 1."""
    return 0.5 * (s * np.sqrt(np.maximum(1.0 - s * s, 0.0)) + np.arcsin(s))


def _disk_quadrant_area(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Area of the unit disk in {X <= x, Y <= y}: (ny, nx).

    The vertical chord at X = s is [-h, h], h = sqrt(1 - s^2); its part below y
    has length min(max(y + h, 0), 2h). That is y + h where |s| < c =
    sqrt(1 - y^2), and 2h (y >= 0) or 0 (y < 0) where |s| > c; integrated in
    closed form with `_primitive_h`.
    """
    xs = np.clip(x, -1.0, 1.0)[None, :]
    yy = y[:, None]
    c = np.sqrt(np.maximum(1.0 - np.minimum(yy * yy, 1.0), 0.0))
    outer = np.where(yy >= 0.0, 2.0, 0.0)

    def piece(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        top = np.minimum(hi, xs)
        top = np.maximum(top, lo)
        return lo, top

    lo, top = piece(-np.ones_like(c), -c)
    total = outer * (_primitive_h(top) - _primitive_h(lo))
    lo, top = piece(-c, c)
    total = total + yy * (top - lo) + _primitive_h(top) - _primitive_h(lo)
    lo, top = piece(c, np.ones_like(c))
    total = total + outer * (_primitive_h(top) - _primitive_h(lo))
    return np.maximum(total, 0.0)


@dataclasses.dataclass(frozen=True)
class Polygon:
    """A regular `blades`-gon inscribed in the unit circle, an edge's midpoint at `rotation_deg`, then x / `ratio`."""

    blades: int
    rotation_deg: float = 0.0
    ratio: float = 1.0

    def __post_init__(self) -> None:
        blades = self.blades
        if isinstance(blades, bool) or not isinstance(blades, (int, np.integer)) or blades < 3:
            raise InvalidCubeError(
                f"a polygon aperture needs blades, an integer >= 3 (fewer blades is a round aperture: Disk); "
                f"got {blades!r}."
            )
        rotation = self.rotation_deg
        if isinstance(rotation, bool) or not isinstance(rotation, (int, float, np.integer, np.floating)) \
                or not math.isfinite(rotation):
            raise InvalidCubeError(f"rotation_deg must be a finite angle in degrees; got {rotation!r}.")
        object.__setattr__(self, "blades", int(blades))
        object.__setattr__(self, "rotation_deg", float(rotation))
        object.__setattr__(self, "ratio", _check_ratio(self.ratio))

    @property
    def vertices(self) -> np.ndarray:
        """(N, 2) corners, counter-clockwise: angles rotation + (2k + 1) pi / N on the unit circle, x / ratio."""
        k = np.arange(self.blades)
        angles = math.radians(self.rotation_deg) + (2 * k + 1) * math.pi / self.blades
        return np.stack([np.cos(angles) / self.ratio, np.sin(angles)], axis=1)

    @property
    def area(self) -> float:
        n = self.blades
        return 0.5 * n * math.sin(2.0 * math.pi / n) / self.ratio

    @property
    def half_extent(self) -> tuple[float, float]:
        v = self.vertices
        return float(np.abs(v[:, 0]).max()), float(np.abs(v[:, 1]).max())

    def quadrant_area(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return _polygon_quadrant_area(self.vertices, np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))

    def __str__(self) -> str:
        text = f"{self.blades} blades, rotation {self.rotation_deg:g}°"
        return text if self.ratio == 1.0 else f"{text}, ratio {self.ratio:g}"


def _chains(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The lower and upper chains of a convex polygon, as (x, y) with x increasing, from leftmost to rightmost."""
    x, y = vertices[:, 0], vertices[:, 1]
    n = len(x)
    left = min(range(n), key=lambda i: (x[i], y[i]))      # the lower of a vertical left edge
    right = max(range(n), key=lambda i: (x[i], -y[i]))    # the lower of a vertical right edge
    lower = [left]
    i = left
    while i != right:                                     # counter-clockwise from the left: the lower chain
        i = (i + 1) % n
        lower.append(i)
    top_left = max(range(n), key=lambda i: (-x[i], y[i]))
    top_right = max(range(n), key=lambda i: (x[i], y[i]))
    upper = [top_right]
    i = top_right
    while i != top_left:
        i = (i + 1) % n
        upper.append(i)
    upper = upper[::-1]
    return x[lower], y[lower], x[upper], y[upper]


def _polygon_quadrant_area(vertices: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Area of a convex polygon in {X <= x, Y <= y}: (ny, nx), exact.

    Between consecutive breakpoints (the corners' x and the grid's x) the
    chord at X = s is [lo(s), hi(s)] with lo, hi linear, and its part below y
    has length min(max(y - lo, 0), hi - lo): linear between the points where
    lo = y and hi = y, so the midpoint rule on those pieces is exact.
    """
    lx, ly, ux, uy = _chains(vertices)
    x0, x1 = lx[0], lx[-1]
    s = np.unique(np.concatenate([lx, ux, np.clip(x, x0, x1)]))
    a, b = s[:-1], s[1:]
    la, lb = np.interp(a, lx, ly), np.interp(b, lx, ly)
    # the upper chain at a segment's ends, from inside the segment (a vertical end edge jumps)
    ua, ub = np.interp(a, ux, uy), np.interp(b, ux, uy)
    la = np.where(a == x0, ly[0], la)
    lb = np.where(b == x1, ly[-1], lb)
    ua = np.where(a == x0, uy[0], ua)
    ub = np.where(b == x1, uy[-1], ub)
    yy = y[:, None, None]
    width = (b - a)[None, :, None]

    def cross(fa: np.ndarray, fb: np.ndarray) -> np.ndarray:
        """Where the linear f crosses y, as a fraction of the segment, clipped to [0, 1]."""
        df = fb - fa
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(df != 0.0, (yy[..., 0] - fa) / np.where(df != 0.0, df, 1.0), 0.0)
        return np.clip(t, 0.0, 1.0)

    cuts = np.sort(np.stack([np.zeros((len(y), len(a))), cross(la, lb), cross(ua, ub),
                             np.ones((len(y), len(a)))], axis=-1), axis=-1)
    mid = 0.5 * (cuts[..., 1:] + cuts[..., :-1])
    lo = la[None, :, None] + mid * (lb - la)[None, :, None]
    hi = ua[None, :, None] + mid * (ub - ua)[None, :, None]
    length = np.minimum(np.maximum(yy - lo, 0.0), hi - lo)
    piece = (length * (cuts[..., 1:] - cuts[..., :-1])).sum(axis=-1) * width[..., 0]
    cumulative = np.concatenate([np.zeros((len(y), 1)), np.cumsum(piece, axis=1)], axis=1)
    index = np.searchsorted(s, np.clip(x, x0, x1))
    return np.maximum(cumulative[:, index], 0.0)


#: What ``aperture=`` accepts.
ApertureLike = Union[Disk, Polygon]


def check_aperture(aperture: object) -> ApertureLike:
    """An aperture value (`Disk` or `Polygon`), or a clear error saying what is allowed."""
    if isinstance(aperture, (Disk, Polygon)):
        return aperture
    raise InvalidCubeError(
        f"aperture must be a cubefilt_core.aperture.Disk or Polygon (aperture_from_camera makes one from "
        f"Blender's blades, rotation and ratio); got {aperture!r}."
    )


def aperture_from_camera(blades: int = 0, rotation_deg: float = 0.0, ratio: float = 1.0) -> ApertureLike:
    """The aperture Cycles renders for ``dof.aperture_blades``, ``aperture_rotation`` (degrees) and ``aperture_ratio``.

    Blades below 3 give a `Disk` (Cycles sets them to 0); 3 or more a `Polygon`.
    """
    if isinstance(blades, bool) or not isinstance(blades, (int, np.integer)) or blades < 0:
        raise InvalidCubeError(f"blades must be an integer >= 0 (below 3: a round aperture); got {blades!r}.")
    return Disk(ratio) if blades < 3 else Polygon(int(blades), rotation_deg, ratio)


def cell_weights(aperture: ApertureLike, radius: float, x_edges: np.ndarray, y_edges: np.ndarray,
                 profile: Profile = UNIFORM) -> np.ndarray:
    """The kernel on a grid: the share of the aperture (radius `radius`, with `profile`) in each cell.

    Parameters
    ----------
    aperture : Disk or Polygon
        The shape, unit radius.
    radius : float
        Its scale, > 0, in the units of the edges.
    x_edges : (nx + 1,) ndarray, increasing
    y_edges : (ny + 1,) ndarray, increasing
        Cell edges.
    profile : Profile
        Radial weights, ring k covering the shape scaled by [(k - 1) / K, k / K].

    Returns
    -------
    (ny, nx) ndarray of float64
        Cell [x_i, x_i+1] x [y_j, y_j+1] at [j, i]: the profile-weighted area
        of the shape in it over the weighted area of the whole shape, >= 0.
        Sums to 1 when the edges cover the shape.
    """
    fractions, band = profile.disks(1.0)
    coefficients = band - np.append(band[1:], 0.0)
    total = np.zeros((len(y_edges) - 1, len(x_edges) - 1))
    norm = 0.0
    for fraction, coefficient in zip(fractions, coefficients):
        scale = radius * float(fraction)
        corners = aperture.quadrant_area(np.asarray(x_edges) / scale, np.asarray(y_edges) / scale) * scale * scale
        cells = corners[1:, 1:] - corners[1:, :-1] - corners[:-1, 1:] + corners[:-1, :-1]
        total += coefficient * cells
        norm += coefficient * aperture.area * scale * scale
    return np.maximum(total / norm, 0.0)
