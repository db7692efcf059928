"""Performance metrics of a run (SI units)."""

from __future__ import annotations

import math

import numpy as np

from arfic.simulation.result import SimulationResult


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def compute_metrics(res: SimulationResult, *, settle_time: float = 1.0, force_reference: float | None = None,
                    band: float = 0.10, u_limit: float = 10.0) -> dict[str, float | str | None]:
    """Tracking, force and effort metrics of ``res``, over ``t >= settle_time``.

    Parameters
    ----------
    res : SimulationResult
    settle_time : float
        Start of the evaluation window, s (start-up transients are left out).
    force_reference : float, optional
        Nominal load force F_Ln, N, for the force deviation and the band.
    band : float
        Regular force band as a fraction of ``force_reference`` (paper: 10 %).
    u_limit : float
        Valve-voltage limit, V, for ``u_saturated_s`` (time at the limit).

    Returns
    -------
    dict
        ``rms_velocity_error``, ``max_velocity_error`` (true velocity minus the
        command the controller tracks, ẋ_s; m/s), the same against ẋ_d
        (``*_vs_xd``), ``force_min``, ``force_max`` (N), ``peak_force_deviation``
        (max |F_L − F_Ln|, N), ``force_out_of_band_s`` (time with
        |F_L − F_Ln| > band·F_Ln, s), ``u_min``, ``u_max``, ``u_rms`` (V), the
        final parameter estimates, and the run's ``event``.  Values that do not
        apply (no force reference) are ``None``.
    """
    t = res.t
    w = t >= settle_time - 1e-12
    if not np.any(w):  # the run ended before settle_time: evaluate all of it, and say so
        w = np.ones_like(t, dtype=bool)
        settle_time = 0.0
    v = res["v"][w]
    xs = res["xs_dot"][w]
    xd = res["xd_dot"][w]
    FL = res["F_L"][w]
    u = res["u"][w]
    e = v - xs
    ed = v - xd
    out: dict[str, float | str | None] = {
        "settle_time": settle_time,
        "rms_velocity_error": _finite_or_none(np.sqrt(np.mean(e**2))),
        "max_velocity_error": _finite_or_none(np.max(np.abs(e))),
        "rms_velocity_error_vs_xd": _finite_or_none(np.sqrt(np.mean(ed**2))),
        "max_velocity_error_vs_xd": _finite_or_none(np.max(np.abs(ed))),
        "force_min": float(np.min(FL)),
        "force_max": float(np.max(FL)),
        "force_reference": force_reference,
        "peak_force_deviation": None,
        "force_out_of_band_s": None,
        "u_min": float(np.min(u)),
        "u_max": float(np.max(u)),
        "u_rms": float(np.sqrt(np.mean(u**2))),
        "u_saturated_s": float(np.count_nonzero(np.abs(u) >= u_limit * (1 - 1e-9)) * res.dt),
        "theta1_final": _finite_or_none(res["theta1"][-1]),
        "theta2_final": _finite_or_none(res["theta2"][-1]),
        "theta3_final": _finite_or_none(res["theta3"][-1]),
        "fault": bool(np.nanmax(res["fault"]) > 0) if np.any(np.isfinite(res["fault"])) else False,
        "event": res.event,
        "event_time": res.event_time,
        "simulated_time": float(len(res.t) * res.dt),
    }
    if force_reference is not None and math.isfinite(force_reference):
        dev = np.abs(FL - force_reference)
        out["peak_force_deviation"] = float(np.max(dev))
        out["force_out_of_band_s"] = float(np.count_nonzero(dev > band * abs(force_reference)) * res.dt)
    return out
