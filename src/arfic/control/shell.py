"""The safety shell every compiled controller step runs in, built once per controller kernel.

:func:`controller_step` wraps a controller kernel ``KERNEL(params, state, fuzzy, meas, ref, diag)
-> u`` (``meas`` and ``ref`` as tuples): a non-finite measurement or reference, or a non-finite
output, latches the fault flag and returns the safe output until ``reset()``; a finite output is
limited to ``±params[CTRL_P.u_max]``.  :func:`step_for` makes the compiled copy for one kernel
(cached on disk, rebuilt exactly when the kernel's or this file's sources change): the copy that
``Controller.step`` calls and the fast simulation loop calls.
"""

from __future__ import annotations

import functools

import numpy as np

from arfic.cache import njit, variant
from arfic.layout import CTRL_P, CTRL_S, DIAG, N_DIAG


@njit(cache=True, inline="always")
def _all_finite(a):
    n_bad = 0
    for i in range(len(a)):
        if not np.isfinite(a[i]):
            n_bad += 1
    return n_bad == 0


@njit(cache=True, inline="always")
def _no_kernel(params, state, fuzzy, meas, ref, diag):
    """Placeholder of the template (never compiled on its own)."""
    return np.nan


KERNEL = _no_kernel


@njit(cache=True)
def controller_step(params, state, fuzzy, meas, ref, diag):
    """One control period of ``KERNEL`` in the safety shell; returns the limited voltage [V].

    One exit, and the read-only inputs passed on as tuples, keep most of numba's
    reference counting out of the fast loop (see :func:`arfic.plant.dynamics.derivatives`).
    """
    m = (meas[0], meas[1], meas[2], meas[3], meas[4], meas[5])  # N_MEAS entries
    r = (ref[0], ref[1], ref[2])  # N_REF entries
    if state[CTRL_S.fault] == 0.0 and not (_all_finite(m) and _all_finite(r)):
        state[CTRL_S.fault] = 1.0
    if state[CTRL_S.fault] != 0.0:  # latched: the safe output, no estimates
        for i in range(N_DIAG):
            diag[i] = np.nan
        u = params[CTRL_P.u_safe]
    else:
        u = KERNEL(params, state, fuzzy, m, r, diag)
    diag[DIAG.u_raw] = u
    if not np.isfinite(u):
        state[CTRL_S.fault] = 1.0
    fault = state[CTRL_S.fault]
    diag[DIAG.fault] = fault
    umax = params[CTRL_P.u_max]
    return params[CTRL_P.u_safe] if fault != 0.0 else min(max(u, -umax), umax)


def kernel_tag(kernel) -> str:
    """A file-name-safe name of a kernel: ``module.function``."""
    fn = kernel.py_func
    return f"{fn.__module__}.{fn.__qualname__}".replace("<", "").replace(">", "")


@functools.lru_cache(maxsize=None)
def step_for(kernel):
    """The compiled :func:`controller_step` of ``kernel`` (one per kernel and process)."""
    return variant(controller_step, kernel_tag(kernel), {"KERNEL": kernel})
