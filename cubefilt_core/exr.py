"""A float OpenEXR writer in NumPy and zlib: a blurred image written anywhere, OpenImageIO or not.

The add-on's worker process writes its results with it, so Blender's main
thread only loads and packs a finished file (Blender's own writer runs on the
main thread: 5.7 s for an 8192 x 4096 result). Blender's Python may have no
OpenImageIO, and `cubefilt_core.imageio` needs it; this module needs nothing
but the standard library and NumPy.

What it writes: a single-part scanline file (version 2), channels R, G, B
(stored in the file's alphabetical order B, G, R) as 32-bit floats (16-bit with
``half=True``), no alpha,
increasing Y, ZIP compression (blocks of 16 lines; per block the bytes split
into even and odd halves, a byte-delta predictor, then zlib), each block kept
raw where compression would not make it smaller (and all of them raw where
eight samples of two lines spread over the image saved less than a fifth:
float noise compresses little, slowly). The layout is OpenEXR's
"OpenEXR File Layout" document; the predictor is OpenEXR's ``ImfZip.cpp``.
The floats are written bit for bit: a reader gets back exactly the array given (as float16, rounded to
nearest, with ``half=True``).
"""

from __future__ import annotations

import os
import struct
import zlib
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from ._validate import InvalidCubeError
from .atomic_file import write_atomically

__all__ = ["FAST_LEVEL", "HALF_MAX", "fits_half", "write_exr"]

#: The zlib level the add-on's worker writes with: on two 8192 x 4096 test skies 0.46 and 0.62 of level 4's
#: time, the files 12 % larger and 7 % smaller (measured when the writer was added, 2026-12-21).
FAST_LEVEL = 1

#: Values of raw lines copied at a time into the one buffer a raw file is written from (no copy of the image).
_RAW_CHUNK_VALUES = 1 << 20
_MAGIC = b"\x76\x2f\x31\x01"
_VERSION = b"\x02\x00\x00\x00"  # version 2, scanline, short names, single part
_HALF, _FLOAT = 1, 2  # the channel pixel types HALF and FLOAT
#: The largest finite 16-bit float: ``half=True`` refuses an image with a larger value (it would be inf).
HALF_MAX = float(np.finfo(np.float16).max)
_NO_COMPRESSION, _ZIP_COMPRESSION = 0, 3
_ZIP_LINES = 16  # scanlines per ZIP block
#: Samples of a few lines, spread over the image, compressed first to judge it: the blocks are compressed only if
#: ZIP saved a fifth or more on those (a blurred float32 sky: 5-8 % on the studio HDRIs, at 8x the time of a raw
#: write). Whole blocks as samples took an 8192 x 4096 sky's write 0.24 s of 0.6 s.
_TRIAL_BLOCKS, _TRIAL_LINES, _WORTH_IT = 8, 2, 0.8


def fits_half(pixels: np.ndarray) -> bool:
    """Whether every value of `pixels` is finite and within `HALF_MAX` (``write_exr(half=True)`` takes it)."""
    pixels = np.asarray(pixels)
    return bool(np.isfinite(pixels).all() and float(np.abs(pixels).max(initial=0.0)) <= HALF_MAX)


def _attribute(name: str, kind: str, value: bytes) -> bytes:
    return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value


