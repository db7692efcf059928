"""The safety shell every compiled controller step runs in, built once per controller kernel.

:func:`controller_step` wraps a controller kernel ``KERNEL(params, state, fuzzy, meas, ref, diag)
-> u`` (``meas`` and ``ref`` as tuples): the measurement plausibility of
:mod:`arfic.control.plausibility` (implausible samples replaced and kept out of every state,
``n_bad`` in a row latch), and a non-finite reference or output, latch the fault flag and returns
the safe output until ``reset()``; a finite output is limited to ``±params[CTRL_P.u_max]``.  :func:`step_for` makes
the compiled copy for one kernel
(cached on disk, rebuilt exactly when the kernel's or this file's sources change): the copy that
``Controller.step`` calls and the fast simulation loop calls.
"""

from __future__ import annotations

import functools

import numpy as np

from arfic.core.cache import njit, variant
from arfic.core.layout import CTRL_P, CTRL_S, DIAG, MEAS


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


@njit(cache=True, inline="always")
def _check_channel(v, t, lo, hi, rate, good, t_good, seeded, T):
    """(bad, non-finite) for one sample against its range and its rate from the last good sample (≥ T apart)."""
    if not np.isfinite(v):
        return True, True
    if v < lo or v > hi:
        return True, False
    if seeded and abs(v - good) > rate * max(t - t_good, T) * (1.0 + 1e-9):
        return True, False
    return False, False


@njit(cache=True, inline="always")
def plausible(params, state, m):
    """The measurement with implausible samples replaced: ``(m, n_replaced, non_finite_seen, unrecoverable)``.

    Each channel's sample is checked against its range and rate limit (slots ``lo_*``, ``hi_*``,
    ``rate_*`` of :data:`CTRL_P`, :mod:`arfic.control.plausibility`); a bad sample takes the
    channel's last good value, a good one becomes the last good value.  A bad sample with no good
    value before it (the first period) is unrecoverable.
    """
    S = CTRL_S
    t, T = m[MEAS.t], params[CTRL_P.dt]
    seeded = state[S.good_seeded] != 0.0  # tested once, not in each channel
    n_rep, nonfin = 0, False
    # the last good values are the state's slots good_* and good_t_* (each channel's in a row, in CHANNELS'
    # order); no list or array is made: an allocation per period cost the fast loop a third of its time
    for i in range(5):
        # each channel's limits read at its check, not all 15 before the first (held across the five, they spilled
        # to the stack and back; params and state are distinct arrays, so the same values); scalars passed, so the
        # inlined check takes no array reference
        k, v = CTRL_P.lo_x_p + 3 * i, m[MEAS.x_p + i]
        bad, nf = _check_channel(
            v, t, params[k], params[k + 1], params[k + 2], state[S.good_x_p + i], state[S.good_t_x_p + i], seeded, T
        )
        if bad:  # the channel keeps its last good value and time
            n_rep += 1
            nonfin = nonfin or nf
        else:
            state[S.good_x_p + i], state[S.good_t_x_p + i] = v, t
    unrecoverable = n_rep > 0 and not seeded
    if not unrecoverable:
        state[S.good_seeded] = 1.0
    return (
        (t, state[S.good_x_p], state[S.good_v], state[S.good_P1], state[S.good_P2], state[S.good_F_L]),
        n_rep,
        nonfin,
        unrecoverable,
    )


@njit(cache=True)
def controller_step(params, state, fuzzy, meas, ref, diag):
    """One control period of ``KERNEL`` in the safety shell; returns the limited voltage [V].

    The measurement first passes :func:`plausible`; a period with a replaced sample computes
    its output without advancing any controller state, and ``n_bad`` such
    periods in a row, a non-finite sample (``nonfinite = "latch"``), a non-finite reference or a
    non-finite output latch the fault.  One exit, and the read-only inputs passed on as tuples,
    keep most of numba's reference counting out of the fast loop (see
    :func:`arfic.plant.dynamics.derivatives`).
    """
    m = (meas[0], meas[1], meas[2], meas[3], meas[4], meas[5])  # N_MEAS entries
    r = (ref[0], ref[1], ref[2])  # N_REF entries
    fault = state[CTRL_S.fault]
    n_rep = 0
    if fault == 0.0:
        if not (_all_finite(r) and np.isfinite(m[MEAS.t])):
            fault = 1.0
        else:
            m, n_rep, nonfin, unrecoverable = plausible(params, state, m)
            run = state[CTRL_S.bad_run] + 1.0 if n_rep > 0 else 0.0
            state[CTRL_S.bad_run] = run
            state[CTRL_S.n_replaced] += n_rep
            if unrecoverable or run >= params[CTRL_P.n_bad] or (nonfin and params[CTRL_P.latch_nonfinite] != 0.0):
                fault = 1.0
        state[CTRL_S.fault] = fault
    if fault != 0.0:  # latched: the safe output, no estimates
        for i in range(len(diag)):  # DIAG and the kind's own diagnostics
            diag[i] = np.nan
        u = params[CTRL_P.u_safe]
    else:  # one call site: a small kernel (inline="always") is inlined here, a big one called (LLVM inlines it)
        saved = state.copy() if n_rep > 0 else state[:0]  # held: the output, every controller state kept
        u = KERNEL(params, state, fuzzy, m, r, diag)
        for i in range(len(CTRL_S), len(saved)):
            state[i] = saved[i]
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
