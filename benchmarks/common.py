"""Sizes, targets and the machine description shared by every ``arfic bench`` section."""

from __future__ import annotations

import os
import platform
import statistics
import time
from typing import Any, Callable


#: Per size: closed-loop duration and repeats, scipy horizon, controller calls,
#: fuzzy grid, fuzzy latency calls (the sweep's sizes: :data:`benchmarks.sweep.SIZES`).
SIZES: dict[str, dict[str, Any]] = {
    "full": dict(
        duration=20.0,
        repeats=7,
        horizon=20.0,
        scipy_repeats=3,
        ctrl_passes=5,
        ctrl_repeats=3,
        fuzzy_grid=61,
        fuzzy_sk_grid=21,
        fuzzy_sp_grid=11,
        fuzzy_calls=2000,
        fuzzy_sk_calls=100,
        fuzzy_repeats=3,
        lane_periods=2000,
    ),
    "tiny": dict(
        duration=1.0,
        repeats=3,
        horizon=0.03,
        scipy_repeats=1,
        ctrl_passes=1,
        ctrl_repeats=1,
        fuzzy_grid=5,
        fuzzy_sk_grid=3,
        fuzzy_sp_grid=2,
        fuzzy_calls=200,
        fuzzy_sk_calls=5,
        fuzzy_repeats=1,
        lane_periods=100,
    ),
}

TARGETS = {
    "realtime_factor": 1000.0,
    "speedup_vs_solve_ivp": 50.0,
    "arfic_step_p50_us": 10.0,
    "arfic_step_p99_us": 30.0,
    "fuzzy_speedup_vs_skfuzzy": 1000.0,
    "fuzzy_max_error": 1e-12,
    "fuzzy_njit_us": 2.0,
    "fuzzy_python_us": 20.0,
    "fuzzy_batch_10k_ms": 10.0,
}


def _median(xs) -> float:
    return float(statistics.median(xs))


def _timed(f: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = f()
    return time.perf_counter() - t0, out


def machine_info() -> dict[str, Any]:
    """Cores, CPU model, Python and library versions."""
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    versions = {}
    from importlib.metadata import PackageNotFoundError, version

    for mod, dist in (
        ("arfic", "arfic"),
        ("numpy", "numpy"),
        ("scipy", "scipy"),
        ("numba", "numba"),
        ("skfuzzy", "scikit-fuzzy"),
        ("simpful", "simpful"),
        ("networkx", "networkx"),
    ):
        try:
            versions[mod] = version(dist)
        except PackageNotFoundError:
            versions[mod] = None
    return {
        "cores": cores,
        "cpu_count": os.cpu_count(),
        "cpu_model": cpu or "unknown",
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": versions,
    }


def physics_off(sc, act):
    """``(actuator, controller)`` of scenario ``sc`` with the physics of the later turns switched off: the
    constant-β plant instead of the entrained-air one, the paper's ARC law instead of the robust one."""
    import dataclasses

    from arfic.control import ARCParams, make_controller
    from arfic.plant.dynamics import Actuator

    act_off = Actuator(plant=act.plant.replace(bulk_model="constant"), load=act.load, disturbance=act.disturbance)
    params = dataclasses.replace(sc.controller_args.get("params", ARCParams()), law="paper")
    return act_off, make_controller(sc.controller_kind, dt=sc.dt, **{**sc.controller_args, "params": params})
