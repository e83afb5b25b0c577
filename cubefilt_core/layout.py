"""Environment-map layouts: cube faces <-> cross images, face-file names.

A cube is ``faces[f, row, col, channel]``, shape (6, N, N, C), faces in OpenGL
order +X, -X, +Y, -Y, +Z, -Z with the orientation of `cubefilt_core.geometry`.
On disk an environment is one of `LAYOUTS`:

``'equirect'``
    one (H, W, C) image with W == 2 H (Blender's world mapping).
``'hcross'``
    one horizontal cross, H = 3 N, W = 4 N, cells of N x N texels::

        .   +Y  .   .
        -X  +Z  +X  -Z
        .   -Y  .   .

``'vcross'``
    one vertical cross, H = 4 N, W = 3 N; -Z is turned by 180 degrees
    (``np.rot90(face, 2)``) so that it joins -Y along their shared edge::

        .   +Y  .
        -X  +Z  +X
        .   -Y  .
        .  -Z*  .

``'faces'``
    six square files ``name_px.ext``, ``name_nx.ext``, ... (`face_file_paths`).

Every other face is stored as-is (row 0 of the face is the top row of its cell).
With the face directions of `cubefilt_core.geometry` both crosses are seamless: pixels that touch
in the cross are neighbours on the sphere. Empty cells ('.') hold 0.
"""

from __future__ import annotations

import os

import numpy as np

from .errors import InvalidCubeError
from .geometry import FACE_SUFFIXES

__all__ = [
    "LAYOUTS",
    "CROSS_LAYOUTS",
    "CROSS_CELLS",
    "detect_layout",
    "cube_to_cross",
    "cross_to_cube",
    "face_file_paths",
]

#: Names of the supported on-disk layouts.
LAYOUTS: tuple[str, ...] = ("equirect", "hcross", "vcross", "faces")

#: The layouts stored as one cross image.
CROSS_LAYOUTS: tuple[str, ...] = ("hcross", "vcross")

#: The cells (row, col, quarter turns) of +X, -X, +Y, -Y and +Z, the same in both crosses: -X, +Z
#: and +X in row 1, +Y above +Z and -Y below it.
_SHARED_CELLS: tuple[tuple[int, int, int], ...] = ((1, 2, 0), (1, 0, 0), (0, 1, 0), (2, 1, 0), (1, 1, 0))

#: For each cross layout: grid size (rows, cols) in cells, and for each face in
#: `Face` order its cell (row, col) and the number of quarter turns passed to
#: ``np.rot90`` when the face is placed in the cross.
CROSS_CELLS: dict[str, tuple[tuple[int, int], tuple[tuple[int, int, int], ...]]] = {
    "hcross": ((3, 4), _SHARED_CELLS + ((1, 3, 0),)),  # -Z right of +X
    "vcross": ((4, 3), _SHARED_CELLS + ((3, 1, 2),)),  # -Z below -Y, turned by 180 degrees
}

_ALLOWED_SHAPES = (
    "2:1 equirect (W = 2H), 4:3 horizontal cross (W = 4N, H = 3N), "
    "3:4 vertical cross (W = 3N, H = 4N), or six face files name_{px,nx,py,ny,pz,nz}.ext"
)


def _shape_error(height: int, width: int, what: str = "a supported environment layout") -> InvalidCubeError:
    return InvalidCubeError(
        f"image of {width}x{height} pixels (width x height) is not {what}; "
        f"allowed: {_ALLOWED_SHAPES}."
    )


def detect_layout(height: int, width: int) -> str:
    """Layout of a single environment image from its size.

    Parameters
    ----------
    height, width : int
        Image size in pixels.

    Returns
    -------
    str
        ``'equirect'`` for W == 2 H, ``'hcross'`` for W = 4 N, H = 3 N,
        ``'vcross'`` for W = 3 N, H = 4 N.

    Raises
    ------
    InvalidCubeError
        For any other size; the message names the size and the allowed aspect
        ratios.

    Examples
    --------
    >>> detect_layout(512, 1024), detect_layout(768, 1024), detect_layout(1024, 768)
    ('equirect', 'hcross', 'vcross')
    """
    height, width = int(height), int(width)
    if height >= 1 and width >= 1:
        if width == 2 * height:
            return "equirect"
        if 3 * width == 4 * height:
            return "hcross"
        if 4 * width == 3 * height:
            return "vcross"
    raise _shape_error(height, width)


def _check_cross_layout(layout: object) -> str:
    if not isinstance(layout, str) or layout not in CROSS_LAYOUTS:
        raise InvalidCubeError(f"layout must be 'hcross' or 'vcross'; got {layout!r}.")
    return layout


