"""The same bytes on every x86-64 CPU ([D22]): golden runs rerun with the CPU-dependent choices turned down.

Each variant reruns the runs in a child process with one kind of machine-specific code path taken
away: numpy's dispatched SIMD loops (``NPY_DISABLE_CPU_FEATURES``, every feature beyond the build's
baseline), OpenBLAS's kernels (``OPENBLAS_CORETYPE`` forced to a generic core) and numba's target
(generic, no host features).  On an AVX-512 machine the same variants turn AVX-512 off, so a run on
any x86-64 CPU with FMA gives these bytes.  Every column of every run and the metrics must be
byte-identical to the default's.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
KEYS = [
    "paper/fig05_arc_sine/arc/ideal/nominal",
    "paper/fig05_arc_sine/arc/realistic/perturbed",
    "paper/fig09_arfic/arfic/realistic/perturbed",  # and its ARC counterpart
    "scenarios/pi_trapezoid_realistic",
]


#: The suite runs with numpy's CPU choices pinned ([D39], tests/conftest.py): the runs here take the
#: machine's own choices, which each variant then turns down.
PINNED = ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "NPY_DISABLE_CPU_FEATURES")
UNPINNED = {k: v for k, v in os.environ.items() if k not in PINNED}

FEATURES = """
from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__
print(" ".join(f for f in __cpu_dispatch__ if __cpu_features__.get(f) and f not in __cpu_baseline__))
"""


def _dispatch_features() -> str:
    """numpy's dispatched features that this CPU has, beyond the baseline (asked of an unpinned process)."""
    out = subprocess.run([sys.executable, "-c", FEATURES], env=UNPINNED, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip()


VARIANTS = {
    "numpy dispatch off": lambda: {"NPY_DISABLE_CPU_FEATURES": _dispatch_features()},
    "OpenBLAS generic core": lambda: {"OPENBLAS_CORETYPE": "Prescott"},
    "numba generic target": lambda: {"NUMBA_CPU_NAME": "generic", "NUMBA_CPU_FEATURES": ""},
}


def _bytes(extra: dict[str, str]) -> dict:
    env = {**UNPINNED, **extra}
    out = subprocess.run(
        [sys.executable, str(HERE / "bytes_of_runs.py"), *KEYS], env=env, capture_output=True, text=True, timeout=900
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout)


@pytest.fixture(scope="module")
def default():
    got = _bytes({})
    assert {k for k in got if not k.startswith("ppf/")} >= {k for k in KEYS if k.startswith("scenarios/")}
    return got


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_same_bytes_without_cpu_specific_code(default, variant):
    extra = VARIANTS[variant]()
    if variant == "numpy dispatch off" and not extra["NPY_DISABLE_CPU_FEATURES"]:
        pytest.skip("numpy dispatches nothing beyond its baseline on this CPU")
    got = _bytes(extra)
    assert sorted(got) == sorted(default)
    bad = [
        f"{key}: {col}"
        for key in default
        for col in (default[key]["columns"] if isinstance(default[key], dict) else ["ppf"])
        if (
            got[key]["columns"][col] != default[key]["columns"][col]
            if isinstance(default[key], dict)
            else got[key] != default[key]
        )
    ]
    bad += [
        f"{key}: metrics"
        for key in default
        if isinstance(default[key], dict) and got[key]["metrics"] != default[key]["metrics"]
    ]
    assert not bad, f"{variant} ({extra}) changed the bytes of:\n" + "\n".join(bad[:30])


def test_observer_gains_do_not_go_through_blas(monkeypatch):
    """The motion observer's design is plain floats: it runs with numpy's linear algebra unplugged."""
    from arfic.control import arc
    from arfic.plant.params import PlantParams

    def refuse(*a, **k):
        raise AssertionError("numpy.linalg used")

    g = arc.ARCParams()
    want = arc.motion_observer_values(PlantParams(), g, 1e-3)
    for name in ("solve", "matrix_power", "inv"):
        monkeypatch.setattr(np.linalg, name, refuse)
    assert arc.motion_observer_values(PlantParams(), g, 1e-3) == want
