"""The compiled controller dispatch shared by ``Controller.step`` and the fast loop.

:func:`controller_step` wraps every built-in controller in the same safety
shell: a non-finite measurement or reference, or a non-finite output, latches
the fault flag and returns the safe output until ``reset()``; a finite output
is limited to ``±params[CTRL_P.u_max]``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from arfic.control.arc import _arc_step
from arfic.control.arfic import _arfic_step
from arfic.control.base import CTRL_P, CTRL_S, DIAG, K_ARC, K_ARFIC, K_OPEN_LOOP, K_PI, MEAS, N_DIAG
from arfic.control.open_loop import SCHEDULE_AT
from arfic.control.pi import _pi_step
from arfic.schedule import schedule_eval


@njit(cache=True)
def _open_loop_step(params, state, meas, ref, diag):
    """Play the valve-voltage schedule packed at ``params[SCHEDULE_AT:]``."""
    return schedule_eval(params[SCHEDULE_AT:], meas[MEAS.t])


@njit(cache=True, inline="always")
def _all_finite(a):
    n_bad = 0
    for i in range(len(a)):
        if not np.isfinite(a[i]):
            n_bad += 1
    return n_bad == 0


@njit(cache=True)
def controller_step(kind, params, state, fuzzy, meas, ref, diag):
    """One control period of controller ``kind``; returns the limited voltage [V].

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
    elif kind == K_OPEN_LOOP:
        u = _open_loop_step(params, state, m, r, diag)
    elif kind == K_PI:
        u = _pi_step(params, state, m, r, diag)
    elif kind == K_ARC:
        u = _arc_step(params, state, m, r, diag)
    elif kind == K_ARFIC:
        u = _arfic_step(params, state, fuzzy, m, r, diag)
    else:
        u = np.nan
    diag[DIAG.u_raw] = u
    if not np.isfinite(u):
        state[CTRL_S.fault] = 1.0
    fault = state[CTRL_S.fault]
    diag[DIAG.fault] = fault
    umax = params[CTRL_P.u_max]
    return params[CTRL_P.u_safe] if fault != 0.0 else min(max(u, -umax), umax)
