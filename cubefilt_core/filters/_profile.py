"""The "exact" filter with a lens profile: a weighted sum of nested exact disks.

A profile (`cubefilt_core.profiles`) is K equal-angle rings with weights; the
ring sum is rewritten by parts as a combination of the disks where the weight
changes (`Profile.disks`), each a continuous-coverage cap of the exact engine,
all evaluated in one pass over shared prefix-sum tables
(`exact_multi_filter`) and combined per texel by `ring_mean`.
"""

from __future__ import annotations

import numpy as np

from ..profiles import Profile, ring_mean
from ..progress import ProgressCallback
from ._exact import DEFAULT_SUBROWS, exact_filter, exact_multi_filter

__all__ = ["profile_filter"]


def profile_filter(
    faces: np.ndarray,
    alpha_deg: float,
    profile: Profile,
    *,
    subrows: int = DEFAULT_SUBROWS,
    threads: int | None = None,
    where: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
) -> np.ndarray:
    """Blur a cube map with a radially profiled kernel of full opening angle alpha.

    Parameters
    ----------
    faces : (6, N, N, C) ndarray of float64
        Validated input cube; not modified.
    alpha_deg : float
        Full cone opening angle of the kernel's outer edge, degrees, in (0, 180].
    profile : Profile
        A validated profile (`cubefilt_core.profiles.check_profile`). A
        uniform one runs `exact_filter` itself.
    subrows, threads, where, progress
        As in `exact_filter`.

    Returns
    -------
    (6, N, N, C) ndarray of float64
        ``sum_k w_k int_{ring k} L / sum_k w_k |ring k|`` for every (selected)
        texel direction; the others keep the input's value.
    """
    if profile.is_uniform:
        return exact_filter(faces, alpha_deg, subrows=subrows, threads=threads, where=where, progress=progress)
    alphas, band_weights = profile.disks(alpha_deg)
    nonneg = bool(np.all(faces >= 0.0))

    def combine(sums: np.ndarray) -> np.ndarray:
        return ring_mean(sums, band_weights, nonneg)

    return exact_multi_filter(faces, alphas, combine, subrows=subrows, threads=threads, where=where, progress=progress)
