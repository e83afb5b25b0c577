"""The memory estimate against the measured peak, behind docs/robustness.md ("Memory").

Prints a markdown table: for a set of `blur_cube` and `blur_equirect` calls on
random float32 RGB data (threads=1), the peak allocated above the input as
`tracemalloc` traces it, and `cubefilt_core.memory.estimate_peak_bytes`.

Run: ``.venv/bin/python docs/memory_measure.py``.
"""

from __future__ import annotations

import tracemalloc

import numpy as np

import cubefilt_core as cf
from cubefilt_core.memory import estimate_peak_bytes
from cubefilt_core.tools.bench import machine_description

CALLS = [
    ((6, 64, 64, 3), "angular", 10.0),
    ((6, 64, 64, 3), "block", 60.0),
    ((6, 96, 96, 3), "imitation", 180.0),
    ((6, 96, 96, 3), "exact", 10.0),
    ((512, 1024, 3), "auto", 15.0),
]


def main() -> None:
    print("| call | measured | estimate |")
    print("|---|---|---|")
    for shape, method, alpha in CALLS:
        data = np.random.default_rng(0).random(shape).astype(np.float32)
        blur = cf.blur_cube if len(shape) == 4 else cf.blur_equirect
        tracemalloc.start()
        base = tracemalloc.get_traced_memory()[0]
        _, info = blur(data, alpha, method, threads=1, return_info=True) if method in ("exact", "auto") else \
            blur(data, alpha, method, return_info=True)
        peak = tracemalloc.get_traced_memory()[1] - base
        tracemalloc.stop()
        work = info.work_size if len(shape) == 3 and method == "auto" else None
        estimate = estimate_peak_bytes(shape, method, alpha, threads=1, work_size=work)
        what = (f"blur_cube N={shape[1]}" if len(shape) == 4 else f"blur_equirect {shape[1]}x{shape[0]}")
        print(f"| {what}, α {alpha:g}, {method} | {peak / 1e6:.1f} MB | {estimate / 1e6:.0f} MB |", flush=True)
    print(f"\nfloat32 RGB input, threads=1. Machine: {machine_description()}.")


if __name__ == "__main__":
    main()
