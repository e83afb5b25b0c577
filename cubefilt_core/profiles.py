"""Lens profiles: the radial brightness of the circle of confusion.

A real lens does not render an out-of-focus point as a uniform disk: some
give a disk brighter at the rim, some brighter at the centre. A profile here
is piecewise constant in the angle from the kernel's centre: K rings of equal
angular width between 0 and the half-angle theta = alpha / 2, ring k
(k = 1 .. K) spanning ``[(k - 1) theta / K, k theta / K]``, with the kernel's
value per unit solid angle in ring k proportional to the weight w_k >= 0.
The blur at direction t is the kernel-weighted mean

    B(t) = sum_k w_k int_{ring k} L / sum_k w_k |ring k|,

so any positive scale of the weights gives the same result; weights are
stored scaled to a largest weight of 1.

Shapes
------
With rho = (angle from the centre) / theta in [0, 1], the named profiles
sample a quadratic law at the K = `RINGS` = 8 ring mid-angles
``rho_k = (k - 1/2) / K`` (chosen, not fitted to a lens: a quadratic in rho is
the simplest smooth law with zero slope at the centre; 4 : 1 between the ends):

- "uniform": w = 1, the plain disk (one ring);
- "bright_rim": w(rho) = 1/4 + (3/4) rho^2, rim 4x the centre (3.6x between
  the outer and inner rings), the look of a background through
  over-corrected spherical aberration ("soap bubble" bokeh);
- "bright_center": w(rho) = 1 - (3/4) rho^2, centre 4x the rim (2.9x between
  the inner and outer rings), the look of under-corrected or apodised lenses;
- custom: a sequence of K weights (1 <= K <= `MAX_RINGS`), innermost first.

Computation
-----------
A ring is the difference of two nested disks (caps). With S_k = int_{cap k} L
and Omega_k the cap's solid angle at half-angle theta_k = k theta / K
(S_0 = Omega_0 = 0, w_{K+1} = 0), summation by parts gives

    B = sum_k (w_k - w_{k+1}) S_k / sum_k (w_k - w_{k+1}) Omega_k,

so only the disks with w_k != w_{k+1} are needed (`Profile.disks`); the exact
engine evaluates them in one pass (`filters._exact.exact_multi_filter`).
`ring_mean` forms B from the disks' (S_k, Omega_k) as the engine summed them,
so a constant input gives the constant to rounding. With non-negative input
each ring's integral (S_k - S_{k-1} and Omega_k - Omega_{k-1}) is clamped at 0,
so differences of quadratures (negative coefficients, e.g. a bright rim) can
never give a negative or NaN output.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Sequence, Union

import numpy as np

from .errors import InvalidCubeError

__all__ = [
    "MAX_RINGS",
    "PROFILES",
    "RINGS",
    "UNIFORM",
    "Profile",
    "ProfileLike",
    "check_profile",
    "ring_mean",
]

#: Rings of the named profiles.
RINGS = 8

#: Most rings a custom profile may have (each distinct ring edge costs one disk).
MAX_RINGS = 64

#: Names accepted by ``profile=``, besides a sequence of ring weights.
PROFILES: tuple[str, ...] = ("uniform", "bright_rim", "bright_center")


def _quadratic(centre: float, rim: float) -> tuple[float, ...]:
    """Weights of w(rho) = centre + (rim - centre) rho^2 at the `RINGS` mid-angles, largest 1."""
    rho = (np.arange(RINGS) + 0.5) / RINGS
    w = centre + (rim - centre) * rho * rho
    return tuple(float(x) for x in w / w.max())


_NAMED_WEIGHTS: dict[str, tuple[float, ...]] = {
    "uniform": (1.0,),
    "bright_rim": _quadratic(0.25, 1.0),
    "bright_center": _quadratic(1.0, 0.25),
}


@dataclasses.dataclass(frozen=True)
class Profile:
    """A radial kernel profile: K equal-angle rings with weights.

    Attributes
    ----------
    name : str
        "uniform", "bright_rim", "bright_center" or "custom".
    weights : tuple of float
        The K ring weights w_1 .. w_K, innermost first, >= 0, scaled so the
        largest is 1 (kernel value per unit solid angle, relative).
    """

    name: str
    weights: tuple[float, ...]

    def __post_init__(self) -> None:
        # valid by construction, so `check_profile` passes a Profile through as it is
        w = self.weights
        if not (isinstance(w, tuple) and 1 <= len(w) <= MAX_RINGS
                and all(isinstance(v, float) and math.isfinite(v) and v >= 0.0 for v in w) and max(w) == 1.0):
            raise InvalidCubeError(f"Profile weights must be a tuple of 1 to {MAX_RINGS} finite floats >= 0 with "
                                   f"a largest of 1 (check_profile scales any weights so); got {w!r}.")
        if self.name != "custom" and _NAMED_WEIGHTS.get(self.name) != w:
            raise InvalidCubeError(f"Profile name must be 'custom' or one of {', '.join(map(repr, PROFILES))} "
                                   f"with that profile's weights; got {self.name!r} with {w!r}.")

    @property
    def rings(self) -> int:
        """K, the number of rings."""
        return len(self.weights)

    @property
    def is_uniform(self) -> bool:
        """True when every ring has the same weight: the plain uniform disk."""
        return all(w == self.weights[0] for w in self.weights)

    def disks(self, alpha_deg: float) -> tuple[np.ndarray, np.ndarray]:
        """The nested disks the profile is a combination of, at full angle `alpha_deg`.

        Parameters
        ----------
        alpha_deg : float
            Full cone opening angle of the outermost ring, degrees, in (0, 180].

        Returns
        -------
        alphas : (J,) ndarray of float64
            Full opening angles (degrees), increasing, of the disks with
            w_k != w_{k+1}: ``k alpha / K``.
        band_weights : (J,) ndarray of float64
            The weight of the band between disk j - 1 and disk j (w_k at that
            disk's k); the last is > 0.
        """
        w = np.asarray(self.weights + (0.0,), dtype=np.float64)
        k = np.flatnonzero(w[:-1] != w[1:])
        alphas = np.where(k + 1 == self.rings, float(alpha_deg), float(alpha_deg) * (k + 1) / self.rings)
        return alphas, w[k]

    def __str__(self) -> str:
        if self.name != "custom":
            return self.name
        return ",".join(f"{w:g}" for w in self.weights)


_NAMED = {name: Profile(name, weights) for name, weights in _NAMED_WEIGHTS.items()}

#: The plain uniform disk, the default profile.
UNIFORM = _NAMED["uniform"]

ProfileLike = Union[str, Profile, Sequence[float], np.ndarray]


def check_profile(profile: object) -> Profile:
    """Validate ``profile=``: a name of `PROFILES`, a `Profile`, or ring weights.

    Parameters
    ----------
    profile : str, Profile, or sequence of float
        "uniform", "bright_rim", "bright_center", or the weights w_1 .. w_K
        of K equal-angle rings, innermost first (finite, >= 0, not all zero,
        1 <= K <= `MAX_RINGS`; any positive scale gives the same blur).

    Returns
    -------
    Profile
        With the weights scaled to a largest weight of 1.

    Raises
    ------
    TypeError
        For a type that is none of these.
    InvalidCubeError (a ValueError)
        For an unknown name or bad weights.

    Examples
    --------
    >>> check_profile([1, 2, 4]).weights
    (0.25, 0.5, 1.0)
    >>> check_profile("bright_rim").rings
    8
    """
    if isinstance(profile, Profile):
        return profile
    if isinstance(profile, str):
        if profile not in _NAMED:
            allowed = ", ".join(repr(p) for p in PROFILES)
            raise InvalidCubeError(f"profile must be one of {allowed} or a sequence of ring weights; got {profile!r}.")
        return _NAMED[profile]
    if isinstance(profile, np.ndarray):
        if profile.ndim != 1:
            raise InvalidCubeError(
                f"profile must be a 1-D sequence of ring weights; got an array of shape {profile.shape}."
            )
        values = list(profile.tolist())
    elif isinstance(profile, (list, tuple)):
        values = list(profile)
    else:
        raise TypeError(
            f"profile must be one of {', '.join(repr(p) for p in PROFILES)} or a sequence of ring weights; "
            f"got {type(profile).__name__}."
        )
    if not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in values):
        raise TypeError(f"profile must be a sequence of real ring weights; got {profile!r}.")
    if not 1 <= len(values) <= MAX_RINGS:
        raise InvalidCubeError(f"profile must have 1 to {MAX_RINGS} ring weights; got {len(values)}.")
    w = [float(v) for v in values]
    if not all(math.isfinite(v) and v >= 0.0 for v in w) or max(w) <= 0.0:
        raise InvalidCubeError(f"profile must have finite ring weights >= 0, not all zero; got {values!r}.")
    top = max(w)
    return Profile("custom", tuple(v / top for v in w))


def ring_mean(sums: np.ndarray, band_weights: np.ndarray, nonneg: bool) -> np.ndarray:
    """The profile's kernel-weighted mean from its nested disks' integrals.

    Parameters
    ----------
    sums : (J, C + 1, M) ndarray of float64
        For the J disks of `Profile.disks` (innermost first) and M output
        directions: rows 0 .. C - 1 the integral of L over the disk
        (radiance x steradian), row C the disk's solid angle (steradian).
    band_weights : (J,) ndarray of float64
        The bands' weights (`Profile.disks`), the last > 0.
    nonneg : bool
        The input is >= 0: clamp each band's integral at 0.

    Returns
    -------
    (M, C) ndarray of float64
        ``sum_j u_j (S_j - S_{j-1}) / sum_j u_j (Omega_j - Omega_{j-1})``
        (summation by parts of the ring sum, module docstring). Where that
        denominator is not > 0 (no weighted band has any solid angle, which
        only rounding can cause), the outermost disk's plain mean.
    """
    bands = np.diff(sums, axis=0, prepend=0.0)
    if nonneg:
        np.maximum(bands, 0.0, out=bands)
    total = np.tensordot(band_weights, bands, axes=(0, 0))  # (C + 1, M)
    num, den = total[:-1], total[-1]
    ok = den > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(ok, num / np.where(ok, den, 1.0), sums[-1, :-1] / sums[-1, -1])
    return out.T
