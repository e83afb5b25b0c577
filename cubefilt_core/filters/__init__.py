"""The blur methods, one private module each, behind `cubefilt_core.blur_cube`.

Every filter takes a validated float64 cube (6, N, N, C) and the full cone
angle in degrees, plus keyword ``where`` (bool (6, N, N) mask of output texels
to compute) and ``progress``, and returns a new float64 cube.
"""

from __future__ import annotations

from ._angular import angular_filter
from ._block import block_filter
from ._exact import exact_filter
from ._imitation import imitation_filter

__all__ = ["FILTERS", "angular_filter", "block_filter", "imitation_filter", "exact_filter"]

#: Method name -> filter function, in the order `METHODS` lists them.
FILTERS = {
    "angular": angular_filter,
    "block": block_filter,
    "imitation": imitation_filter,
    "exact": exact_filter,
}
