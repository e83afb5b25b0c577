"""What stops a blur before it starts, in an artist's words: the checks the add-on's panel makes before the click.

Each function returns the sentence (lower case first, for the caller to
capitalise) or raises with it; `prepare_request` and the add-on's
`blurring.setup_problem` share them, so the panel's warning and the click's
error are the same words. No Blender needed.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidCubeError

__all__ = ["PROFILE_METHODS", "profile_method_problem", "equirect_size_problem", "invalid_pixels"]

#: The methods that take a lens profile other than "uniform".
PROFILE_METHODS: tuple[str, ...] = ("AUTO", "EXACT")


def profile_method_problem(profile: str, method: str) -> str | None:
    """Why this bokeh cannot be blurred with this method (for an artist), or None.

    `profile` a name of `cubefilt_core.profiles.PROFILES` (any case), `method` one of `METHODS`.
    """
    name = str(profile).lower()
    if name == "uniform" or method in PROFILE_METHODS:
        return None
    return f"the {name.replace('_', ' ').title()} bokeh needs the Auto or Exact method, not {method.title()}."


def equirect_size_problem(image_name: str, width: int, height: int) -> str | None:
    """Why an image of `width` x `height` pixels is not an equirect to blur (for an artist), or None."""
    if width == 2 * height:
        return None
    return (f"image {image_name!r} is {width} x {height} pixels; an equirectangular HDRI is twice as wide "
            "as high.")


def invalid_pixels(pixels: np.ndarray, image_name: str, as_black: bool) -> tuple[np.ndarray, str | None]:
    """The equirect with its NaN and infinite pixels dealt with, and a note saying how many there were.

    Parameters
    ----------
    pixels : (H, W, C) ndarray of float
        The source at full resolution, row 0 at the top; not modified.
    image_name : str
        For the messages.
    as_black : bool
        True: a pixel with any NaN or infinite channel becomes black (0 in every channel) in a copy.
        False: such a pixel is an error.

    Returns
    -------
    pixels : ndarray
        `pixels` itself when all are finite, else (`as_black`) the copy.
    note : str or None
        None when all are finite; else how many pixels were blurred as black.

    Raises
    ------
    InvalidCubeError
        A pixel that is not finite and `as_black` false: their count, where the first is
        (column and row from the top left of the full image), and the panel's way out.
    """
    with np.errstate(invalid="ignore", over="ignore"):
        total = float(np.sum(pixels, dtype=np.float64)) if pixels.size else 0.0
    if np.isfinite(total):  # one sum: float16/32 pixels cannot overflow it, a NaN or Inf anywhere shows
        return pixels, None
    finite = np.isfinite(pixels)
    bad = ~finite.all(axis=-1)
    count = int(np.count_nonzero(bad))
    if count == 0:  # float64 values so large that their sum overflows: finite all the same
        return pixels, None
    what = "1 pixel" if count == 1 else f"{count} pixels"
    if not as_black:
        row, col = (int(i) for i in np.argwhere(bad)[0])
        raise InvalidCubeError(
            f"{what} of {image_name!r} {'is' if count == 1 else 'are'} not a number (NaN) or infinite, the first "
            f"at column {col}, row {row} from the top left: turn on Invalid Pixels as Black, or fix the image."
        )
    return np.where(bad[..., None], 0, pixels).astype(pixels.dtype, copy=False), (
        f"{what} of {image_name!r} (NaN or infinite) blurred as black.")
