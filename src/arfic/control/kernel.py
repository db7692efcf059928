"""The compiled controller dispatch shared by ``Controller.step`` and the fast loop.

:func:`controller_step` wraps every built-in controller in the same safety
shell: a non-finite measurement or reference, or a non-finite output, latches
the fault flag and returns the safe output until ``reset()``; a finite output
is limited to ``±params[P_UMAX]``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from arfic.control.arc import _arc_step
from arfic.control.arfic import _arfic_step
from arfic.control.base import (
    D_FAULT, D_U_RAW, K_ARC, K_ARFIC, K_OPEN_LOOP, K_PI, M_T, N_DIAG, P_FIRST, P_UMAX, P_USAFE,
    S_FAULT,
)
from arfic.control.pi import _pi_step
from arfic.schedule import schedule_eval


@njit(cache=True)
def _open_loop_step(params, state, meas, ref, diag):
    """Play the valve-voltage schedule packed at ``params[P_FIRST:]``."""
    return schedule_eval(params[P_FIRST:], meas[M_T])


@njit(cache=True)
def _all_finite(a):
    for v in a:
        if not np.isfinite(v):
            return False
    return True


@njit(cache=True)
def controller_step(kind, params, state, fuzzy, meas, ref, diag):
    """One control period of controller ``kind``; returns the limited voltage [V]."""
    if state[S_FAULT] == 0.0 and not (_all_finite(meas) and _all_finite(ref)):
        state[S_FAULT] = 1.0
    if state[S_FAULT] != 0.0:
        for i in range(N_DIAG):
            diag[i] = np.nan
        diag[D_FAULT] = 1.0
        diag[D_U_RAW] = params[P_USAFE]
        return params[P_USAFE]
    if kind == K_OPEN_LOOP:
        u = _open_loop_step(params, state, meas, ref, diag)
    elif kind == K_PI:
        u = _pi_step(params, state, meas, ref, diag)
    elif kind == K_ARC:
        u = _arc_step(params, state, meas, ref, diag)
    elif kind == K_ARFIC:
        u = _arfic_step(params, state, fuzzy, meas, ref, diag)
    else:
        u = np.nan
    diag[D_U_RAW] = u
    if not np.isfinite(u):
        state[S_FAULT] = 1.0
        diag[D_FAULT] = 1.0
        return params[P_USAFE]
    diag[D_FAULT] = 0.0
    umax = params[P_UMAX]
    return min(max(u, -umax), umax)
