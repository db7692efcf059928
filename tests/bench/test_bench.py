"""`arfic bench` runs (size "tiny") and returns every stable JSON key with a finite number.

A smoke test of the benchmark, not a benchmark: no timing is asserted.
"""

from __future__ import annotations

import json
import math

import pytest

pytest.importorskip("skfuzzy")
pytest.importorskip("simpful")

from benchmarks import exact_centroid, format_table, run_benchmarks  # noqa: E402

KEYS = [
    "closed_loop.realtime_factor",
    "closed_loop.speedup_vs_solve_ivp",
    "closed_loop.max_velocity_error",
    "closed_loop.solve_ivp_max_velocity_error",
    *[f"controller_step_us.{c}.{p}" for c in ("pid", "arc", "arfic") for p in ("p50", "p99", "p999")],
    "fuzzy.arfic_us",
    "fuzzy.skfuzzy_us",
    "fuzzy.speedup_vs_skfuzzy",
    "fuzzy.arfic_max_error",
    "fuzzy.skfuzzy_max_error",
    "fuzzy.arfic_njit_us",
    "fuzzy.arfic_batch_10k_ms",
    "sweep.runs_per_s",
    "loop.numba_us_per_period",
    "loop.c_us_per_period",
    "loop.physics_off_us_per_period",
    "loop.numba_over_c",
    *[f"loop.lanes.{n}.gain" for n in ("8", "32", "128")],
    "sweep.point_cost.overhead",
    "sweep.mc_200_vs_loops",
    "sweep.fixed_cost_s",
    "sweep.tune.vs_loops",
    "sweep.tune.cpu_vs_loops",
    *[
        f"export_c.{c}.{k}_{p}_ns"
        for c in ("pid", "arc", "arfic")
        for k in ("c", "numba_loop", "numba_python")
        for p in ("p50", "p99")
    ],
]


def _get(d, dotted):
    for k in dotted.split("."):
        d = d[k]
    return d


@pytest.fixture(scope="module")
def tiny():
    return run_benchmarks(size="tiny", progress=False)


def test_tiny_has_every_key_finite(tiny):
    res = tiny
    for key in KEYS:
        v = _get(res, key)
        assert isinstance(v, (int, float)) and not isinstance(v, bool), key
        assert math.isfinite(v), key
    m = res["machine"]
    assert m["cores"] >= 1 and m["cpu_model"] and m["python"] and m["versions"]["numpy"]
    json.dumps(res)  # plain data


def test_table_has_target_column(tiny):
    text = format_table(tiny)
    assert "target" in text and "met" in text and "real-time factor" in text


def test_markdown_names_the_command_commit_and_duration(tiny):
    from benchmarks.table import format_markdown

    md = format_markdown(tiny, "arfic bench --size tiny")
    assert md.startswith("# Benchmark run\n") and "`arfic bench --size tiny`" in md and " UTC, commit " in md
    assert format_table(tiny) in md and format_table(tiny).splitlines()[-1].startswith("ran for ")


def test_exact_centroid_known_value():
    from arfic.fuzzy import paper_impedance_system

    s = paper_impedance_system()
    m, b = exact_centroid(s, (0.0, 0.0))
    assert m == pytest.approx(17 / 18, abs=1e-15) and b == pytest.approx(1 / 18, abs=1e-15)
