"""Benchmarks of the cube methods: wall time and accuracy on real HDRIs, and the paper's Table 1 beside ours.

`run_benchmark` measures the cube methods on cube maps (relative L1 against
the brute-force continuous cap integral of `cubefilt_core.tools.brute_force`,
on a random sample of texels), timing a whole run or, where that would take
too long, extrapolating from samples that agree (`_sampled_seconds`).
`error_table`, `table1` and `plot_time_vs_error` report it; the equirect
engine's bench is `cubefilt_core.tools.bench_equirect`. Timings on a shared
machine are noisy: compare methods as ratios within one run, and quote the
machine (`machine_description`).
"""

from __future__ import annotations

import dataclasses
import os
import platform
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..blur import blur_cube
from ..metrics import relative_l1, sample_texels
from ..resample import equirect_to_cube
from .brute_force import continuous_cap_mean

__all__ = [
    "BenchRow",
    "Extrapolation",
    "PAPER_TABLE1",
    "TABLE1_SETTINGS",
    "machine_description",
    "run_benchmark",
    "error_table",
    "plot_time_vs_error",
    "table1",
    "table1_growth",
    "table1_samples",
]

#: The paper's Table 1: (face size, alpha) -> seconds per face for ФУМ, БМ, ИР
#: on an Intel i7-3630QM.
PAPER_TABLE1: dict[tuple[int, float], tuple[float, float, float]] = {
    (512, 15.0): (14, 16, 0.5),
    (512, 25.0): (37, 27, 0.6),
    (1024, 10.0): (97, 69, 2.5),
    (1024, 15.0): (229, 120, 3),
    (1024, 25.0): (668, 218, 4),
    (2048, 10.0): (1625, 537, 17),
    (2048, 15.0): (3817, 982, 22),
}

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


#: Method settings the benchmark runs: (label, method, options).
BENCH_SETTINGS: tuple[tuple[str, str, dict], ...] = (
    ("angular", "angular", {}),
    ("block", "block", {}),
    ("imitation", "imitation", {}),
    ("exact subrows=1", "exact", {"subrows": 1}),
    ("exact", "exact", {}),
    ("auto tol=0.02", "auto", {"tolerance": 0.02}),
    ("auto tol=0.005", "auto", {"tolerance": 0.005}),
)

#: The paper's three methods, as its Table 1 compares them (`cubefilt bench --table1`).
TABLE1_SETTINGS: tuple[tuple[str, str, dict], ...] = (
    ("angular", "angular", {}),
    ("block", "block", {}),
    ("imitation", "imitation", {}),
)

#: Methods whose cost is per output texel, so a `where` sample can be timed and
#: extrapolated when a full run would be too slow.
_SAMPLEABLE = ("angular", "block", "exact")


def _timed(faces: np.ndarray, alpha: float, method: str, options: dict, where=None) -> tuple[np.ndarray, float]:
    start = time.perf_counter()
    out = blur_cube(faces, alpha, method, where=where, **options)
    return out, time.perf_counter() - start


