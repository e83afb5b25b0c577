"""Reading and writing environment maps with OpenImageIO.

This is the only module of `cubefilt_core` that uses OpenImageIO, and it
imports it lazily (`_oiio`), so the rest of the package works without it.

Pixels in memory are always scene-linear float32 ``img[row, col, channel]``,
row 0 at the top (`cubefilt_core.geometry`). On reading, integer images (8/16 bit) and images
OpenImageIO tags as sRGB are decoded with the exact sRGB EOTF; alpha is never
touched. On writing, float formats (EXR, HDR, float TIFF) get linear data and
integer formats (PNG, JPEG, integer TIFF) get sRGB-encoded, clipped and rounded
data, so an 8-bit image goes back out in the colour space it came in.

Every write is atomic: the image goes to a hidden temporary file in the target
folder (same extension, so OpenImageIO picks the same format), which then
replaces the target with `os.replace`. A failed write leaves nothing behind.
"""

from __future__ import annotations

import dataclasses
import os
import secrets
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from ._validate import check_choice, check_float_array
from .errors import ImageIOError, InvalidCubeError
from .layout import (
    CROSS_LAYOUTS,
    LAYOUTS,
    cross_to_cube,
    cube_to_cross,
    detect_layout,
    face_file_paths,
    is_face_path,
)

__all__ = [
    "ImageInfo",
    "ImageMeta",
    "COLORSPACES",
    "PIXEL_TYPES",
    "FORMATS",
    "FileFormat",
    "srgb_to_linear",
    "linear_to_srgb",
    "read_image",
    "write_image",
    "read_environment",
    "write_environment",
    "image_info",
    "tonemap_preview",
]

#: Colour spaces a file can be in (pixels in memory are always linear).
COLORSPACES: tuple[str, ...] = ("linear", "srgb")

#: Storage types of a channel.
PIXEL_TYPES: tuple[str, ...] = ("uint8", "uint16", "half", "float")



@dataclass(frozen=True)
class FileFormat:
    """What `write_image` stores in one file format: all of the format's rules in one place.

    Attributes
    ----------
    name : str
        OpenImageIO's name of the format.
    storages : tuple of str
        The `PIXEL_TYPES` it may store, the one used when the meta asks for another first.
    channels : str
        "any" (1 to 4), "no_alpha" (grey or RGB: alpha is dropped) or "rgb" (exactly three: grey is
        repeated, alpha dropped).
    linear_storages : tuple of str
        The integer storages it can tag as linear (others are sRGB-encoded); float storage is linear.
    unsigned_max : float or None
        A float format without sign, NaN or Inf (RGBE): values are clamped to [0, unsigned_max].
    attributes : tuple of (str, str)
        OpenImageIO attributes set on every file.
    """

    name: str
    storages: tuple[str, ...]
    channels: str = "any"
    linear_storages: tuple[str, ...] = ()
    unsigned_max: float | None = None
    attributes: tuple[tuple[str, str], ...] = ()

    def storage(self, meta: ImageMeta | None) -> str:
        """The pixel type stored for `meta`: its own if the format holds it, else the format's first."""
        wanted = meta.pixel_type if meta is not None else None
        return wanted if wanted in self.storages else self.storages[0]


_EXR = FileFormat("openexr", ("float", "half"))
_JPEG = FileFormat("jpeg", ("uint8",), channels="no_alpha",
                   attributes=(("Compression", "jpeg:98"), ("jpeg:subsampling", "4:4:4")))  # no chroma halving
# OpenImageIO cannot tag TIFF as linear (so its integers are sRGB); TIFF has no half in OIIO.
_TIFF = FileFormat("tiff", ("float", "uint8", "uint16"))

#: Writable file extensions and their format. 16-bit PNG may stay linear (PNG records gAMA 1.0 and
#: OpenImageIO reads it back as 'linear'); 8-bit linear bands badly. RGBE (HDR) has no sign, NaN or
#: Inf: OpenImageIO turns a negative channel into garbage (the pixel's exponent is shared) and NaN,
#: Inf or values past ~1.7e38 into 0, so values are clamped first.
FORMATS: dict[str, FileFormat] = {
    ".exr": _EXR,
    ".hdr": FileFormat("hdr", ("float",), channels="rgb", unsigned_max=1e38),
    ".png": FileFormat("png", ("uint8", "uint16"), linear_storages=("uint16",)),
    ".jpg": _JPEG,
    ".jpeg": _JPEG,
    ".tif": _TIFF,
    ".tiff": _TIFF,
}

