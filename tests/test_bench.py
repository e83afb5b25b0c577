"""The benchmark's extrapolation from samples (`bench._sampled_seconds`) on fake timings, and its Table 1."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cubefilt_core.tools import bench


def _cube(n: int) -> np.ndarray:
    """A (6, n, n, 3) cube that takes no memory: the sampler reads only its shape."""
    return np.broadcast_to(np.zeros(1, dtype=np.float32), (6, n, n, 3))


def _fake(monkeypatch, seconds) -> list[int]:
    """Replace the timer by seconds(texels); returns the texel counts it was asked for, in order."""
    asked: list[int] = []

    def timed(faces, alpha, method, options, where=None):
        asked.append(int(where.sum()))
        return None, seconds(int(where.sum()), len(asked))

    monkeypatch.setattr(bench, "_timed", timed)
    return asked


def test_a_per_texel_cost_is_extrapolated_from_the_setup_and_the_rate(monkeypatch):
    # 2 s of setup plus 1 microsecond per texel: the samples agree at once
    asked = _fake(monkeypatch, lambda texels, call: 2.0 + 1e-6 * texels)
    found = bench._sampled_seconds(_cube(2048), 15.0, "block", {})
    assert asked == [1, 16 * 256, 16 * 256]
    assert found.agreed and found.texels == 16 * 256 and found.setup == pytest.approx(2.0 + 1e-6)
    assert found.seconds == pytest.approx(2.0 + 1e-6 * 6 * 2048 * 2048, rel=1e-9)


def test_samples_that_disagree_grow_until_they_agree(monkeypatch):
    # the second sample of each pair carries 0.05 s of noise: 61 % of the work of 4096 texels, 15 % of 16384
    # (within the 20 % the rule asks for)
    def seconds(texels, call):
        return 1.0 + 2e-5 * texels + (0.05 if call % 2 == 1 and call > 1 else 0.0)

    asked = _fake(monkeypatch, seconds)
    found = bench._sampled_seconds(_cube(1024), 15.0, "angular", {})
    assert asked == [1, 4096, 4096, 16384, 16384]
    assert found.agreed and found.texels == 16384 and found.samples[1] - found.samples[0] == pytest.approx(0.05)
    rate = 2e-5 + 0.025 / (16384 - 1)
    assert found.seconds == pytest.approx(found.setup + rate * (6 * 1024 * 1024 - 1))


def test_samples_that_never_agree_stop_at_a_quarter_of_the_cube_and_say_so(monkeypatch):
    _fake(monkeypatch, lambda texels, call: 1.0 + (3e-5 if call % 2 else 1e-5) * texels)
    found = bench._sampled_seconds(_cube(256), 15.0, "angular", {})
    assert not found.agreed and found.texels * 4 > 6 * 256 * 256 // 4
    assert "NOT within 20 %" in found.describe()


def test_whole_up_to_runs_whole_and_compares_block_with_angular(monkeypatch):
    def never(*args, **kwargs):
        raise AssertionError("a cube up to whole_up_to is never sampled")

    monkeypatch.setattr(bench, "_sampled_seconds", never)
    img = np.random.default_rng(0).random((32, 64, 3)).astype(np.float32)
    rows = bench.run_benchmark({"noise": img}, [(16, 40.0)], samples=30, budget_s=0.0, whole_up_to=16,
                               settings=bench.TABLE1_SETTINGS, log=lambda line: None)
    assert [r.method for r in rows] == ["angular", "block", "imitation"]
    assert not any(r.extrapolated for r in rows)
    assert rows[1].equal_to_angular < 1e-12
    assert rows[0].error == pytest.approx(rows[1].error, rel=1e-5)  # the same image, so the same error


def test_table1_sets_ours_beside_the_papers():
    rows = [bench.BenchRow("forest", 1024, 15.0, m, m, s, 1e-3, equal_to_angular=3e-16 if m == "block" else None)
            for m, s in (("angular", 600.0), ("block", 200.0), ("imitation", 2.0))]
    text = bench.table1(rows)
    assert "| 1024 | 15 | 229 | 120 | 3 | 1.91 | 600.0 | 200.0 | 2.0 | 3.00 | 3.0e-16 |" in text
    rows2 = [dataclasses.replace(r, size=2048, seconds=r.seconds * 8) for r in rows]
    assert bench.table1_growth(rows + rows2) == (
        "From N = 1024 to N = 2048 at α = 15 the time grows: БМ 8.0× (the paper's 8.2×), ФУМ 8.0× (the paper's 16.7×).")
