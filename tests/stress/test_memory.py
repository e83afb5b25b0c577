"""Memory: the peak estimate against tracemalloc, and refusing a job that cannot fit before allocating it."""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core import free_memory, memory
from cubefilt_core.errors import InsufficientMemoryError


def _peak(fn) -> tuple[int, object]:
    """Peak bytes traced during fn() above what was allocated before, and its result."""
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        result = fn()
        return tracemalloc.get_traced_memory()[1] - base, result
    finally:
        tracemalloc.stop()


CASES = [
    ((6, 32, 32, 3), "angular", 10.0),
    ((6, 32, 32, 3), "block", 60.0),
    ((6, 48, 48, 3), "imitation", 180.0),
    ((6, 48, 48, 3), "exact", 30.0),
    ((6, 32, 32, 1), "auto", 60.0),
    ((64, 128, 3), "angular", 15.0),
    ((64, 128, 3), "auto", 30.0),
    ((64, 128, 3), "exact", 30.0),
    ((256, 512, 3), "exact", 5.0),
    ((256, 512, 3), "exact", 120.0),
    ((512, 1024, 3), "auto", 60.0),
]


@pytest.mark.slow
@pytest.mark.parametrize("shape, method, alpha", CASES)
def test_estimate_bounds_the_measured_peak(shape, method, alpha):
    data = np.random.default_rng(0).random(shape).astype(np.float32)
    kw = {"threads": 1} if method in ("exact", "auto") else {}
    entry = cf.blur_cube if len(shape) == 4 else cf.blur_equirect
    measured, (_, info) = _peak(lambda: entry(data, alpha, method, return_info=True, **kw))
    work = info.work_size if len(shape) == 3 and method == "auto" else None
    estimate = memory.estimate_peak_bytes(shape, method, alpha, threads=1, work_size=work)
    print(f"{shape} {method} {alpha}: measured {measured / 1e6:.1f} MB, estimate {estimate / 1e6:.1f} MB")
    assert measured <= estimate <= 2.5 * measured + 32e6


@pytest.mark.slow
def test_a_job_that_cannot_fit_is_refused_before_allocating(monkeypatch):
    faces = np.random.default_rng(1).random((6, 64, 64, 3)).astype(np.float32)
    faces.setflags(write=False)
    need = memory.estimate_peak_bytes(faces.shape, "exact", 30.0)
    monkeypatch.setattr(free_memory, "available_bytes", lambda: need // 2)
    measured, error = _peak(lambda: _raises(lambda: cf.blur_cube(faces, 30.0, "exact")))
    text = str(error)
    assert "blur_cube of a cube of face size 64 with method 'exact' needs about" in text
    assert free_memory.format_bytes(need) in text and free_memory.format_bytes(need // 2) in text
    assert "use method 'auto'" in text and "CUBEFILT_MEMORY_LIMIT=off" in text
    assert measured < 1e6, f"{measured} bytes allocated before refusing"
    assert isinstance(error, MemoryError) and isinstance(error, cf.CubefiltError)
    # enough memory: it runs
    monkeypatch.setattr(free_memory, "available_bytes", lambda: need)
    assert cf.blur_cube(faces, 30.0, "exact", threads=1).shape == faces.shape


def _raises(fn):
    with pytest.raises(InsufficientMemoryError) as caught:
        fn()
    return caught.value


@pytest.mark.parametrize("method", ["exact", "angular", "block", "imitation"])
def test_a_huge_equirect_is_really_refused_without_allocating_it(method):
    # a zero-strided stand-in that costs nothing: 32768 x 16384 RGB float32 (6.4 GB) for the cube methods; the
    # equirect engine needs little beyond its output, so for "exact" 65536 x 32768 (25.8 GB of output alone)
    height = 32768 if method == "exact" else 16384
    big = np.broadcast_to(np.float32(0.5), (height, 2 * height, 3))
    available = free_memory.available_bytes()
    need = memory.estimate_peak_bytes(big.shape, method, 15.0)
    assert available is not None and need > available, (need, available)
    start = time.perf_counter()
    measured, error = _peak(lambda: _raises(lambda: cf.blur_equirect(big, 15.0, method)))
    assert time.perf_counter() - start < 5.0 and measured < 16e6
    assert f"blur_equirect of a {2 * height}x{height} image" in str(error) and "'auto'" in str(error)


def test_auto_of_a_32k_equirect_is_estimated_below_exact():
    exact = memory.estimate_peak_bytes((16384, 32768, 3), "exact", 15.0)
    auto = memory.estimate_peak_bytes((16384, 32768, 3), "auto", 15.0)
    image = 16384 * 32768 * 3 * 4
    # auto works at 2048 x 1024: the output and the halvings dominate; exact adds its chunks' spectra
    assert image < auto < 2 * image < exact


def test_auto_skips_a_refinement_that_would_not_fit(monkeypatch):
    rng = np.random.default_rng(2)
    img = np.full((64, 128, 3), 1e-3, np.float32)
    img[rng.integers(0, 64, 40), rng.integers(0, 128, 40)] = 1e4  # suns: the halved image misses the tolerance
    plan = cf.planner.plan_equirect_blur(128, 120.0, 0.02)
    assert plan.work_size == 64  # the first plan halves once
    first = memory.estimate_peak_bytes(img.shape, "auto", 120.0, tolerance=0.02, work_size=64, threads=1)
    finer = memory.estimate_peak_bytes(img.shape, "auto", 120.0, tolerance=0.02, work_size=128, threads=1)
    assert finer > first
    monkeypatch.setattr(free_memory, "available_bytes", lambda: (first + finer) // 2)
    out, info = cf.blur_equirect(img, 120.0, "auto", tolerance=0.02, threads=1, return_info=True)
    assert info.work_size == 64 and np.isfinite(out).all()
    assert any("refining to 128 x 64 would need about" in n and "not refined" in n for n in info.notes), info.notes
    assert any("exceeds the tolerance" in n for n in info.notes)


def test_available_bytes_override(monkeypatch):
    monkeypatch.setenv(free_memory.MEMORY_LIMIT_ENV, "8G")
    assert free_memory.available_bytes() == 8 << 30
    monkeypatch.setenv(free_memory.MEMORY_LIMIT_ENV, "512m")
    assert free_memory.available_bytes() == 512 << 20
    monkeypatch.setenv(free_memory.MEMORY_LIMIT_ENV, "off")
    assert free_memory.available_bytes() is None
    big = np.broadcast_to(np.float32(0.5), (16384, 32768, 3))
    assert memory.check_blur_memory(big.shape, big.dtype, "exact", 15.0) is None  # no check: no refusal
    monkeypatch.setenv(free_memory.MEMORY_LIMIT_ENV, "lots")
    with pytest.raises(cf.InvalidCubeError, match="CUBEFILT_MEMORY_LIMIT must be a size"):
        free_memory.available_bytes()
    monkeypatch.delenv(free_memory.MEMORY_LIMIT_ENV)
    real = free_memory.available_bytes()
    with open("/proc/meminfo") as handle:
        total = int(next(line for line in handle if line.startswith("MemTotal:")).split()[1]) * 1024
    assert real is not None and 0 < real <= total


def test_estimate_invalid():
    with pytest.raises(cf.InvalidCubeError, match=r"shape must be \(6, N, N, C\) or \(H, W, C\); got \(4, 4\)"):
        memory.estimate_peak_bytes((4, 4), "exact")
    with pytest.raises(cf.InvalidCubeError, match="method must be one of"):
        memory.estimate_peak_bytes((6, 4, 4, 3), "fast")