_INSTALL_HINT = "install it with `pip install OpenImageIO`"


def _oiio() -> Any:
    """Import OpenImageIO on first use; `ImageIOError` with an install hint if missing."""
    try:
        import OpenImageIO as oiio
    except ImportError as exc:  # pragma: no cover - the test venv has it
        raise ImageIOError(
            f"reading and writing image files needs the OpenImageIO Python module; "
            f"{_INSTALL_HINT} ({exc})."
        ) from exc
    return oiio


@dataclass(frozen=True)
class ImageMeta:
    """How an image was (or is to be) stored on disk.

    Attributes
    ----------
    colorspace : {'linear', 'srgb'}
        Encoding of the colour channels in the file. Pixels in memory are
        always linear; this says how to write them back.
    file_format : str
        OpenImageIO's format name: 'openexr', 'hdr', 'png', 'jpeg', 'tiff', ...
    pixel_type : {'uint8', 'uint16', 'half', 'float'}
        Storage type of a channel in the file.
    channels : int
        Number of channels in the file.
    layout : {'equirect', 'hcross', 'vcross', 'faces'} or None
        Environment layout, set by `read_environment`; None from `read_image`.
    """

    colorspace: str = "linear"
    file_format: str = "openexr"
    pixel_type: str = "float"
    channels: int = 3
    layout: str | None = None

    def __post_init__(self) -> None:
        check_choice("colorspace", self.colorspace, COLORSPACES)
        check_choice("pixel_type", self.pixel_type, PIXEL_TYPES)
        if isinstance(self.channels, bool) or not isinstance(self.channels, int) or self.channels < 1:
            raise InvalidCubeError(f"channels must be an integer >= 1; got {self.channels!r}.")
        if self.layout is not None:
            check_choice("layout", self.layout, LAYOUTS)


# --------------------------------------------------------------------------- #
# sRGB transfer functions


