"""Latency of the compiled kernel (generous bounds; run with -s to see the measured figures).

Targets of the brief: ≤ 2 µs per evaluation from njit code, ≤ 20 µs for a
scalar call from Python, ≤ 10 ms for a batch of 10 000 points.  The asserts
allow 5x headroom so a loaded CI machine does not fail spuriously.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from arfic.fuzzy import eval_packed, paper_impedance_system


@njit(cache=True)
def _loop(packed, xs, out):
    x = np.empty(2)
    acc = 0.0
    for n in range(xs.shape[0]):
        x[0] = xs[n, 0]
        x[1] = xs[n, 1]
        eval_packed(packed, x, out)
        acc += out[0]
    return acc


def _best(f, repeat: int = 5) -> float:
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t)
    return best


def test_latency() -> None:
    s = paper_impedance_system()
    p = s.pack()
    rng = np.random.default_rng(0)
    xs = rng.random((50_000, 2))
    out = np.empty(2)
    _loop(p, xs[:5], out)
    njit_us = _best(lambda: _loop(p, xs, out)) / xs.shape[0] * 1e6
    x1 = np.array([0.3, 0.7])
    eval_packed(p, x1, out)
    py_us = _best(lambda: [eval_packed(p, x1, out) for _ in range(2000)]) / 2000 * 1e6
    s.evaluate(0.3, 0.7)
    api_us = _best(lambda: [s.evaluate(0.3, 0.7) for _ in range(2000)]) / 2000 * 1e6
    v, f = rng.random(10_000), rng.random(10_000)
    s.evaluate(v, f)
    batch_ms = _best(lambda: s.evaluate(v, f), 10) * 1e3
    print(f"\nnjit eval_packed: {njit_us:.3f} us/eval; Python eval_packed: {py_us:.2f} us; "
          f"MamdaniSystem.evaluate scalar: {api_us:.2f} us; 10k batch: {batch_ms:.2f} ms")
    assert njit_us < 10.0 and py_us < 100.0 and api_us < 100.0 and batch_ms < 50.0