def run_benchmark(
    images: dict[str, np.ndarray],
    configs: list[tuple[int, float]],
    *,
    samples: int = 300,
    subsamples: int | None = None,
    budget_s: float = 60.0,
    whole_up_to: int = 0,
    settings: tuple = BENCH_SETTINGS,
    log=print,
) -> list[BenchRow]:
    """Time and error of every method setting on every (image, face size, alpha).

    Parameters
    ----------
    images : dict of name -> (H, W, C) ndarray
        Equirect sources; each (N, alpha) gets a float32 cube via `equirect_to_cube`.
    configs : list of (N, alpha_deg)
    samples : int
        Random texels (fixed seed) the error is measured on.
    subsamples : int, optional
        Sub-texels per axis of the reference in texels the cap's edge cuts;
        default 64 for N <= 128, 32 for N <= 512, 16 above.
    budget_s : float
        A per-texel method whose whole run is predicted (`_sampled_seconds`) to
        take longer is not run whole: its time is the extrapolation, its values
        are computed on the check texels alone.
    whole_up_to : int
        Cubes up to this face size run whole whatever the prediction.
    settings : tuple of (label, method, options)
    log : callable
        Receives one line of progress per run.

    Returns
    -------
    list of BenchRow
        One per (image, configuration, setting), with ``equal_to_angular`` for "block".
    """
    rows = []
    for name, img in images.items():
        for n, alpha in configs:
            faces = equirect_to_cube(img, n).astype(np.float32)
            check = sample_texels(n, samples, seed=1)
            dirs = np.broadcast_to(_face_dirs(n), (6, n, n, 3))[check]
            start = time.perf_counter()
            # sub-texel centre counting errs ~ (sub-texel / cap radius): finer for small N
            k = subsamples or (64 if n <= 128 else 32 if n <= 512 else 16)
            reference = continuous_cap_mean(faces, alpha, dirs, k)
            log(f"{name} N={n} alpha={alpha:g}: reference ({k}x{k} sub-texels) on {int(check.sum())} texels "
                f"in {time.perf_counter() - start:.1f} s")
            omega = np.broadcast_to(_omega(n), (6, n, n))[check]
            angular_values = None
            for label, method, options in settings:
                extrapolation = None
                if method in _SAMPLEABLE and n > whole_up_to:
                    extrapolation = _sampled_seconds(faces, alpha, method, options)
                    if extrapolation.seconds <= budget_s:
                        extrapolation = None
                if extrapolation is not None:
                    values = _timed(faces, alpha, method, options, where=check)[0][check]
                    seconds = extrapolation.seconds
                else:
                    out, seconds = _timed(faces, alpha, method, options)
                    values = out[check]
                    del out
                row = BenchRow(name, n, alpha, label, method, seconds, relative_l1(values, reference, omega),
                               extrapolation is not None, extrapolation)
                if method in ("angular", "block"):  # ФУМ and БМ on the check texels in float64, to compare
                    double = _timed(faces.astype(np.float64), alpha, method, options, where=check)[0][check]
                    if method == "angular":
                        angular_values = double
                    elif angular_values is not None:
                        row = dataclasses.replace(row, equal_to_angular=float(
                            np.abs(double - angular_values).max() / np.abs(angular_values).max()))
                rows.append(row)
                how = f" (extrapolated: {extrapolation.describe()})" if extrapolation is not None else ""
                log(f"  {label:16s} {seconds:9.2f} s  rel L1 {row.error:.2e}{how}")
    return rows


#: Two samples' per-texel costs must agree this closely (relative to their mean) for an extrapolation.
SAMPLE_AGREEMENT = 0.2


class Extrapolation(NamedTuple):
    """A per-texel method's whole-cube seconds, extrapolated from two samples of random 16 x 16 blocks.

    seconds = setup + (mean cost per texel of the two samples) x the other texels.
    `setup` is the run with one texel to compute; `samples` the two samples'
    seconds, each over `texels` texels; `agreed` whether their per-texel
    costs (after the setup) agree within `SAMPLE_AGREEMENT`.
    """

    seconds: float
    setup: float
    texels: int
    samples: tuple[float, float]
    agreed: bool

    def describe(self) -> str:
        """One line: the samples' figures, for the bench's tables."""
        rates = [max(t - self.setup, 0.0) / (self.texels - 1) * 1e6 for t in self.samples]
        return (f"setup {self.setup:.2f} s; two samples of {self.texels} texels: {self.samples[0]:.2f} s and "
                f"{self.samples[1]:.2f} s ({rates[0]:.3g} and {rates[1]:.3g} µs a texel"
                f"{'' if self.agreed else ', NOT within 20 %'})")


@dataclasses.dataclass(frozen=True)
class BenchRow:
    """One setting's time and error on one (image, size, alpha): a row of the bench's tables and plot.

    Attributes
    ----------
    image, label, method : str
        The source's name, the setting's label and the method it runs.
    size : int
        Face size N (cube rows) or width (``grid="equirect"``).
    alpha : float
        Full cone angle, degrees.
    seconds : float
        Wall time of the whole blur (or its `extrapolation`).
    error : float
        Relative L1 against the continuous reference on the check texels.
    extrapolated : bool
        Whether `seconds` is extrapolated from samples.
    extrapolation : Extrapolation or None
        The samples behind an extrapolated cube row.
    grid : str
        "cube" or "equirect".
    equal_to_angular : float or None
        For "block": its largest difference from "angular" on the check texels (both in float64),
        relative to the largest value.
    """

    image: str
    size: int
    alpha: float
    label: str
    method: str
    seconds: float
    error: float
    extrapolated: bool = False
    extrapolation: Extrapolation | None = None
    grid: str = "cube"
    equal_to_angular: float | None = None


