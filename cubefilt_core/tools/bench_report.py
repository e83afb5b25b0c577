"""The bench's report, bench.md: the equirect and the cube tables with what their figures mean."""

from __future__ import annotations

from .bench import BenchRow, error_table, machine_description
from .bench_equirect import equirect_table

__all__ = ["bench_report"]


def bench_report(equirect_rows: list[BenchRow], rows: list[BenchRow], samples: int, command: str) -> str:
    """The bench's bench.md: both tables (`equirect_table`, `error_table`) with what their figures mean."""
    return (
        f"Machine: {machine_description()}. Command: {command}.\n\n"
        f"## blur_equirect: the equirect engine and the old cube round trip\n\n"
        f"Time against error of `blur_equirect`, whole image, float32 input (widths above the source's are the\n"
        f"source enlarged, nearest). Error: relative L1 (solid-angle weighted) against the continuous cap mean of\n"
        f"the source equirect (`equirect_exact_values`; tested against an independent brute force to 1e-8) on\n"
        f"{min(samples, 150)} random pixels. Cube round trip: equirect -> cube at N = W / 4 -> the cube engine's\n"
        f"exact -> equirect. ≈: its filter was timed on two samples of texels and extrapolated.\n\n"
        f"{equirect_table(equirect_rows)}\n\n"
        f"## blur_cube: the cube methods\n\n"
        f"Time against error of `blur_cube`, whole cube (6 faces), float32 input. Error: relative L1\n"
        f"(solid-angle weighted) against the brute-force continuous cap integral on {samples} random texels.\n"
        f"≈: too slow to run whole; timed on two samples of texels and extrapolated.\n\n"
        f"{error_table(rows)}\n"
    )
