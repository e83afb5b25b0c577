"""The blur methods, one private module each, behind `cubefilt_core.blur_cube` and `blur_equirect`.

Every cube filter (`FILTERS`) takes a validated float64 cube (6, N, N, C) and
the full cone angle in degrees, plus keyword ``where`` (bool (6, N, N) mask of
output texels to compute) and ``progress``, and returns a new float64 cube.
`_equirect.equirect_exact_filter` is the exact filter on an equirect's own
grid: it takes a validated (H, W, C) equirect of any float dtype (computing in
float64), ``where`` a bool (H, W) mask, and returns the input's dtype.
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