def _sampled_seconds(faces: np.ndarray, alpha: float, method: str, options: dict, blocks: int = 16,
                     ) -> Extrapolation:
    """The whole cube's seconds for a per-texel method, from samples that agree (`Extrapolation`).

    Two independent samples of `blocks` random 16 x 16 blocks are timed and
    their costs per texel, less the setup (one texel's run), compared; while
    they differ by more than `SAMPLE_AGREEMENT` the samples grow fourfold,
    up to a quarter of the cube each. So a sample whose time is mostly setup
    or noise (small samples, timing noise on a shared machine) is never
    extrapolated from.
    """
    n = faces.shape[1]
    total = 6 * n * n
    one = np.zeros((6, n, n), dtype=bool)
    one[0, 0, 0] = True
    setup = _timed(faces, alpha, method, options, where=one)[1]
    round_ = 0
    while True:
        first = _random_blocks(n, blocks, seed=10 + 2 * round_)
        second = _random_blocks(n, blocks, seed=11 + 2 * round_)
        texels = int(first.sum())
        times = (_timed(faces, alpha, method, options, where=first)[1],
                 _timed(faces, alpha, method, options, where=second)[1])
        rates = [max(t - setup, 0.0) / (texels - 1) for t in times]  # the setup run computed one texel
        mean = 0.5 * (rates[0] + rates[1])
        agreed = abs(rates[0] - rates[1]) <= SAMPLE_AGREEMENT * mean and mean > 0
        if agreed or 4 * texels > total // 4:
            return Extrapolation(setup + mean * (total - 1), setup, texels, times, agreed)
        blocks *= 4
        round_ += 1