def cube_to_cross(faces: np.ndarray, layout: str = "hcross") -> np.ndarray:
    """Assemble the six faces into one cross image.

    Parameters
    ----------
    faces : (6, N, N, C) ndarray
        Cube faces in `Face` order (any dtype).
    layout : {'hcross', 'vcross'}
        Horizontal (3N x 4N) or vertical (4N x 3N) cross, see the module
        docstring.

    Returns
    -------
    (3N, 4N, C) or (4N, 3N, C) ndarray, dtype of `faces`
        A new array; empty cells are 0.

    Raises
    ------
    TypeError
        If `faces` is not an ndarray.
    InvalidCubeError
        If `faces` is not (6, N, N, C) or `layout` is unknown.

    Notes
    -----
    This is the inverse of `cross_to_cube`. Face orientation follows
    `cubefilt_core.geometry`.

    Examples
    --------
    >>> cube_to_cross(np.zeros((6, 8, 8, 3), np.float32)).shape
    (24, 32, 3)
    """
    layout = _check_cross_layout(layout)
    if not isinstance(faces, np.ndarray):
        raise TypeError(f"faces must be a numpy.ndarray; got {type(faces).__name__}.")
    if faces.ndim != 4 or faces.shape[0] != 6 or faces.shape[1] != faces.shape[2] or faces.shape[1] < 1:
        raise InvalidCubeError(f"faces must have shape (6, N, N, C) with N >= 1; got {faces.shape}.")
    n, channels = faces.shape[1], faces.shape[3]
    (rows, cols), cells = CROSS_CELLS[layout]
    out = np.zeros((rows * n, cols * n, channels), dtype=faces.dtype)
    for f, (r, c, turns) in enumerate(cells):
        out[r * n:(r + 1) * n, c * n:(c + 1) * n] = np.rot90(faces[f], turns)
    return out


def cross_to_cube(img: np.ndarray, layout: str = "hcross") -> np.ndarray:
    """Cut a cross image into the six cube faces.

    Parameters
    ----------
    img : (3N, 4N, C) or (4N, 3N, C) ndarray
        Horizontal or vertical cross (any dtype), row 0 at the top.
    layout : {'hcross', 'vcross'}
        Which cross `img` is.

    Returns
    -------
    (6, N, N, C) ndarray, dtype of `img`
        A new array (never a view of `img`), faces in `Face` order.

    Raises
    ------
    TypeError
        If `img` is not an ndarray.
    InvalidCubeError
        If the shape of `img` does not fit `layout` (the message names the
        shape and the allowed aspect ratios), or `layout` is unknown.

    Notes
    -----
    This is the inverse of `cube_to_cross`. Empty cells are ignored.
    """
    layout = _check_cross_layout(layout)
    if not isinstance(img, np.ndarray):
        raise TypeError(f"img must be a numpy.ndarray; got {type(img).__name__}.")
    if img.ndim != 3:
        raise InvalidCubeError(f"img must have shape (H, W, C); got {img.shape}.")
    height, width = img.shape[:2]
    (rows, cols), cells = CROSS_CELLS[layout]
    n = height // rows
    if n < 1 or height != rows * n or width != cols * n:
        name = "a horizontal cross (W = 4N, H = 3N)" if layout == "hcross" else "a vertical cross (W = 3N, H = 4N)"
        raise _shape_error(height, width, name)
    faces = np.empty((6, n, n, img.shape[2]), dtype=img.dtype)
    for f, (r, c, turns) in enumerate(cells):
        faces[f] = np.rot90(img[r * n:(r + 1) * n, c * n:(c + 1) * n], -turns)
    return faces


def face_file_paths(path: str | os.PathLike) -> list[str]:
    """The six file names of a cube stored as one file per face.

    Parameters
    ----------
    path : str or path-like
        Either a pattern containing ``{face}`` (``sky_{face}.exr``), or the
        name of any one face file whose stem ends in ``_px``, ``_nx``, ``_py``,
        ``_ny``, ``_pz`` or ``_nz`` (``sky_px.exr``; upper case ``_PX`` also
        works and is kept).

    Returns
    -------
    list of 6 str
        The paths of +X, -X, +Y, -Y, +Z, -Z (`geometry.FACE_SUFFIXES`).

    Raises
    ------
    InvalidCubeError
        If `path` has neither form.

    Examples
    --------
    >>> face_file_paths("sky_{face}.exr")[:2]
    ['sky_px.exr', 'sky_nx.exr']
    >>> face_file_paths("out/sky_nz.hdr")[4]
    'out/sky_pz.hdr'
    """
    path = os.fspath(path)
    if "{face}" in path:
        return [path.replace("{face}", suffix) for suffix in FACE_SUFFIXES]
    folder, name = os.path.split(path)
    stem, ext = os.path.splitext(name)
    tail = stem[-3:]
    if len(stem) >= 3 and tail[0] == "_" and tail[1:].lower() in FACE_SUFFIXES:
        upper = tail[1:].isupper()
        names = [stem[:-2] + (s.upper() if upper else s) + ext for s in FACE_SUFFIXES]
        return [os.path.join(folder, n) if folder else n for n in names]
    raise InvalidCubeError(
        f"six-file cube path must contain '{{face}}' or name one face file as "
        f"name_{{px,nx,py,ny,pz,nz}}.ext (for example sky_px.exr); got {path!r}."
    )


def is_face_path(path: str | os.PathLike) -> bool:
    """True when `path` looks like a six-file cube name (see `face_file_paths`)."""
    try:
        face_file_paths(path)
    except InvalidCubeError:
        return False
    return True

