"""The source image's pixels as an application holds them, made into the blur's input.

An application hands over its image buffer as it is (Blender's `Image.pixels`: RGBA floats, rows
bottom-up, 8-bit images as sRGB-encoded values) with a `RawLayout` saying how it is laid out;
`prepare_source` flips, drops alpha, linearises, deals with NaN/Inf pixels, reduces the image to the
blur's width and hashes it. The add-on does this on Blender's main thread for a blocking blur, and
leaves it to the blur's worker (`worker`, `job`) for an interactive one: an 8192 × 4096 sky costs
about 2 s of it (the copy 1 s, the hash 0.7 s), which the artist would feel as a freeze.
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from .. import _validate
from ..errors import InvalidCubeError
from ..imageio import srgb_to_linear
from .request import pixels_digest, reduce_to_width
from .setup import invalid_pixels

__all__ = ["RawLayout", "SourceInfo", "SourcePixels", "copy_shape", "prepare_pixels", "prepare_source"]


class _Json:
    """A dataclass as a JSON object and back (how a worker is told and tells)."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]):
        """Inverse of `to_dict` (a JSON object)."""
        return cls(**data)


@dataclasses.dataclass(frozen=True)
class RawLayout(_Json):
    """How a raw image buffer is laid out, and what the blur's input is made of it.

    Attributes
    ----------
    name : str
        The image's name, for messages.
    width, height : int
        The image's size in pixels (an equirect: width = 2 height).
    channels : int
        Values per pixel, 1 to 4: 1 is grey (repeated into RGB), 2 grey and alpha, 3 RGB, 4 RGBA; alpha is dropped.
    bottom_up : bool
        The buffer's first row is the image's bottom row (Blender's `Image.pixels`); the blur's input has
        row 0 at the top (+Z).
    srgb : bool
        The values are sRGB-encoded (an 8-bit image): linearised by the exact sRGB curve (Rec.709 primaries).
    invalid_as_black : bool
        NaN and infinite pixels are blurred as black (a note says how many); else they are an error
        (`setup.invalid_pixels`).
    output_width : int
        The blur's width: the image is halved (`reduce_to_width`) to it.
    """

    name: str
    width: int
    height: int
    channels: int
    bottom_up: bool = True
    srgb: bool = False
    invalid_as_black: bool = False
    output_width: int = 0

    def __post_init__(self) -> None:
        if not 1 <= int(self.channels) <= 4:
            raise InvalidCubeError(f"channels must be 1 to 4 (grey, grey and alpha, RGB, RGBA); got {self.channels}.")
        if self.width < 1 or self.height < 1:
            raise InvalidCubeError(f"an image of {self.width} x {self.height} pixels has none to blur.")

    @property
    def values(self) -> int:
        """How many values the raw buffer holds."""
        return self.width * self.height * self.channels


@dataclasses.dataclass(frozen=True)
class SourceInfo(_Json):
    """What a worker tells of the input it prepared: its `digest` (`request.pixels_digest`) and its `note`
    (NaN/Inf pixels blurred as black, or None)."""

    digest: str
    note: str | None = None


@dataclasses.dataclass(frozen=True)
class SourcePixels:
    """The blur's input made of a raw buffer (`prepare_source`).

    Attributes
    ----------
    pixels : (H, W, 3) ndarray of float32
        Scene-linear RGB, row 0 at the top, reduced to the layout's `output_width` (H = W / 2).
    digest : str
        `request.pixels_digest` of `pixels`: the source's part of the request key.
    note : str or None
        How many NaN/Inf pixels were blurred as black (`setup.invalid_pixels`), or None.
    """

    pixels: np.ndarray
    digest: str
    note: str | None

    @property
    def info(self) -> SourceInfo:
        return SourceInfo(self.digest, self.note)


#: Values from which the input is copied in row bands on every core (a small image: one band).
THREADED_COPY_VALUES = 1 << 22


def _contiguous_rows(view: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """A C-contiguous float32 copy of the (H, W, C) `view` (into `out` where it is such a buffer of that shape), in
    row bands on every core where it is large (NumPy copies without the GIL): the 8192 × 4096 flip and alpha drop
    took 0.3–1.2 s on one core, 0.16–0.21 s on two."""
    if out is None or out.shape != view.shape or out.dtype != np.float32 or not out.flags.c_contiguous:
        out = np.empty(view.shape, dtype=np.float32)
    workers = _validate.thread_count(None, view.size // THREADED_COPY_VALUES)
    if workers == 1:
        out[...] = view
        return out
    cuts = np.linspace(0, view.shape[0], workers + 1).astype(int)

    def band(r0: int, r1: int) -> None:
        out[r0:r1] = view[r0:r1]

    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(band, cuts[:-1], cuts[1:]))
    return out


def copy_shape(layout: RawLayout) -> tuple[int, int, int] | None:
    """The shape of the float32 copy `prepare_pixels` makes of a raw buffer of `layout` (its `copy` argument), or
    None where it makes none (top-down RGB: the buffer itself) or makes it otherwise (grey, sRGB)."""
    if layout.channels < 3 or layout.srgb or (layout.channels == 3 and not layout.bottom_up):
        return None
    return layout.height, layout.width, 3


def prepare_pixels(raw: np.ndarray, layout: RawLayout,
                   copy: np.ndarray | None = None) -> tuple[np.ndarray, str | None]:
    """The blur's input from an image buffer laid out as `layout` says, not hashed; `raw` is not modified.

    Parameters
    ----------
    raw : ndarray of float32, `layout.values` values in any shape (a flat buffer, a memory map)
        Row after row of `layout.width` pixels of `layout.channels` values each.
    layout : RawLayout
    copy : ndarray of float32, shape `copy_shape(layout)`, optional
        Where the copy goes (a buffer whose pages are touched already); another one is made where it does not fit.

    Returns
    -------
    pixels : (H, W, 3) ndarray of float32
        `SourcePixels.pixels`.
    note : str or None
        `SourcePixels.note`.

    Raises
    ------
    InvalidCubeError
        A buffer of another size; a NaN/Inf pixel without `invalid_as_black` (where it is, from the top left).
    """
    flat = np.asarray(raw).reshape(-1)
    if flat.size != layout.values:
        raise InvalidCubeError(f"the buffer of {layout.name!r} holds {flat.size} values; its layout says "
                               f"{layout.width} x {layout.height} x {layout.channels} = {layout.values}.")
    pixels = flat.reshape(layout.height, layout.width, layout.channels)
    if layout.bottom_up:
        pixels = pixels[::-1]
    rgb = pixels[..., :3] if layout.channels >= 3 else np.repeat(pixels[..., :1], 3, axis=2)
    if layout.srgb:
        rgb = srgb_to_linear(rgb).astype(np.float32)
    rgb = rgb if rgb.flags.c_contiguous and rgb.dtype == np.float32 else _contiguous_rows(rgb, copy)
    rgb, note = invalid_pixels(rgb, layout.name, layout.invalid_as_black)
    return reduce_to_width(rgb, layout.output_width or layout.width), note


def prepare_source(raw: np.ndarray, layout: RawLayout) -> SourcePixels:
    """`prepare_pixels`, and the result's digest (`request.pixels_digest`: 0.5 s for 8192 × 4096, which a worker
    may rather compute beside the blur)."""
    pixels, note = prepare_pixels(raw, layout)
    return SourcePixels(pixels, pixels_digest(pixels), note)