def _header(width: int, height: int, compression: int, pixel_type: int = _FLOAT) -> bytes:
    channels = b"".join(name + b"\0" + struct.pack("<iB3xii", pixel_type, 0, 1, 1) for name in (b"B", b"G", b"R"))
    window = struct.pack("<iiii", 0, 0, width - 1, height - 1)
    return (_MAGIC + _VERSION
            + _attribute("channels", "chlist", channels + b"\0")
            + _attribute("compression", "compression", bytes([compression]))
            + _attribute("dataWindow", "box2i", window)
            + _attribute("displayWindow", "box2i", window)
            + _attribute("lineOrder", "lineOrder", b"\0")
            + _attribute("pixelAspectRatio", "float", struct.pack("<f", 1.0))
            + _attribute("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0))
            + _attribute("screenWindowWidth", "float", struct.pack("<f", 1.0))
            + b"\0")


def _zip_block(raw: bytes, level: int) -> bytes:
    """One block as OpenEXR's ZIP compressor stores it (raw where that is not smaller)."""
    data = np.frombuffer(raw, dtype=np.uint8)
    reordered = np.concatenate([data[0::2], data[1::2]])  # even bytes first, then odd
    predicted = np.empty_like(reordered)
    predicted[0] = reordered[0]
    # d[i] = t[i] - t[i-1] + 128 (mod 256)
    np.subtract(reordered[1:], reordered[:-1], out=predicted[1:])
    predicted[1:] += 128
    packed = zlib.compress(predicted.tobytes(), level)
    return packed if len(packed) < len(raw) else raw


def _lines(pixels: np.ndarray, y: int, count: int, out: np.ndarray | None = None, dtype: str = "<f4") -> np.ndarray:
    """Lines y to y + count (fewer at the bottom) as the file stores them: (n, 3, W) little-endian `dtype`, per
    line per channel in the file's order (B, G, R). Into `out` (at least n lines) where given."""
    view = pixels[y:y + count, :, ::-1].transpose(0, 2, 1)
    if out is None:
        return np.ascontiguousarray(view, dtype=dtype)
    np.copyto(out[:len(view)], view)
    return out[:len(view)]


def write_exr(path: str | os.PathLike, pixels: np.ndarray, *, compress: bool = True, level: int = 4,
              threads: int | None = None, half: bool | str = False) -> None:
    """Write an (H, W, 3) scene-linear RGB image as a 32-bit (or 16-bit) float OpenEXR file at `path`, atomically.

    Parameters
    ----------
    path : str or PathLike
        The file; its folder must exist. The file appears only when complete
        (written to a temporary file beside it, then renamed), and a file
        already there is replaced.
    pixels : (H, W, 3) ndarray of float
        Row 0 is the top of the image. Converted to float32 (float16 and
        float32 exactly; float64 rounded to nearest), or with `half` to float16.
    compress : bool
        ZIP compression (default), where it pays: the blocks are compressed only if eight samples of two
        lines spread over the image shrank by a fifth or more, else stored raw. False stores the floats raw
        without trying (faster, larger).
    level : int
        zlib's level, 1 (fastest) to 9; OpenEXR's own default is 4.
    threads : int, optional
        Threads compressing blocks (zlib and NumPy release the GIL); default all cores.
    half : bool or 'auto'
        True: 16-bit floats (OpenEXR's HALF): half the bytes, values rounded to nearest (relative error at
        most 2^-11; 2^-24 absolute below 6.1e-5), for images whose values all lie within `HALF_MAX`.
        'auto': 16-bit where every value does (`fits_half`), else 32-bit.

    Raises
    ------
    InvalidCubeError
        `pixels` is not (H, W, 3) with H, W >= 1, `level` is not 1 to 9, or with `half` a value is past
        `HALF_MAX` (or not finite).
    OSError
        The file cannot be written (nothing is left at `path` then).
    """
    pixels = np.asarray(pixels)
    if pixels.ndim != 3 or pixels.shape[2] != 3 or pixels.shape[0] < 1 or pixels.shape[1] < 1:
        raise InvalidCubeError(f"pixels must be an (H, W, 3) RGB image; got shape {pixels.shape}.")
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or not 1 <= level <= 9:
        raise InvalidCubeError(f"level must be an integer from 1 to 9; got {level!r}.")
    if half not in (True, False, "auto"):
        raise InvalidCubeError(f"half must be True, False or 'auto'; got {half!r}.")
    fits = bool(half) and fits_half(pixels)  # one scan of the pixels, for 'auto' and for True's check
    if half == "auto":
        half = fits
    dtype, pixel_type = ("<f2", _HALF) if half else ("<f4", _FLOAT)
    if half and not fits:
        worst = "NaN" if np.isnan(pixels).any() else f"values up to {float(np.abs(pixels).max()):.4g}"
        raise InvalidCubeError(f"half=True needs every value finite and within +-{HALF_MAX:g} (16-bit floats); got "
                               f"{worst}: write them as 32-bit floats.")
    height, width = pixels.shape[:2]
    lines = _ZIP_LINES if compress else 1
    starts = range(0, height, lines)
    sizes = [min(lines, height - y) * width * 3 * np.dtype(dtype).itemsize for y in starts]

    def zipped(y: int) -> bytes:
        return _zip_block(memoryview(_lines(pixels, y, lines, dtype=dtype)).cast("B"), int(level))

    blocks = None  # every block raw, made as it is written: no copy of an 8K sky's 400 MB in memory
    if compress:
        with ThreadPoolExecutor(max_workers=threads or os.cpu_count() or 1) as pool:
            trial = sorted({round(i * (height - 1) / max(1, _TRIAL_BLOCKS - 1)) for i in range(_TRIAL_BLOCKS)})
            samples = [_lines(pixels, y, _TRIAL_LINES, dtype=dtype) for y in trial]
            packed = pool.map(lambda lines_: len(_zip_block(memoryview(lines_).cast("B"), int(level))), samples)
            # float noise (a blurred float32 sky) hardly compresses, slowly: raw is nearly as small, 8x faster
            if sum(packed) <= _WORTH_IT * sum(sample.nbytes for sample in samples):
                blocks = list(pool.map(zipped, starts))
    header = _header(width, height, _ZIP_COMPRESSION if compress else _NO_COMPRESSION, pixel_type)
    offset = len(header) + 8 * len(starts)
    offsets = []
    for size in (sizes if blocks is None else [len(data) for data in blocks]):
        offsets.append(offset)
        offset += 8 + size

    def write_raw(handle: Any) -> None:
        per_fill = max(1, _RAW_CHUNK_VALUES // (lines * width * 3))  # blocks a fill of the buffer holds
        buffer = np.empty((per_fill * lines, 3, width), dtype=dtype)
        for first in range(0, len(starts), per_fill):
            y0 = starts[first]
            chunk = _lines(pixels, y0, per_fill * lines, buffer)
            for y, size in zip(starts[first:first + per_fill], sizes[first:first + per_fill]):
                handle.write(struct.pack("<ii", y, size))
                handle.write(memoryview(chunk[y - y0:y - y0 + lines]).cast("B"))

    def write(temp: str) -> None:
        with open(temp, "wb") as handle:
            handle.write(header)
            handle.write(np.asarray(offsets, dtype="<u8").tobytes())
            if blocks is None:
                write_raw(handle)
            else:
                for y, data in zip(starts, blocks):
                    handle.write(struct.pack("<ii", y, len(data)))
                    handle.write(data)

    write_atomically(path, write)
