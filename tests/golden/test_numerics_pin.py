"""numpy's CPU choices pinned in the ``arfic`` command and this suite ([D39]): CMA-ES, least squares and
eigenvalues give the same bits on every x86-64 CPU."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from arfic.core import portable

PROBE = """
import json, sys
if sys.argv[1] == "command":
    import arfic.cli  # noqa: F401  (what the arfic command imports first)
import numpy as np
from arfic.core import portable
rng = np.random.default_rng(1)
a = rng.standard_normal((64, 64))
b = rng.standard_normal(64)
print(json.dumps({
    "bits": [(a @ b).tobytes().hex(), float(np.dot(b, b)).hex(), np.linalg.eigvalsh(a + a.T).tobytes().hex(),
             np.log(np.arange(1.0, 200.0)).tobytes().hex()],
    "state": portable.state(),
}))
"""
KEYS = ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "NPY_DISABLE_CPU_FEATURES")


def _probe(how: str, **env: str) -> dict:
    base = {k: v for k, v in os.environ.items() if k not in KEYS}
    out = subprocess.run(
        [sys.executable, "-c", PROBE, how], env={**base, **env}, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout)


def test_the_command_pins_before_numpy_loads_and_keeps_a_users_choice():
    pinned = _probe("command")
    assert pinned["state"]["pinned"] and pinned["state"]["OPENBLAS_CORETYPE"] == "Prescott"
    # the same bits as with the generic choices set by hand
    by_hand = _probe("plain", OPENBLAS_CORETYPE="Prescott", OPENBLAS_NUM_THREADS="1", **_npy())
    assert pinned["bits"] == by_hand["bits"]
    assert not _probe("plain")["state"]["pinned"]  # a library user who sets nothing is told so
    own = _probe("command", OPENBLAS_CORETYPE="Haswell")
    assert own["state"]["OPENBLAS_CORETYPE"] == "Haswell" and not own["state"]["pinned"]


def _npy() -> dict[str, str]:
    return {k: v for k, v in portable._wanted().items() if k == "NPY_DISABLE_CPU_FEATURES"}


def test_this_suite_runs_pinned():
    assert portable.state()["pinned"], portable.state()


#: A short tune's result as written on an AMD EPYC (Zen 2, no AVX-512) with the choices pinned. Unpinned
#: (OpenBLAS's FMA kernels, OPENBLAS_CORETYPE=Haswell) the same tune ends elsewhere in the last bits:
#: J 0x1.0d0413fb80648p-3, k1 0x1.9fae0a7ba2ef5p+4. CMA-ES's sampling and eigendecomposition are BLAS.
TUNE_6 = {
    "J": "0x1.0d0413fb80c74p-3",
    "k1": "0x1.9fae0a7ba2ec8p+4",
    "k2s1": "0x1.ed870c18d40edp+23",
    "k3s1": "0x1.4ea5e9bc9e99dp-21",
}


def test_a_tune_gives_the_same_bits_on_any_cpu(tmp_path):
    pytest.importorskip("cma")
    from arfic.analysis.tune import tune

    short = {
        "name": "short_arc",
        "duration": 1.5,
        "reference": {"kind": "constant", "value": 0.03},
        "load": {"kind": "cylinder", "u_L": -2.0},
        "controller": {"kind": "arc", "params": {"law": "paper"}},
        "metrics": {"settle_time": 0.5},
    }
    gains = {"k1": 56.0, "k2s1": 1.86e7, "k3s1": 5e-7}
    r = tune([short], gains, tmp_path / "t", seeds=(0,), generations=6, popsize=4, jobs=1, progress=lambda m: None)
    got = {"J": r["J_tuned"].hex(), **{k: float(v["tuned"]).hex() for k, v in r["gains"].items()}}
    assert got == TUNE_6
    assert json.loads((tmp_path / "t" / "manifest.json").read_text())["numerics"]["pinned"]
