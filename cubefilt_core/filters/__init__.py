"""The blur methods, one private module each, behind `cubefilt_core.blur_cube` and `blur_equirect`.

The cube filter interface: every cube filter (`FILTERS`) takes

- ``faces``: a validated float64 cube (6, N, N, C), not modified;
- ``alpha_deg``: the full cone opening angle in degrees, in (0, 180];
- keyword ``where``: a bool (6, N, N) mask of the output texels to compute
  (None: all; the others keep the input's value);
- keyword ``progress``: see `cubefilt_core.progress`;

and returns a new (6, N, N, C) float64 cube.
`equirect_exact_filter` is the exact filter on an equirect's own grid: it
takes a validated (H, W, C) equirect of any float dtype (computing in float64),
``where`` a bool (H, W) mask, and returns the input's dtype;
`equirect_exact_values` evaluates it at single pixels. `profile_filter` runs
the cube's exact filter with a lens profile.

None of them validates its arguments: `cubefilt_core.blur` does, once. Each
module's cost model (``*_peak_bytes``: bytes allocated on top of the input at
the peak) is what `cubefilt_core.memory` adds up.
"""

from __future__ import annotations

from ._angular import angular_filter
from ._angular import peak_bytes as angular_peak_bytes
from ._block import BlockStats, block_filter
from ._block import peak_bytes as block_peak_bytes
from ._equirect import equirect_exact_filter, equirect_exact_values
from ._equirect import peak_bytes as equirect_peak_bytes
from ._exact import exact_filter
from ._exact import peak_bytes as exact_peak_bytes
from ._imitation import imitation_filter
from ._imitation import peak_bytes as imitation_peak_bytes
from ._profile import profile_filter

__all__ = [
    "FILTERS",
    "BlockStats",
    "angular_filter",
    "angular_peak_bytes",
    "block_filter",
    "block_peak_bytes",
    "equirect_exact_filter",
    "equirect_exact_values",
    "equirect_peak_bytes",
    "exact_filter",
    "exact_peak_bytes",
    "imitation_filter",
    "imitation_peak_bytes",
    "profile_filter",
]

#: Method name -> filter function, in the order `METHODS` lists them.
FILTERS = {
    "angular": angular_filter,
    "block": block_filter,
    "imitation": imitation_filter,
    "exact": exact_filter,
}
