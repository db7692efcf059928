"""numpy's CPU choices pinned in the ``arfic`` command and this suite ([D39]), so that CMA-ES, least squares
and eigenvalues give the same bits on every x86-64 CPU (a tune's bits: tests/analysis/test_tune.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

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


def test_the_command_pins_before_numpy_loads_whatever_the_environment_says():
    pinned = _probe("command")
    assert pinned["state"]["pinned"] and pinned["state"]["OPENBLAS_CORETYPE"] == "Prescott"
    # the same bits as with the generic choices set by hand
    by_hand = _probe("plain", OPENBLAS_CORETYPE="Prescott", OPENBLAS_NUM_THREADS="1", **_npy())
    assert pinned["bits"] == by_hand["bits"]
    assert not _probe("plain")["state"]["pinned"]  # a library user who sets nothing is told so
    # the environment's own choice of kernel does not move the command's numbers either
    forced = _probe("command", OPENBLAS_CORETYPE="Haswell", NPY_DISABLE_CPU_FEATURES="X86_V3")
    assert forced["state"]["pinned"] and forced["bits"] == pinned["bits"]


def _npy() -> dict[str, str]:
    return {k: v for k, v in portable._wanted().items() if k == "NPY_DISABLE_CPU_FEATURES"}
