"""Performance metrics of a run (SI units)."""

from __future__ import annotations

import math

import numpy as np

from arfic.simulation.result import SimulationResult


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def compute_metrics(
    res: SimulationResult,
    *,
    settle_time: float = 1.0,
    force_reference: float | None = None,
    band: float = 0.10,
    u_limit: float = 10.0,
) -> dict[str, float | str | None]:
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
        (max |F_L − F_Ln|, N), ``rms_force_deviation`` (RMS of F_L − F_Ln, N),
        ``force_out_of_band_s`` (time with |F_L − F_Ln| > band·F_Ln, s), ``u_min``,
        ``u_max``, ``u_rms`` (V), ``chatter`` (standard deviation of the per-sample change of
        u, V), the final parameter estimates, and the run's ``event``.  Values that do not
        apply (no force reference) are ``None``.
    """
    acc = MetricsAccumulator(
        res.dt, settle_time=settle_time, force_reference=force_reference, band=band, u_limit=u_limit
    )
    acc.add(res.signals)
    return acc.result(res.event, res.event_time)


def outcome_metrics(res: SimulationResult) -> dict[str, float | None]:
    """What a run's reports (``arfic run``'s metrics.json, a sweep's rows) add to the metrics:
    ``contact_time``, the start of the first period in which the piston met a contact end stop, s
    ([D25]; None without one).  Apart from :func:`compute_metrics`, whose names the golden runs record."""
    return {"contact_time": res.contact_time}


class MetricsAccumulator:
    """:func:`compute_metrics` over a run handed over chunk by chunk (every control period).

    ``add(signals)`` takes consecutive chunks (name → array, at least ``t``,
    ``v``, ``xs_dot``, ``xd_dot``, ``F_L``, ``u``, ``theta1..3``, ``fault``);
    ``result(event, event_time)`` gives the metrics.  One chunk gives exactly
    :func:`compute_metrics`' numbers; several change only the order of the
    additions of the sums (≤ 1e-15 relative).  Samples before ``settle_time``
    are evaluated separately, for a run that ends before it.
    """

    def __init__(
        self,
        dt: float,
        *,
        settle_time: float = 1.0,
        force_reference: float | None = None,
        band: float = 0.10,
        u_limit: float = 10.0,
    ) -> None:
        self.dt = dt
        self.settle_time = settle_time
        self.force_reference = force_reference
        self.band = band
        self.u_limit = u_limit
        self.rows = 0
        self.last = {"theta1": np.nan, "theta2": np.nan, "theta3": np.nan}
        self.fault_max = None  # nanmax of the finite fault samples, None while there are none
        self._win = self._empty()
        self._pre = self._empty()

    @staticmethod
    def _empty() -> dict:
        # du: (count, mean, sum of squared deviations) of the changes of u, merged chunk by chunk
        return {"n": 0, "u_last": None, "du": (0, 0.0, 0.0)}

    @staticmethod
    def _merge(a: tuple, b: tuple) -> tuple:
        """Chan et al.'s pairwise update of (count, mean, M2)."""
        (na, ma, Sa), (nb, mb, Sb) = a, b
        if nb == 0:
            return a
        n = na + nb
        d = mb - ma
        return n, ma + d * nb / n, Sa + Sb + d * d * na * nb / n

    def _reduce(self, acc: dict, v, xs, xd, FL, u) -> None:
        if len(v) == 0:
            return
        e = v - xs
        ed = v - xd
        has_ref = self.force_reference is not None and math.isfinite(self.force_reference)
        part = {
            "e2": np.sum(e**2),
            "emax": np.max(np.abs(e)),
            "ed2": np.sum(ed**2),
            "edmax": np.max(np.abs(ed)),
            "fmin": np.min(FL),
            "fmax": np.max(FL),
            "umin": np.min(u),
            "umax": np.max(u),
            "u2": np.sum(u**2),
            "usat": np.count_nonzero(np.abs(u) >= self.u_limit * (1 - 1e-9)),
        }
        if has_ref:
            dev = np.abs(FL - self.force_reference)
            part["dmax"] = np.max(dev)
            part["d2"] = np.sum(dev**2)
            part["dband"] = np.count_nonzero(dev > self.band * abs(self.force_reference))
        du = np.diff(u) if acc["u_last"] is None else np.diff(u, prepend=acc["u_last"])
        if len(du):
            mean = np.mean(du)
            acc["du"] = self._merge(acc["du"], (len(du), mean, np.sum((du - mean) ** 2)))
        acc["u_last"] = u[-1]
        if acc["n"] == 0:
            acc.update(part)
        else:
            for k in ("e2", "ed2", "u2", "usat", "d2", "dband"):
                if k in part:
                    acc[k] = acc[k] + part[k]
            for k in ("emax", "edmax", "fmax", "umax", "dmax"):
                if k in part:
                    acc[k] = np.maximum(acc[k], part[k])
            for k in ("fmin", "umin"):
                acc[k] = np.minimum(acc[k], part[k])
        acc["n"] += len(v)

    def add(self, signals) -> None:
        t = np.asarray(signals["t"])
        if len(t) == 0:
            return
        w = t >= self.settle_time - 1e-12
        cols = [np.asarray(signals[k]) for k in ("v", "xs_dot", "xd_dot", "F_L", "u")]
        k = len(t) - int(np.count_nonzero(w))
        if w[k:].all():  # the window is the chunk's tail (times increase): views, the same values as c[w]
            win, pre = [c[k:] for c in cols], [c[:k] for c in cols]
        else:
            win, pre = [c[w] for c in cols], [c[~w] for c in cols]
        self._reduce(self._win, *win)
        if self._win["n"] == 0:  # only needed while no sample is in the window
            self._reduce(self._pre, *pre)
        for k in self.last:
            self.last[k] = signals[k][-1]
        f = np.asarray(signals["fault"])
        if np.any(np.isfinite(f)):
            m = np.nanmax(f)
            self.fault_max = m if self.fault_max is None else max(self.fault_max, m)
        self.rows += len(t)

    def result(self, event: str, event_time: float | None) -> dict[str, float | str | None]:
        acc, settle = self._win, self.settle_time
        if acc["n"] == 0:  # the run ended before settle_time: evaluate all of it, and say so
            acc, settle = self._pre, 0.0
        n, dt = acc["n"], self.dt
        out: dict[str, float | str | None] = {
            "settle_time": settle,
            "rms_velocity_error": _finite_or_none(np.sqrt(acc["e2"] / n)),
            "max_velocity_error": _finite_or_none(acc["emax"]),
            "rms_velocity_error_vs_xd": _finite_or_none(np.sqrt(acc["ed2"] / n)),
            "max_velocity_error_vs_xd": _finite_or_none(acc["edmax"]),
            "force_min": float(acc["fmin"]),
            "force_max": float(acc["fmax"]),
            "force_reference": self.force_reference,
            "peak_force_deviation": None,
            "rms_force_deviation": None,
            "force_out_of_band_s": None,
            "u_min": float(acc["umin"]),
            "u_max": float(acc["umax"]),
            "u_rms": float(np.sqrt(acc["u2"] / n)),
            "u_saturated_s": float(acc["usat"] * dt),
            "chatter": float(np.sqrt(acc["du"][2] / acc["du"][0])) if acc["du"][0] else 0.0,
            "theta1_final": _finite_or_none(self.last["theta1"]),
            "theta2_final": _finite_or_none(self.last["theta2"]),
            "theta3_final": _finite_or_none(self.last["theta3"]),
            "fault": bool(self.fault_max > 0) if self.fault_max is not None else False,
            "event": event,
            "event_time": event_time,
            "simulated_time": float(self.rows * dt),
        }
        if "dmax" in acc:
            out["peak_force_deviation"] = float(acc["dmax"])
            out["rms_force_deviation"] = float(np.sqrt(acc["d2"] / n))
            out["force_out_of_band_s"] = float(acc["dband"] * dt)
        return out
