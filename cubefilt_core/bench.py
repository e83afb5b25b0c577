"""Benchmarks: wall time of each method on a real HDRI, as a markdown table.

Timings on a shared machine are noisy: compare methods as ratios within one
run, and quote the machine (`machine_description`).
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numpy as np

from .blur import blur_cube
from .resample import equirect_to_cube

__all__ = ["EXAMPLE_HDRI", "machine_description", "time_methods", "timing_table"]

#: The bundled example: Blender's CC0 "forest" studio HDRI, 1024 x 512.
EXAMPLE_HDRI = Path(__file__).parent / "data" / "forest.exr"


def machine_description() -> str:
    """One line naming the CPU, core count and Python/NumPy versions."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, NumPy {np.__version__}"


def time_methods(
    img: np.ndarray,
    sizes: list[int],
    alphas: list[float],
    methods: list[str],
    repeats: int = 1,
) -> list[dict]:
    """Time `blur_cube` for every (size, alpha, method) on cubes made from `img`.

    Parameters
    ----------
    img : (H, W, C) ndarray of float
        Equirect source; each size gets its own cube via `equirect_to_cube`.
    sizes : list of int
        Face sizes N.
    alphas : list of float
        Full cone angles in degrees.
    methods : list of str
        Method names (`METHODS`).
    repeats : int
        Runs per configuration; the fastest is kept.

    Returns
    -------
    list of dict
        One row per run: size, alpha, method, seconds (best of `repeats`), and
        h1_share for the block method.
    """
    rows = []
    for n in sizes:
        faces = equirect_to_cube(img, n).astype(np.float32)
        for alpha in alphas:
            for method in methods:
                best = float("inf")
                info = None
                for _ in range(repeats):
                    start = time.perf_counter()
                    _, info = blur_cube(faces, alpha, method, return_info=True)
                    best = min(best, time.perf_counter() - start)
                rows.append(
                    {
                        "size": n,
                        "alpha": alpha,
                        "method": method,
                        "seconds": best,
                        "h1_share": info.stats.get("h1_share") if info else None,
                    }
                )
    return rows


def timing_table(rows: list[dict]) -> str:
    """Markdown table of `time_methods` rows: one line per (size, alpha).

    Columns: seconds per method for the whole cube (6 faces), and each method's
    time relative to "angular" where that was run.
    """
    methods = list(dict.fromkeys(r["method"] for r in rows))
    keys = list(dict.fromkeys((r["size"], r["alpha"]) for r in rows))
    by_key = {(r["size"], r["alpha"], r["method"]): r for r in rows}
    header = "| face N | α (deg) | " + " | ".join(f"{m} (s)" for m in methods)
    header += " | block H1 share |" if "block" in methods else " |"
    lines = [header, "|" + "---|" * (header.count("|") - 1)]
    for n, alpha in keys:
        ref = by_key.get((n, alpha, "angular"))
        cells = []
        for m in methods:
            r = by_key[(n, alpha, m)]
            cell = f"{r['seconds']:.2f}"
            if ref is not None and m != "angular":
                cell += f" ({r['seconds'] / ref['seconds']:.2g}×)"
            cells.append(cell)
        line = f"| {n} | {alpha:g} | " + " | ".join(cells)
        if "block" in methods:
            line += f" | {by_key[(n, alpha, 'block')]['h1_share']:.3f} |"
        else:
            line += " |"
        lines.append(line)
    return "\n".join(lines)