def srgb_to_linear(values: np.ndarray) -> np.ndarray:
    """The exact sRGB EOTF (IEC 61966-2-1), computed in float64.

    ``c / 12.92`` for c < 0.04045, else ``((c + 0.055) / 1.055) ** 2.4``.

    Returns
    -------
    ndarray of float64, shape of `values`

    This is the inverse of `linear_to_srgb` on [0, 1].
    """
    c = np.asarray(values, dtype=np.float64)
    return np.where(c < 0.04045, c / 12.92, ((np.maximum(c, 0.04045) + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(values: np.ndarray) -> np.ndarray:
    """The exact sRGB encoding (inverse EOTF), computed in float64.

    ``12.92 c`` for c <= 0.0031308, else ``1.055 c ** (1 / 2.4) - 0.055``.

    Returns
    -------
    ndarray of float64, shape of `values`

    This is the inverse of `srgb_to_linear` on [0, 1].
    """
    c = np.asarray(values, dtype=np.float64)
    return np.where(
        c <= 0.0031308, 12.92 * c, 1.055 * np.maximum(c, 0.0031308) ** (1.0 / 2.4) - 0.055
    )


def _colour_channels(channels: int, names: Iterable[str] = (), alpha_index: int = -1) -> list[int]:
    """Indices of the channels that carry colour (everything but alpha).

    Alpha is the channel OpenImageIO names 'A' or marks as alpha, and the 4th
    channel of a 4-channel image.
    """
    names = list(names)
    alpha = {i for i, name in enumerate(names) if name.upper() == "A"}
    if 0 <= alpha_index < channels:
        alpha.add(alpha_index)
    if channels == 4:
        alpha.add(3)
    return [i for i in range(channels) if i not in alpha]


# --------------------------------------------------------------------------- #
# Reading

def _file_colorspace(tag: str, is_integer: bool) -> str:
    """'srgb' or 'linear' from OpenImageIO's "oiio:ColorSpace" and the storage type.

    Linear names are checked first, because several contain 'srgb' although
    they mean linear values with sRGB primaries ('lin_srgb', 'Linear Rec.709
    (sRGB)'). Any other name containing 'srgb' means sRGB-encoded. Untagged or
    unknown: integer data are sRGB, float data linear.
    """
    tag = (tag or "").strip().lower()
    if tag.startswith("lin_") or "linear" in tag or tag in ("acescg", "aces2065-1"):
        return "linear"
    if "srgb" in tag:
        return "srgb"
    return "srgb" if is_integer else "linear"


def _pixel_type(oiio: Any, fmt: Any) -> str:
    base = fmt.basetype
    if base in (oiio.UINT8, oiio.INT8):
        return "uint8"
    if base in (oiio.UINT16, oiio.INT16, oiio.UINT32, oiio.INT32, oiio.UINT64, oiio.INT64):
        return "uint16"
    if base == oiio.HALF:
        return "half"
    return "float"


def _check_readable(path: str) -> None:
    if not os.path.exists(path):
        raise ImageIOError(f"cannot read {path!r}: no such file.")
    if os.path.isdir(path):
        raise ImageIOError(f"cannot read {path!r}: it is a folder, not an image file.")


def _check_read_memory(path: str, spec: Any) -> None:
    """Refuse (`InsufficientMemoryError`) an image whose pixels cannot fit in the memory available.

    Reading holds the float32 pixels (4 bytes a value); decoding an integer
    (sRGB) image adds float64 temporaries of the colour channels (about 32
    bytes a value in all). The header's size is checked before any pixel is
    read, so a huge (or forged) header costs nothing.
    """
    from .free_memory import check_memory

    oiio = _oiio()
    values = int(spec.width) * int(spec.height) * max(1, int(spec.depth)) * int(spec.nchannels)
    per_value = 4 if spec.format.basetype in (oiio.HALF, oiio.FLOAT, oiio.DOUBLE) else 32
    check_memory(values * per_value, f"reading {path!r} ({spec.width}x{spec.height}, {spec.nchannels} channels)",
                 "use a smaller image")


def read_image(path: str | os.PathLike) -> tuple[np.ndarray, ImageMeta]:
    """Read an image file as scene-linear float32.

    Parameters
    ----------
    path : str or path-like
        Any format OpenImageIO reads (EXR, HDR, PNG, JPEG, TIFF, ...). Only the
        first subimage and its full-resolution level are read.

    Returns
    -------
    pixels : (H, W, C) ndarray of float32
        Row 0 at the top. Colour channels of integer images, and of images
        OpenImageIO tags as sRGB ("oiio:ColorSpace"), are converted with the
        exact sRGB EOTF (`srgb_to_linear`); integer images tagged linear are
        only normalised to [0, 1]. Alpha is returned as stored (not
        premultiplied, not linearised).
    meta : ImageMeta
        The file's colour space, format, pixel type and channel count;
        ``layout`` is None.

    Raises
    ------
    ImageIOError
        If the file is missing, is not an image, or is damaged or truncated;
        the message names the path and gives OpenImageIO's error.
    InsufficientMemoryError
        If the header's image size cannot fit in the memory available
        (`cubefilt_core.memory`); checked before reading pixels.
    """
    oiio = _oiio()
    path = os.fspath(path)
    _check_readable(path)
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # keep alpha as stored
    inp = oiio.ImageInput.open(path, config)
    if inp is None:
        raise ImageIOError(f"cannot read {path!r}: {oiio.geterror() or 'not a readable image'}.")
    try:
        spec = inp.spec()
        _check_read_memory(path, spec)
        pixels = inp.read_image(0, 0, 0, spec.nchannels, oiio.FLOAT)
        error = inp.geterror() if inp.has_error else ""
        file_format = inp.format_name()
    finally:
        inp.close()
    if pixels is None or error:
        raise ImageIOError(
            f"cannot read {path!r}: the file is damaged or truncated ({error or oiio.geterror() or 'no pixels'})."
        )
    if spec.depth > 1:
        raise ImageIOError(f"cannot read {path!r}: volume images (depth {spec.depth}) are not supported.")
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    pixel_type = _pixel_type(oiio, spec.format)
    is_integer = pixel_type in ("uint8", "uint16")
    colorspace = _file_colorspace(spec.getattribute("oiio:ColorSpace") or "", is_integer)
    if colorspace == "srgb":
        colour = _colour_channels(spec.nchannels, spec.channelnames, spec.alpha_channel)
        pixels[..., colour] = srgb_to_linear(pixels[..., colour]).astype(np.float32)
    meta = ImageMeta(
        colorspace=colorspace,
        file_format=file_format,
        pixel_type=pixel_type,
        channels=int(spec.nchannels),
    )
    return np.ascontiguousarray(pixels), meta


# --------------------------------------------------------------------------- #
# Writing


def _check_pixels(pixels: object, name: str = "pixels") -> np.ndarray:
    pixels = check_float_array(name, pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.ndim != 3 or pixels.shape[0] < 1 or pixels.shape[1] < 1:
        raise InvalidCubeError(f"{name} must have shape (H, W, C); got {pixels.shape}.")
    if not 1 <= pixels.shape[2] <= 4:
        raise InvalidCubeError(f"{name} must have 1 to 4 channels (last axis); got {pixels.shape[2]}.")
    return pixels


def _file_format(path: str) -> tuple[str, FileFormat]:
    ext = os.path.splitext(path)[1]
    fmt = FORMATS.get(ext.lower())
    if fmt is None:
        allowed = ", ".join(FORMATS)
        raise ImageIOError(f"cannot write {path!r}: the extension must be one of {allowed}; got {ext!r}.")
    return ext, fmt


def _same_file(a: str, b: str) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _check_target(path: str, protect: Iterable[str | os.PathLike]) -> str:
    """Check that `path` may be written; return its folder."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.exists(folder):
        raise ImageIOError(f"cannot write {path!r}: the output folder {folder!r} does not exist.")
    if not os.path.isdir(folder):
        raise ImageIOError(f"cannot write {path!r}: {folder!r} is not a folder.")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ImageIOError(f"cannot write {path!r}: the output folder {folder!r} is not writable.")
    if os.path.isdir(path):
        raise ImageIOError(f"cannot write {path!r}: it is a folder.")
    for other in protect:
        other = os.fspath(other)
        if _same_file(path, other):
            raise ImageIOError(f"refusing to overwrite the input {other!r} with the output {path!r}.")
    return folder


def _adapt_channels(pixels: np.ndarray, fmt: FileFormat) -> np.ndarray:
    """The channels `fmt` can hold (`FileFormat.channels`)."""
    c = pixels.shape[2]
    if fmt.channels == "no_alpha" and c in (2, 4):
        return pixels[..., : c - 1]
    if fmt.channels == "rgb":
        if c <= 2:  # grey (+ alpha): repeat grey
            return np.repeat(pixels[..., :1], 3, axis=2)
        return pixels[..., :3]
    return pixels


def _channel_names(c: int) -> tuple[tuple[str, ...], int]:
    return {
        1: (("Y",), -1),
        2: (("Y", "A"), 1),
        3: (("R", "G", "B"), -1),
        4: (("R", "G", "B", "A"), 3),
    }[c]


def _encode(pixels: np.ndarray, fmt: FileFormat, storage: str, meta: ImageMeta | None) -> tuple[np.ndarray, str]:
    """Buffer to hand to OpenImageIO and the "oiio:ColorSpace" tag to store."""
    if fmt.unsigned_max is not None:
        top = fmt.unsigned_max
        data = np.nan_to_num(pixels.astype(np.float32), nan=0.0, posinf=top, neginf=0.0)
        return np.ascontiguousarray(np.clip(data, 0.0, top)), "lin_rec709"
    if storage in ("half", "float"):
        return np.ascontiguousarray(pixels, dtype=np.float32), "lin_rec709"
    keep_linear = meta is not None and meta.colorspace == "linear" and storage in fmt.linear_storages
    names, alpha = _channel_names(pixels.shape[2])
    colour = _colour_channels(pixels.shape[2], names, alpha)
    data = np.nan_to_num(pixels.astype(np.float64), nan=0.0, posinf=1.0, neginf=0.0)
    data = np.clip(data, 0.0, 1.0)
    if not keep_linear:
        data[..., colour] = linear_to_srgb(data[..., colour])
    scale, dtype = (255.0, np.uint8) if storage == "uint8" else (65535.0, np.uint16)
    out = np.rint(data * scale).astype(dtype)
    return np.ascontiguousarray(out), ("linear" if keep_linear else "sRGB")


def _temp_name(path: str, ext: str) -> str:
    folder, name = os.path.split(os.path.abspath(path))
    stem = os.path.splitext(name)[0]
    return os.path.join(folder, f".{stem}.tmp-{secrets.token_hex(6)}{ext}")


def _remove_quietly(path: str) -> None:
    try:
        os.remove(path)
    except OSError:
        pass


def _write_temp(path: str, pixels: np.ndarray, meta: ImageMeta | None) -> str:
    """Write `pixels` to a temporary file beside `path`; return the temp's path."""
    oiio = _oiio()
    ext, fmt = _file_format(path)
    storage = fmt.storage(meta)
    data = _adapt_channels(pixels, fmt)
    buffer, tag = _encode(data, fmt, storage, meta)
    height, width, channels = buffer.shape
    spec = oiio.ImageSpec(width, height, channels, storage)
    names, alpha = _channel_names(channels)
    spec.channelnames = names
    spec.alpha_channel = alpha
    spec.attribute("oiio:ColorSpace", tag)
    if alpha >= 0:
        spec.attribute("oiio:UnassociatedAlpha", 1)  # store alpha as given
    for key, value in fmt.attributes:
        spec.attribute(key, value)
    tmp = _temp_name(path, ext)
    try:
        out = oiio.ImageOutput.create(tmp)
        if out is None:
            raise ImageIOError(f"cannot write {path!r}: {oiio.geterror() or 'no writer for ' + ext}.")
        try:
            if not out.open(tmp, spec):
                raise ImageIOError(f"cannot write {path!r}: {out.geterror() or oiio.geterror()}.")
            if not out.write_image(buffer):
                raise ImageIOError(f"cannot write {path!r}: {out.geterror() or oiio.geterror()}.")
        finally:
            closed = out.close()
        if not closed:
            raise ImageIOError(f"cannot write {path!r}: {out.geterror() or oiio.geterror()}.")
        if not os.path.isfile(tmp):
            raise ImageIOError(f"cannot write {path!r}: OpenImageIO produced no file.")
    except BaseException:
        _remove_quietly(tmp)
        raise
    return tmp


def _commit(pairs: list[tuple[str, str]]) -> None:
    """Rename every temp over its target; on failure remove the remaining temps."""
    done = 0
    try:
        for tmp, path in pairs:
            os.replace(tmp, path)
            done += 1
    except OSError as exc:
        for tmp, _ in pairs[done:]:
            _remove_quietly(tmp)
        raise ImageIOError(f"cannot write {pairs[done][1]!r}: {exc.strerror or exc}.") from exc
    except BaseException:
        for tmp, _ in pairs[done:]:
            _remove_quietly(tmp)
        raise


def write_image(
    path: str | os.PathLike,
    pixels: np.ndarray,
    meta: ImageMeta | None = None,
    *,
    protect: Iterable[str | os.PathLike] = (),
) -> None:
    """Write a linear float image, atomically.

    Parameters
    ----------
    path : str or path-like
        Target file; the extension picks the format: .exr, .hdr, .png,
        .jpg/.jpeg, .tif/.tiff.
    pixels : (H, W, C) or (H, W) ndarray of float16, float32 or float64
        Scene-linear, row 0 at the top, C in 1..4 (grey, grey + alpha, RGB,
        RGBA). Not modified.
    meta : ImageMeta, optional
        How the source was stored (from `read_image`); picks the pixel type
        and, for 16-bit PNG, the colour space. See Notes.
    protect : iterable of path-like, keyword-only
        Files that must not be overwritten (the inputs). A target that is the
        same file, under any spelling or through a symbolic link, is refused.

    Raises
    ------
    TypeError
        If `pixels` is not a float ndarray.
    InvalidCubeError
        If `pixels` has the wrong shape.
    ImageIOError
        If the extension is not supported, the output folder does not exist,
        is not a folder or is not writable, the target is protected, or
        OpenImageIO fails. No partial output and no temporary file remain.

    Notes
    -----
    Storage by format:

    - EXR: ``meta.pixel_type`` if it is 'half' or 'float', else float; linear.
    - HDR (RGBE): linear; grey is repeated to RGB and alpha dropped. RGBE has
      no sign, NaN or Inf: negatives and NaN are written as 0, +Inf and values
      above 1e38 as 1e38.
    - TIFF: float and linear, unless ``meta.pixel_type`` is uint8/uint16.
    - PNG: uint8, or uint16 if ``meta.pixel_type`` is 'uint16'.
    - JPEG: uint8, alpha dropped, quality 98 without chroma subsampling.

    Integer targets get the colour channels sRGB-encoded (`linear_to_srgb`),
    clipped to [0, 1] (NaN to 0) and rounded; alpha is clipped and rounded
    only. A 'linear' `meta` is honoured only for 16-bit PNG: 8-bit linear
    bands badly in the shadows, and a linear integer TIFF cannot be tagged
    as linear, so those are sRGB-encoded too. Files are tagged with
    "oiio:ColorSpace" ('sRGB', 'linear' or 'lin_rec709') so `read_image`
    decodes them back.
    """
    path = os.fspath(path)
    pixels = _check_pixels(pixels)
    _file_format(path)
    _check_target(path, protect)
    tmp = _write_temp(path, pixels, meta)
    _commit([(tmp, path)])


# --------------------------------------------------------------------------- #
# Environments


def _resolve_layout(path: str, layout: str) -> str | None:
    """'faces' for six-file names, the explicit layout, or None (detect from the shape)."""
    check_choice("layout", layout, ("auto",) + LAYOUTS)
    if layout == "auto":
        return "faces" if is_face_path(path) else None
    return layout


def _read_faces(path: str) -> tuple[np.ndarray, ImageMeta, list[tuple[str, np.ndarray]]]:
    paths = face_file_paths(path)
    missing = [p for p in paths if not os.path.isfile(p)]
    if missing:
        raise ImageIOError(
            f"cannot read the six-file cube {path!r}: missing {', '.join(repr(p) for p in missing)} "
            f"(need all of {', '.join(os.path.basename(p) for p in paths)})."
        )
    raws: list[tuple[str, np.ndarray]] = []
    meta = None
    for p in paths:
        img, m = read_image(p)
        height, width, channels = img.shape
        if height != width:
            raise InvalidCubeError(
                f"cube face {p!r} must be square; got {width}x{height} pixels (width x height)."
            )
        if raws:
            ref_path, ref = raws[0]
            if img.shape[:2] != ref.shape[:2]:
                raise InvalidCubeError(
                    f"cube face {p!r} is {width}x{height} pixels but {ref_path!r} is "
                    f"{ref.shape[1]}x{ref.shape[0]}; all six faces must have the same size."
                )
            if channels != ref.shape[2]:
                raise InvalidCubeError(
                    f"cube face {p!r} has {channels} channels but {ref_path!r} has "
                    f"{ref.shape[2]}; all six faces must have the same channels."
                )
        else:
            meta = m
        raws.append((p, img))
    faces = np.stack([img for _, img in raws])
    assert meta is not None
    return faces, dataclasses.replace(meta, layout="faces"), raws


_LAYOUT_SHAPES = {
    "equirect": "an equirect image (W = 2H)",
    "hcross": "a horizontal cross (W = 4N, H = 3N)",
    "vcross": "a vertical cross (W = 3N, H = 4N)",
}


def _load(path: str | os.PathLike, layout: str) -> tuple[np.ndarray, ImageMeta, list[tuple[str, np.ndarray]]]:
    """Environment, meta, and the raw images read with their paths."""
    path = os.fspath(path)
    resolved = _resolve_layout(path, layout)
    if resolved == "faces":
        return _read_faces(path)
    img, meta = read_image(path)
    height, width = img.shape[:2]
    try:
        detected: str | None = detect_layout(height, width)
    except InvalidCubeError as exc:
        if resolved is None:
            raise InvalidCubeError(f"{path!r}: {exc}") from None
        detected = None
    if resolved is not None and resolved != detected:
        found = f"which is {detected!r}" if detected else "which fits no layout"
        raise InvalidCubeError(
            f"{path!r} was given as layout {resolved!r}, which must be {_LAYOUT_SHAPES[resolved]}; "
            f"got {width}x{height} pixels (width x height), {found}."
        )
    env = img if detected == "equirect" else cross_to_cube(img, detected)
    return env, dataclasses.replace(meta, layout=detected), [(path, img)]


def read_environment(path: str | os.PathLike, layout: str = "auto") -> tuple[np.ndarray, ImageMeta]:
    """Read an environment map: an equirect image or a cube.

    Parameters
    ----------
    path : str or path-like
        One image file, or for six face files a pattern with ``{face}`` or the
        name of any one face (``sky_px.exr``), see `layout.face_file_paths`.
    layout : {'auto', 'equirect', 'hcross', 'vcross', 'faces'}
        'auto' reads six files when `path` is such a name, and otherwise
        detects the layout from the image size (`layout.detect_layout`).

    Returns
    -------
    env : (H, W, C) or (6, N, N, C) ndarray of float32
        The equirect image, or the cube faces in `Face` order; scene-linear
        as from `read_image`.
    meta : ImageMeta
        Of the (first) file, with ``layout`` set to the layout read.

    Raises
    ------
    InvalidCubeError
        If the size fits no layout, or not the explicit `layout`; if the six
        faces are not square, or differ in size or channels (naming the file).
    ImageIOError
        If a file is missing (for six files: naming the missing ones) or cannot
        be read.
    """
    env, meta, _ = _load(path, layout)
    return env, meta


def write_environment(
    path: str | os.PathLike,
    pixels: np.ndarray,
    meta: ImageMeta | None,
    layout: str,
    *,
    protect: Iterable[str | os.PathLike] = (),
) -> None:
    """Write an environment map; the inverse of `read_environment`.

    Parameters
    ----------
    path : str or path-like
        Target file, or for 'faces' a six-file name (``sky_{face}.exr`` or
        ``sky_px.exr``).
    pixels : (H, W, C) or (6, N, N, C) ndarray of float
        An equirect image for 'equirect', cube faces for the other layouts.
        Not modified.
    meta : ImageMeta or None
        Storage hints, as for `write_image`.
    layout : {'equirect', 'hcross', 'vcross', 'faces'}
        How to store it.
    protect : iterable of path-like, keyword-only
        Files that must not be overwritten (the inputs).

    Raises
    ------
    TypeError, InvalidCubeError
        For a wrong type or shape of `pixels`, or an unknown `layout`.
    ImageIOError
        As for `write_image`. For 'faces' all six files are written to
        temporary files first and renamed only when all succeeded, so a
        failure leaves no partial set behind.
    """
    path = os.fspath(path)
    check_choice("layout", layout, LAYOUTS)
    pixels = check_float_array("pixels", pixels)
    if layout == "equirect":
        if pixels.ndim != 3 or pixels.shape[1] != 2 * pixels.shape[0]:
            raise InvalidCubeError(
                f"pixels must be an equirect image of shape (H, 2H, C) for layout 'equirect'; got {pixels.shape}."
            )
        write_image(path, pixels, meta, protect=protect)
        return
    if pixels.ndim != 4 or pixels.shape[0] != 6 or pixels.shape[1] != pixels.shape[2]:
        raise InvalidCubeError(
            f"pixels must be cube faces of shape (6, N, N, C) for layout {layout!r}; got {pixels.shape}."
        )
    if layout in CROSS_LAYOUTS:
        write_image(path, cube_to_cross(pixels, layout), meta, protect=protect)
        return
    paths = face_file_paths(path)
    _check_pixels(pixels[0])
    for p in paths:
        _file_format(p)
        _check_target(p, protect)
    pairs: list[tuple[str, str]] = []
    try:
        for f, p in enumerate(paths):
            pairs.append((_write_temp(p, pixels[f], meta), p))
    except BaseException:
        for tmp, _ in pairs:
            _remove_quietly(tmp)
        raise
    _commit(pairs)


# --------------------------------------------------------------------------- #
# Information


@dataclass(frozen=True)
class ImageInfo:
    """What `image_info` found in an environment file.

    Attributes
    ----------
    path : str
        The path as given.
    layout : str
        'equirect', 'hcross', 'vcross' or 'faces'.
    width, height : int
        Of the file in pixels (of one face file for 'faces').
    face_size : int or None
        N, the cube's face size; None for an equirect.
    channels : int
        Channels in the file.
    pixel_type, colorspace : str
        The file's storage type and colour space (`ImageMeta`).
    min, max, mean : float or None
        Of the finite linear values of the colour channels; None if there are none.
    dynamic_range : float or None
        ``max`` over the smallest positive finite colour value; None without a positive value.
    nonfinite : int
        NaN/Inf values in any channel. Empty cells of a cross are ignored.
    first_nonfinite : (int, int) or None
        (row, col) in the file of the first pixel, in reading order, with a NaN/Inf value.
    first_nonfinite_file : str or None
        The file it is in (one of the six for 'faces').
    """

    path: str
    layout: str
    width: int
    height: int
    face_size: int | None
    channels: int
    pixel_type: str
    colorspace: str
    min: float | None
    max: float | None
    mean: float | None
    dynamic_range: float | None
    nonfinite: int
    first_nonfinite: tuple[int, int] | None
    first_nonfinite_file: str | None


def image_info(path: str | os.PathLike, layout: str = "auto") -> ImageInfo:
    """Size, storage and value statistics of an environment file.

    Parameters
    ----------
    path : str or path-like
        As for `read_environment`.
    layout : {'auto', 'equirect', 'hcross', 'vcross', 'faces'}
        As for `read_environment`.

    Returns
    -------
    ImageInfo
        The file's size and storage, and its colour channels' statistics.

    Raises
    ------
    InvalidCubeError, ImageIOError
        As for `read_environment`.
    """
    env, meta, raws = _load(path, layout)
    n = None if meta.layout == "equirect" else int(env.shape[1])
    channels = int(env.shape[-1])
    # grey + alpha is how OpenImageIO (and `write_image`) name two channels
    colour = _colour_channels(channels, ("Y", "A") if channels == 2 else ())

    nonfinite = 0
    first: tuple[int, int] | None = None
    first_file: str | None = None
    colour_values = []
    for file_path, img in raws:
        if meta.layout in CROSS_LAYOUTS:
            mask = cube_to_cross(np.ones((6, n, n, 1), dtype=bool), meta.layout)[..., 0]
        else:
            mask = np.ones(img.shape[:2], dtype=bool)
        bad = ~np.isfinite(img) & mask[..., None]
        nonfinite += int(bad.sum())
        if first is None and bad.any():
            row, col = np.argwhere(bad.any(axis=-1))[0]
            first, first_file = (int(row), int(col)), file_path
        colour_values.append(img[mask][:, colour].ravel())
    values = np.concatenate(colour_values).astype(np.float64)
    finite = values[np.isfinite(values)]
    positive = finite[finite > 0]
    vmax = float(finite.max()) if finite.size else None
    height, width = raws[0][1].shape[:2]
    return ImageInfo(
        path=os.fspath(path),
        layout=meta.layout,
        width=int(width),
        height=int(height),
        face_size=n,
        channels=channels,
        pixel_type=meta.pixel_type,
        colorspace=meta.colorspace,
        min=float(finite.min()) if finite.size else None,
        max=vmax,
        mean=float(finite.mean()) if finite.size else None,
        dynamic_range=(vmax / float(positive.min())) if positive.size and vmax is not None else None,
        nonfinite=nonfinite,
        first_nonfinite=first,
        first_nonfinite_file=first_file,
    )


def tonemap_preview(img: np.ndarray) -> np.ndarray:
    """Display-referred preview of a linear HDR image (linear values in [0, 1]).

    Exposure puts the median luminance at 0.18, then Reinhard x / (1 + x); the
    PNG writer applies the sRGB encoding.

    Parameters
    ----------
    img : (H, W, C) ndarray of float, C >= 3 (the first three are RGB)

    Returns
    -------
    (H, W, 3) ndarray of float32 in [0, 1]
    """
    rgb = np.maximum(np.nan_to_num(img[..., :3].astype(np.float64)), 0.0)
    luminance = rgb @ np.array([0.2126, 0.7152, 0.0722])
    median = float(np.median(luminance))
    scaled = rgb * (0.18 / median if median > 0 else 1.0)
    return (scaled / (1.0 + scaled)).astype(np.float32)
