"""The same numbers from numpy's linear algebra and element-wise loops on every x86-64 CPU ([D39]).

A run's path keeps clear of both ([D22]), but CMA-ES in ``arfic tune`` (numpy's ``dot`` and
``eigh`` at every generation), the least squares of ``arfic identify fit`` and the eigenvalues of
``arfic check`` go through OpenBLAS, which picks its kernels by CPU (and splits long sums across
as many threads as there are cores), and through numpy's loops, which dispatch to AVX2 and AVX-512
versions that round differently.  Both choices are made once, when numpy loads, from the
environment.  :func:`pin` sets the generic ones, over any the environment had; the ``arfic`` command and
the test suite call it before anything imports numpy.  This module imports nothing but the
standard library.
"""

from __future__ import annotations

import os
import shlex
import sys
import warnings
from importlib.metadata import PackageNotFoundError, version

__all__ = ["pin", "state", "warn_if_unpinned"]

#: OpenBLAS's kernels for every x86-64 CPU (SSE3, the ones tests/golden/test_cross_cpu.py emulates),
#: on one thread, so that no sum is split by the number of cores.
_BLAS = {"OPENBLAS_CORETYPE": "Prescott", "OPENBLAS_NUM_THREADS": "1"}
#: numpy >= 2.4's dispatch targets beyond its X86_V2 baseline (older numpy names its targets
#: otherwise and is left as it is: ``state()`` then says not pinned).
_NUMPY_DISPATCH = "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"


def _wanted() -> dict[str, str]:
    try:
        major, minor = (int(p) for p in version("numpy").split(".")[:2])
    except (PackageNotFoundError, ValueError):
        return dict(_BLAS)
    return {**_BLAS, "NPY_DISABLE_CPU_FEATURES": _NUMPY_DISPATCH} if (major, minor) >= (2, 4) else dict(_BLAS)


def pin() -> bool:
    """Set the generic choices in ``os.environ`` (over any the environment had: the numbers must not depend
    on them either) if numpy has not loaded yet; return whether the process now has them (:func:`state`)."""
    if "numpy" not in sys.modules:
        os.environ.update(_wanted())
    return state()["pinned"]


def state() -> dict[str, object]:
    """The choices in force (as the environment says; numpy read it when it loaded), and ``pinned``:
    whether they are the generic ones, so that results do not depend on this CPU."""
    want = _wanted()
    got: dict[str, object] = {k: os.environ.get(k) for k in want}
    got["pinned"] = "NPY_DISABLE_CPU_FEATURES" in want and all(os.environ.get(k) == v for k, v in want.items())
    return got


def warn_if_unpinned(what: str) -> None:
    """A warning that ``what``'s numbers depend on this CPU, unless the process is pinned."""
    st = state()
    if not st["pinned"]:
        set_ = " ".join(f"{k}={shlex.quote(v)}" for k, v in _wanted().items())
        now = ", ".join(f"{k} {'unset' if st[k] is None else repr(st[k])}" for k in _wanted())
        warnings.warn(
            f"{what} goes through numpy's BLAS and SIMD loops, which this process chose for its CPU "
            f"({now}): its numbers may differ on another machine. "
            f"Set {set_} before numpy is imported, or call arfic.core.portable.pin() first ([D39]).",
            RuntimeWarning,
            stacklevel=3,
        )
