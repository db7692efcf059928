"""The real-time benchmark's quick variant: it runs and reports every figure (no timing asserted)."""

import math
from benchmarks.realtime import bench_realtime, format_rows, realtime_targets


def test_realtime_bench_tiny_no_rt():
    r = bench_realtime("tiny", modes=("no_rt",))
    m = r["no_rt"]["median"]
    assert r["periods"] == 500 and len(r["no_rt"]["runs"]) == 1
    for key in ("lateness_p999_us", "misses_per_10k", "lost"):
        assert m[key] is not None and m[key] >= 0
    assert m["rtt_p99_us"] is None or m["rtt_p99_us"] > 0  # None: no command came back in time (a loaded machine)
    run = r["no_rt"]["runs"][0]
    assert run["fifo"] is False
    if run["identical_to_run"] is None:  # no consolidated log: the watchdog stopped a starved run (exit 1)
        assert run["exit"] == 1
    else:  # bit-identical to arfic run up to the first late command
        assert run["identical_to_run"] is True and 0 <= run["identical_periods"] <= 500
    assert r["no_rt"]["wait_alone"]["lateness_max_us"] >= r["no_rt"]["wait_alone"]["lateness_p50_us"] >= 0
    assert realtime_targets(r) == {}  # targets apply to the SCHED_FIFO runs only
    assert any("--no-rt" in row[0] for row in format_rows(r))
    auth = r["no_rt_auth"]["runs"][0]  # the same run authenticated, right after it
    assert auth["authenticated"] is True and run["authenticated"] is False
    assert auth["lost"] >= 0 and (auth["identical_to_run"] in (True, None))
    c = r["mac"]  # the key's per-packet work, against the plain packet's
    # packet costs only measured and positive: their order is a timing, which a shared machine can invert
    assert all(
        math.isfinite(c[k]) and c[k] > 0 for k in ("sealed_cmd_us", "plain_cmd_us", "sealed_meas_us", "plain_meas_us")
    )
    assert any("authenticated" in row[0] for row in format_rows(r))