def _random_blocks(n: int, count: int, seed: int, size: int = 16) -> np.ndarray:
    """Mask of `count` random aligned size x size blocks of a face-size-n cube (fewer if small)."""
    per_face = -(-n // size)
    total = 6 * per_face * per_face
    picks = np.random.default_rng(seed).choice(total, size=min(count, total), replace=False)
    mask = np.zeros((6, per_face * size, per_face * size), dtype=bool)
    f, rest = np.divmod(picks, per_face * per_face)
    by, bx = np.divmod(rest, per_face)
    for face, y, x in zip(f, by, bx):
        mask[face, y * size : (y + 1) * size, x * size : (x + 1) * size] = True
    return mask[:, :n, :n]


def _face_dirs(n: int) -> np.ndarray:
    from ..geometry import face_directions

    return face_directions(n)


def _omega(n: int) -> np.ndarray:
    from ..geometry import texel_solid_angles

    return texel_solid_angles(n)


def error_table(rows: list[BenchRow]) -> str:
    """Markdown table of `run_benchmark` rows, with the paper's Table 1 beside it.

    Times are for the whole cube (6 faces); "≈" marks a time extrapolated from
    a sample of texels. The paper's column gives its seconds per face × 6.
    """
    lines = [
        "| image | N | α | method | seconds | speed-up vs angular | rel. L1 error | paper (6 faces, s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    angular = {(r.image, r.size, r.alpha): r.seconds for r in rows if r.method == "angular"}
    paper_column = {"angular": 0, "block": 1, "imitation": 2}
    for r in rows:
        key = (r.image, r.size, r.alpha)
        ratio = angular.get(key, float("nan")) / r.seconds if r.seconds > 0 else float("inf")
        paper = PAPER_TABLE1.get((r.size, float(r.alpha)))
        paper_cell = f"{6 * paper[paper_column[r.method]]:g}" if paper and r.method in paper_column else ""
        mark = "≈" if r.extrapolated else ""
        lines.append(
            f"| {r.image} | {r.size} | {r.alpha:g} | {r.label} | {mark}{r.seconds:.2f} | "
            f"{ratio:.2g} | {r.error:.2e} | {paper_cell} |"
        )
    return "\n".join(lines)


def table1(rows: list[BenchRow]) -> str:
    """Markdown: the paper's Table 1 beside ours (rows of `run_benchmark` with `TABLE1_SETTINGS`).

    The paper's seconds are per face (Intel i7-3630QM), ours for the whole
    cube (6 faces); "≈" marks an extrapolation (`table1_samples` gives its
    samples). The ratio ФУМ / БМ compares the two within each.
    """
    by = {(r.size, r.alpha, r.method): r for r in rows}
    lines = [
        "| N | α | paper ФУМ (1 face, s) | paper БМ | paper ИР | paper ФУМ / БМ | ours ФУМ (6 faces, s) | ours БМ "
        "| ours ИР | ours ФУМ / БМ | БМ against ФУМ (max rel. difference) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n, alpha in dict.fromkeys((r.size, r.alpha) for r in rows):
        paper = PAPER_TABLE1.get((n, float(alpha)))
        cells = [f"{v:g}" for v in paper] + [f"{paper[0] / paper[1]:.2f}"] if paper else ["", "", "", ""]
        ours = [by.get((n, alpha, m)) for m in ("angular", "block", "imitation")]
        times = [("≈" if r.extrapolated else "") + f"{r.seconds:.1f}" if r else "" for r in ours]
        ratio = f"{ours[0].seconds / ours[1].seconds:.2f}" if ours[0] and ours[1] else ""
        equal = f"{ours[1].equal_to_angular:.1e}" if ours[1] and ours[1].equal_to_angular is not None else ""
        lines.append(f"| {n} | {alpha:g} | " + " | ".join(cells + times + [ratio, equal]) + " |")
    return "\n".join(lines)


def table1_samples(rows: list[BenchRow]) -> str:
    """Markdown list of the extrapolated rows' samples (`Extrapolation.describe`); "" if none."""
    return "\n".join(f"- N = {r.size}, α = {r.alpha:g}, {r.label}: ≈ {r.seconds:.1f} s from "
                     f"{r.extrapolation.describe()}" for r in rows if r.extrapolation is not None)


def table1_growth(rows: list[BenchRow], alpha: float = 15.0, sizes: tuple[int, int] = (1024, 2048)) -> str:
    """One sentence: how ФУМ's and БМ's times grow from N = sizes[0] to sizes[1] at `alpha`, ours and the paper's."""
    by = {(r.size, r.alpha, r.method): r.seconds for r in rows}
    parts = []
    for method, column in (("block", 1), ("angular", 0)):
        a, b = by.get((sizes[0], alpha, method)), by.get((sizes[1], alpha, method))
        pa, pb = PAPER_TABLE1.get((sizes[0], alpha)), PAPER_TABLE1.get((sizes[1], alpha))
        if a and b and pa and pb:
            name = "БМ" if method == "block" else "ФУМ"
            parts.append(f"{name} {b / a:.1f}× (the paper's {pb[column] / pa[column]:.1f}×)")
    return (f"From N = {sizes[0]} to N = {sizes[1]} at α = {alpha:g} the time grows: " + ", ".join(parts) + "."
            if parts else "")


def plot_time_vs_error(rows: list[BenchRow], path: str | Path) -> None:
    """Log-log plot of time against error, one panel per (image, grid, size, alpha).

    One marker per method setting (hollow when the time is extrapolated); the
    Pareto front (no other setting both faster and more accurate) is a line.
    Needs matplotlib.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    def key_of(r: BenchRow) -> tuple:
        return r.image, r.grid, r.size, r.alpha

    keys = list(dict.fromkeys(key_of(r) for r in rows))
    cols = min(4, len(keys))
    nrows = -(-len(keys) // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.6 * nrows), squeeze=False)
    labels = list(dict.fromkeys(r.label for r in rows))
    markers = dict(zip(labels, "osD^v<>pX*h"))
    colours = dict(zip(labels, plt.rcParams["axes.prop_cycle"].by_key()["color"] * 2))
    for ax, key in zip(axes.flat, keys):
        sub = [r for r in rows if key_of(r) == key]
        for r in sub:
            ax.scatter(r.seconds, max(r.error, 1e-9), marker=markers[r.label], s=50,
                       facecolors="none" if r.extrapolated else colours[r.label],
                       edgecolors=colours[r.label], label=r.label)
        front = sorted(sub, key=lambda r: r.seconds)
        best, pareto = float("inf"), []
        for r in front:
            if r.error < best:
                best = r.error
                pareto.append(r)
        ax.plot([r.seconds for r in pareto], [max(r.error, 1e-9) for r in pareto], "k--", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        on_grid = key[1] == "equirect"
        where = f"{key[2]} x {key[2] // 2} equirect" if on_grid else f"N = {key[2]}"
        ax.set_title(f"{key[0]}, {where}, α = {key[3]:g}°", fontsize=10)
        ax.set_xlabel("seconds (whole image)" if on_grid else "seconds (whole cube)")
        ax.set_ylabel("relative L1 error")
        ax.grid(True, which="both", alpha=0.3)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    unique: dict = {}
    for ax in axes.flat:
        handles, names = ax.get_legend_handles_labels()
        for name, handle in zip(names, handles):
            unique.setdefault(name, handle)
    fig.legend(unique.values(), unique.keys(), loc="lower center", ncol=min(len(unique), 6), fontsize=9)
    legend_rows = -(-len(unique) // 6)
    fig.tight_layout(rect=(0, (0.3 * legend_rows + 0.15) / fig.get_figheight(), 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
