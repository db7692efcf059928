"""Plant identification from a logged run: ``arfic identify fit`` and ``arfic identify design``.

Fit
    The log (Parquet or CSV; from a rig or from ``arfic run``) gives time, the
    valve command u and the measured position and chamber pressures (the load
    force or pressure and the load command when there are); velocity is not
    needed.  The scenario gives the model's structure (load model, fixed
    plant numbers, sensors for the noise levels) and the starting values.
    The chosen parameters (default m, b, F_fc0, beta_e, k_qx, C_t and, for the
    load cylinder, k_qxL) minimise the *simulation error*: the plant is run
    open loop from the first sample with the logged u held over each sample
    interval by the simulator's own RK4 (:func:`arfic.plant.dynamics.rk4_advance`,
    the scenario's substeps), and the residuals are the measured minus simulated
    position, pressures and load force, each divided by its sensor's noise σ.
    ``scipy.optimize.least_squares`` (trust-region reflective) minimises them
    from an *equation-error* start: Eqs 1–3 (and the load chamber) are linear
    in (m, b, F_fc0), (β_e, β_e·k_qx, β_e·C_t) and k_qxL given smoothed
    derivatives of the measured signals (Savitzky–Golay), solved by linear
    least squares and used where they are plausible.  Positive parameters are
    fitted as logarithms.  95 % intervals come from the Jacobian at the
    optimum, ``cov = s² (JᵀJ)⁻¹`` with s² the residual variance; simulation
    residuals are correlated in time, so the intervals are indicative (too
    narrow), not exact.
    Samples with a NaN in a used channel or a non-zero flag column (``flag``,
    ``flags``, ``*_flag``, ``flag_*``) are skipped, not refused.

Design
    A valve schedule for an identification experiment: a slow sine that sweeps
    the velocity over the friction curve (|v| up to ~0.15 m/s, the position
    going out and back) plus a Schroeder-phased multisine from 0.5 Hz to 120 Hz
    that excites the hydraulic resonance, with its mean corrected (and its
    amplitude reduced if need be) until the nominal plant and the plants 30 %
    off it stay inside the middle of the stroke.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from arfic.core import portable
from arfic.core.errors import ConfigError
from arfic.plant.dynamics import N_STATE, plant_kernels
from arfic.plant.loads import ThrottlingCylinder
from arfic.core.schedule import Schedule

#: Parameters that can be fitted, their units and typical sizes (for parameters starting at 0).
FITTABLE = {
    "m": ("kg", 100.0),
    "b": ("N*s/m", 1e5),
    "F_fc0": ("N", 1e3),
    "beta_e": ("Pa", 1e9),
    "k_qx": ("m^3/(s*V*sqrt(Pa))", 1e-8),
    "C_t": ("m^5/(N*s)", 1e-13),
    "k_qxL": ("m^3/(s*V*sqrt(Pa))", 1e-8),
}
DEFAULT_FIT = ("m", "b", "F_fc0", "beta_e", "k_qx", "C_t", "k_qxL")
#: A model that explains the log leaves residuals at the sensors' noise (rms ≈ 1 σ); above this many σ
#: it does not (e.g. a prescribed-force load fitted to a cylinder's log: 2000 σ in position).
NOISE_RATIO_MAX = 3.0
A_SLOW = 8.0  # V: the slow sine's starting amplitude (reduced until the stroke is kept)
_CHANNELS = {
    "x_p": ("meas_x_p", "x_p"),
    "P1": ("meas_P1", "P1"),
    "P2": ("meas_P2", "P2"),
    "F_L": ("meas_F_L", "F_L"),
    "u": ("u",),
    "u_L": ("u_L",),
    "t": ("t",),
}


# ----------------------------------------------------------------------------- the log
@dataclasses.dataclass
class Log:
    """The signals of a logged run that identification reads (SI), and which samples to use."""

    t: np.ndarray
    u: np.ndarray
    x_p: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    F_L: np.ndarray | None
    u_L: np.ndarray | None
    valid: np.ndarray
    source: str

    @property
    def n(self) -> int:
        return len(self.t)


def read_log(path: str | Path, plant=None, u_max: float = 10.0) -> Log:
    """Read (bounded: :func:`arfic.io.bounded.read_log_columns`) and check a log: required columns present,
    time increasing; flagged samples marked invalid.  With ``plant`` (:class:`~arfic.plant.PlantParams`),
    a finite, unflagged sample outside the range a controller accepts as plausible
    (:class:`~arfic.control.plausibility.Plausibility`, ``u_max`` [V] the valve's limit) is refused: a log
    with P1 = 1e308 Pa is not a measurement."""
    from arfic.io.bounded import read_log_columns

    path = Path(path)
    cols = read_log_columns(path)

    def pick(key: str, required: bool) -> np.ndarray | None:
        for name in _CHANNELS[key]:
            if name in cols:
                return np.asarray(cols[name], dtype=float)
        if required:
            raise ConfigError(
                "LOG",
                str(path),
                "",
                f"a log with a column {' or '.join(_CHANNELS[key])} (has: {', '.join(sorted(cols)) or 'none'})",
            )
        return None

    t = pick("t", True)
    u, x, P1, P2 = pick("u", True), pick("x_p", True), pick("P1", True), pick("P2", True)
    F_L, u_L = pick("F_L", False), pick("u_L", False)
    if len(t) < 10:
        raise ConfigError("LOG", str(path), "", f"a log of at least 10 samples (has {len(t)})")
    dt = np.diff(t)
    if not (np.all(np.isfinite(t)) and np.all(dt > 0)):
        k = int(np.argmax(~(dt > 0))) if np.any(~(dt > 0)) else int(np.argmax(~np.isfinite(t)))
        raise ConfigError(
            "LOG", str(path), "", f"a log whose time t [s] increases at every sample (not at row {k + 1})"
        )
    valid = np.isfinite(x) & np.isfinite(P1) & np.isfinite(P2)
    if F_L is not None:
        valid &= np.isfinite(F_L)
    unflagged = np.ones(len(t), dtype=bool)
    for name, col in cols.items():
        if name in ("flag", "flags") or name.endswith("_flag") or name.startswith("flag_"):
            unflagged &= np.asarray(col) == 0
    valid &= unflagged
    # u is held over each interval: a lost command is held from the previous sample
    u = _hold(u)
    u_L = _hold(u_L) if u_L is not None else None
    if not np.all(np.isfinite(u)):
        raise ConfigError("LOG", str(path), "V", "a log with a finite valve command u at its first sample")
    if plant is not None:
        from arfic.control.plausibility import Plausibility

        lim = Plausibility().limits(plant, u_max)
        for name, col, unit, (lo, hi) in [
            ("u", u, "V", (-u_max, u_max)),
            ("u_L", u_L, "V", (-u_max, u_max)),
            ("x_p", x, "m", lim["x_p"][:2]),
            ("P1", P1, "Pa", lim["P1"][:2]),
            ("P2", P2, "Pa", lim["P2"][:2]),
            ("F_L", F_L, "N", lim["F_L"][:2]),
        ]:
            if col is None:
                continue
            bad = unflagged & np.isfinite(col) & ((col < lo) | (col > hi))  # a flagged sample is skipped anyway
            if bad.any():
                k = int(np.argmax(bad))
                raise ConfigError(
                    f"LOG {path}: {name}[row {k + 1}]",
                    float(col[k]),
                    unit,
                    f"within [{lo:.6g}, {hi:.6g}] {unit} (the range a controller accepts as plausible "
                    "for this plant; see controller.plausibility)",
                )
    return Log(t, u, x, P1, P2, F_L, u_L, valid, str(path))


def _hold(a: np.ndarray) -> np.ndarray:
    """NaN samples replaced by the previous finite one."""
    a = np.asarray(a, dtype=float).copy()
    bad = ~np.isfinite(a)
    if bad.any():
        idx = np.where(~bad, np.arange(len(a)), 0)
        np.maximum.accumulate(idx, out=idx)
        a = a[idx]
    return a


def _sample(schedule: Schedule, t: np.ndarray) -> np.ndarray:
    """A schedule's values at the times ``t`` [s]."""
    from arfic.core.schedule import schedule_eval

    packed = schedule.pack()
    return np.array([schedule_eval(packed, float(tt)) for tt in t])


# ----------------------------------------------------------------------------- the model's run
def _simulate_log(rk4, x0, t, U, UL, F, p, load, n_sub, out):
    """Open-loop run over the log's sample times, u (and u_L, f) held over each interval; NaN after an event.

    ``rk4`` is the load kind's compiled RK4 (:func:`arfic.plant.dynamics.plant_kernels`), the
    simulator's own; one call per sample interval.
    """
    x = x0.copy()
    n = len(t)
    out[:] = np.nan
    for k in range(n):
        out[k] = x
        if k + 1 < n:
            if rk4(x, float(U[k]), (float(UL[k]), float(F[k])), (t[k + 1] - t[k]) / n_sub, n_sub, p, load) != 0:
                break
    return out


class Problem:
    """The simulation-error problem of one log under one scenario (the model's structure)."""

    def __init__(self, log: Log, sc, names: tuple[str, ...]) -> None:
        for nm in names:
            if nm not in FITTABLE:
                raise ConfigError("--params", nm, "", f"a subset of {', '.join(FITTABLE)}")
        if len(set(names)) != len(names):
            raise ConfigError("--params", ",".join(names), "", "each name once")
        self.cylinder = isinstance(sc.load, ThrottlingCylinder)
        if "k_qxL" in names and not self.cylinder:
            names = tuple(n for n in names if n != "k_qxL")
        if not names:
            raise ConfigError(
                "--params", "", "", f"at least one of {', '.join(FITTABLE)} (k_qxL only with the load cylinder)"
            )
        self.log, self.sc, self.names = log, sc, names
        self.plant0 = sc.plant
        self.act0 = sc.actuator(plant=sc.plant)
        self.act0.require_paper_states("identification")
        _, self.load, dist = self.act0.packed
        self.rk4 = plant_kernels(type(sc.load)).rk4_advance
        t = log.t - log.t[0]
        if log.u_L is not None and self.cylinder:
            self.UL = log.u_L
        elif self.cylinder:
            self.UL = _sample(sc.load.u_L, t)
        elif hasattr(sc.load, "force"):
            self.UL = _sample(sc.load.force, t)
        else:
            self.UL = np.zeros(log.n)
        self.F = _sample(sc.disturbance, t)
        self.t = np.ascontiguousarray(log.t)
        s = sc.sensors
        realistic = s.profile == "realistic"
        self.sx = math.hypot(s.position_noise, s.position_resolution / math.sqrt(12)) if realistic else 1e-6
        self.sp = s.pressure_noise if realistic else 1e4
        self.use_F = log.F_L is not None and self.cylinder
        self.sF = self.plant0.A3 * self.sp
        self.valid = log.valid.copy()
        self.start = np.array([getattr(self.plant0, nm) for nm in names], dtype=float)
        self.log_scale = self.start > 0
        self.typical = np.array([FITTABLE[nm][1] for nm in names])
        self.out = np.empty((log.n, N_STATE))
        self.n_sub = int(sc.substeps)
        self.n_use = log.n  # samples simulated and compared (a prefix while the horizon grows)
        # The initial state is fitted too (offsets of x_p, P1, P2, P_L from the first sample): a 20 kPa
        # error in the starting pressures would shift the simulated position for the whole log.
        self.n_par = len(names)
        self.extra_scale = np.array([1e-6, 1e4, 1e4] + ([1e4] if self.cylinder else []))

    # θ ↔ parameters
    def values(self, th: np.ndarray) -> np.ndarray:
        th = th[: self.n_par]
        return np.where(self.log_scale, self.start * np.exp(np.where(self.log_scale, th, 0.0)), th * self.typical)

    def theta(self, values: np.ndarray) -> np.ndarray:
        """The fitted parameters' part of θ for ``values`` (initial-state offsets zero)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            th = np.where(
                self.log_scale, np.log(np.where(self.log_scale, values / self.start, 1.0)), values / self.typical
            )
        return np.concatenate([th, np.zeros(len(self.extra_scale))])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        n_x = len(self.extra_scale)
        lo = np.concatenate([np.where(self.log_scale, math.log(0.2), 0.0), np.full(n_x, -np.inf)])
        hi = np.concatenate([np.where(self.log_scale, math.log(5.0), np.inf), np.full(n_x, np.inf)])
        return lo, hi

    def plant(self, values: np.ndarray):
        return self.plant0.replace(**{nm: float(v) for nm, v in zip(self.names, values)})

    def initial_state(self, plant, offsets: np.ndarray) -> np.ndarray:
        """The first valid sample (at rest) plus the fitted offsets ``offsets`` (SI)."""
        lg = self.log
        i0 = int(np.argmax(self.valid))
        PL = (lg.F_L[i0] / plant.A3) if (self.use_F and np.isfinite(lg.F_L[i0])) else plant.initial_state()[4]
        x0 = np.array([lg.x_p[i0], 0.0, lg.P1[i0], lg.P2[i0], PL])
        x0[[0, 2, 3, 4][: len(offsets)]] += offsets
        return x0

    def simulate(self, values: np.ndarray, offsets: np.ndarray | None = None) -> np.ndarray:
        plant = self.plant(values)
        offsets = np.zeros(len(self.extra_scale)) if offsets is None else offsets
        act = dataclasses.replace(self.act0, plant=plant)
        p, load, _ = act.packed
        n = self.n_use
        _simulate_log(
            self.rk4,
            self.initial_state(plant, offsets),
            self.t[:n],
            self.log.u[:n],
            self.UL[:n],
            self.F[:n],
            p,
            load,
            self.n_sub,
            self.out[:n],
        )
        return self.out[:n]

    def residuals(self, th: np.ndarray) -> np.ndarray:
        try:
            X = self.simulate(self.values(th), th[self.n_par :] * self.extra_scale)
        except ConfigError:  # a parameter set the plant refuses
            X = np.full((self.n_use, N_STATE), np.nan)
        lg, v = self.log, self.valid.copy()
        v[self.n_use :] = False
        X = np.concatenate([X, np.zeros((self.log.n - self.n_use, N_STATE))]) if self.n_use < self.log.n else X
        parts = [(X[v, 0] - lg.x_p[v]) / self.sx, (X[v, 2] - lg.P1[v]) / self.sp, (X[v, 3] - lg.P2[v]) / self.sp]
        if self.use_F:
            parts.append((self.plant0.A3 * X[v, 4] - lg.F_L[v]) / self.sF)
        r = np.concatenate(parts)
        return np.where(np.isfinite(r), r, 1e6)  # a diverged run is a very bad fit, not an error


# ----------------------------------------------------------------------------- equation error
def equation_error_start(pb: Problem) -> dict[str, float]:
    """Estimates from Eqs 1–3 and the load chamber with smoothed derivatives (linear least squares)."""
    from scipy.signal import savgol_filter

    lg, pl = pb.log, pb.plant0
    dt = float(np.median(np.diff(lg.t)))
    win = max(7, int(round(0.02 / dt)) | 1)
    v_ok = pb.valid
    x = _hold(np.where(v_ok, lg.x_p, np.nan))
    P1 = _hold(np.where(v_ok, lg.P1, np.nan))
    P2 = _hold(np.where(v_ok, lg.P2, np.nan))
    v = savgol_filter(x, win, 3, deriv=1, delta=dt)
    a = savgol_filter(x, win, 3, deriv=2, delta=dt)
    dP1 = savgol_filter(P1, win, 3, deriv=1, delta=dt)
    dP2 = savgol_filter(P2, win, 3, deriv=1, delta=dt)
    P1s, P2s = savgol_filter(P1, win, 3), savgol_filter(P2, win, 3)
    FL = savgol_filter(_hold(np.where(v_ok, lg.F_L, np.nan)), win, 3) if pb.use_F else np.array([pl.A3 * 0.0] * lg.n)
    use = v_ok.copy()
    use[:win] = use[-win:] = False
    out: dict[str, float] = {}
    # Eq 1: m a + b v + F_fc0 tanh(η v) = A1 P1 − A2 P2 − F_L + G + f
    rhs1 = pl.A1 * P1s - pl.A2 * P2s - FL + pl.G + pb.F
    M = np.column_stack([a, v, np.tanh(pl.eta * v)])[use]
    sol, *_ = np.linalg.lstsq(M, rhs1[use], rcond=None)
    out.update(m=sol[0], b=sol[1], F_fc0=sol[2])
    # Eqs 2–3: V Ṗ / β = Q(k_qx) ∓ A v − C_t (P1 − P2), linear in (1/β, k_qx, C_t)
    u = lg.u
    from arfic.plant.dynamics import orifice_flows

    g1 = np.empty(lg.n)
    g2 = np.empty(lg.n)
    for k in range(lg.n):
        q1, q2 = orifice_flows(u[k], P1s[k], P2s[k], 1.0, pl.P_s, pl.P_t, pl.dp_transition)
        g1[k], g2[k] = q1, q2
    V1 = pl.V01 + pl.A1 * x
    V2 = pl.V02 - pl.A2 * x
    dP = P1s - P2s
    M = np.vstack([np.column_stack([V1 * dP1, -g1, dP])[use], np.column_stack([V2 * dP2, g2, -dP])[use]])
    y = np.concatenate([-pl.A1 * v[use], pl.A2 * v[use]])
    sol, *_ = np.linalg.lstsq(M, y, rcond=None)
    if sol[0] > 0:
        out.update(beta_e=1.0 / sol[0], k_qx=sol[1], C_t=max(sol[2], 0.0))
    if pb.cylinder and pb.use_F:
        PL = FL / pl.A3
        dPL = savgol_filter(PL, win, 3, deriv=1, delta=dt)
        VL = pl.V_L0 - pl.A3 * x
        beta = out.get("beta_e", pl.beta_e)
        from arfic.core.cache import entry
        from arfic.plant.dynamics import ssqrt

        gL = np.abs(pb.UL) * np.array([entry(ssqrt)(P - pl.P_t, pl.dp_transition) for P in PL])
        lhs = pl.A3 * v - VL * dPL / beta
        den = float(np.dot(gL[use], gL[use]))
        if den > 0:
            out["k_qxL"] = float(np.dot(gL[use], lhs[use]) / den)
    return out


# ----------------------------------------------------------------------------- the fit
@dataclasses.dataclass
class FitResult:
    names: tuple[str, ...]
    values: np.ndarray
    ci95: np.ndarray
    start: np.ndarray
    equation_error: dict[str, float]
    rms: dict[str, float]
    rms_over_noise: dict[str, float]
    at_bounds: tuple[str, ...]
    cost: float
    nfev: int
    seconds: float
    samples_used: int
    samples_skipped: int
    message: str
    simulated: np.ndarray

    @property
    def explains_log(self) -> bool:
        """Residuals within :data:`NOISE_RATIO_MAX` sensor σ and no parameter stopped at ×0.2 or ×5 of its start."""
        return not self.at_bounds and all(r <= NOISE_RATIO_MAX for r in self.rms_over_noise.values())

    def to_dict(self) -> dict[str, Any]:
        return {
            "parameters": {
                nm: {"value": float(v), "ci95": [float(lo), float(hi)], "unit": FITTABLE[nm][0], "start": float(s)}
                for nm, v, (lo, hi), s in zip(self.names, self.values, self.ci95, self.start)
            },
            "equation_error_start": {k: float(v) for k, v in self.equation_error.items()},
            "criterion": "simulation error (least squares, residuals divided by each sensor's noise)",
            "rms_error": self.rms,
            "rms_error_over_noise": self.rms_over_noise,
            "at_bounds": list(self.at_bounds),
            "explains_log": self.explains_log,
            "cost": self.cost,
            "function_evaluations": self.nfev,
            "fit_seconds": self.seconds,
            "samples_used": self.samples_used,
            "samples_skipped": self.samples_skipped,
            "message": self.message,
        }


def fit(log: Log, sc, names: tuple[str, ...] = DEFAULT_FIT, *, equation_start: bool = True) -> FitResult:
    """Fit ``names`` of ``sc``'s ``[plant]`` to ``log`` (module docstring)."""
    portable.warn_if_unpinned("identify fit (least squares)")
    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    pb = Problem(log, sc, names)
    names = pb.names
    if pb.valid.sum() < 10:
        raise ConfigError("LOG", log.source, "", "a log with at least 10 samples that are neither NaN nor flagged")
    lo, hi = pb.bounds()
    th0 = np.zeros(len(names) + len(pb.extra_scale))
    th0[: len(names)][~pb.log_scale] = pb.start[~pb.log_scale] / pb.typical[~pb.log_scale]
    ee = equation_error_start(pb) if equation_start else {}
    cand = th0.copy()
    for i, nm in enumerate(names):
        val = ee.get(nm)
        if val is None or not math.isfinite(val):
            continue
        if pb.log_scale[i] and 0.5 < val / pb.start[i] < 2.0:
            cand[i] = math.log(val / pb.start[i])
        elif not pb.log_scale[i] and val >= 0:
            cand[i] = val / pb.typical[i]
    # the equation-error values are used only where they fit the log better than the nominal ones
    r_nom, r_ee = pb.residuals(th0), pb.residuals(cand)
    start = cand if np.dot(r_ee, r_ee) < np.dot(r_nom, r_nom) else th0
    start = np.clip(start, lo, hi)
    # The horizon grows (a quarter, half, all of the log): a long simulation-error fit from a poor
    # start has local minima (a drifting position); each stage starts from the previous optimum.
    nfev = 0
    for frac in (0.25, 0.5, 1.0):
        pb.n_use = max(10, int(frac * log.n))
        # scipy's default step, √eps·max(1, |θ|): a relative diff_step shrinks to nothing at θ ≈ 0 (the
        # nominal values), where the Jacobian then came out zero and the fit stopped at its start
        sol = least_squares(
            pb.residuals,
            start,
            bounds=(lo, hi),
            method="trf",
            x_scale=1.0,
            xtol=1e-10,
            ftol=1e-10,
            gtol=1e-10,
            max_nfev=200,
        )
        start, nfev = sol.x, nfev + sol.nfev
    values = pb.values(sol.x)
    J = sol.jac
    dof = max(len(sol.fun) - len(sol.x), 1)
    s2 = 2.0 * sol.cost / dof
    cov = s2 * np.linalg.pinv(J.T @ J)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    # within the parameters' bounds (C_t ≥ 0): a linear interval would otherwise cross them
    ci = np.column_stack(
        [
            np.maximum(pb.values(sol.x - 1.96 * se), pb.values(lo)),
            np.minimum(pb.values(sol.x + 1.96 * se), pb.values(hi)),
        ]
    )
    X = pb.simulate(values, sol.x[len(names) :] * pb.extra_scale).copy()
    v = pb.valid
    rms = {
        "x_p_m": float(np.sqrt(np.nanmean((X[v, 0] - log.x_p[v]) ** 2))),
        "P1_Pa": float(np.sqrt(np.nanmean((X[v, 2] - log.P1[v]) ** 2))),
        "P2_Pa": float(np.sqrt(np.nanmean((X[v, 3] - log.P2[v]) ** 2))),
    }
    if pb.use_F:
        rms["F_L_N"] = float(np.sqrt(np.nanmean((pb.plant0.A3 * X[v, 4] - log.F_L[v]) ** 2)))
    sigma = {"x_p_m": pb.sx, "P1_Pa": pb.sp, "P2_Pa": pb.sp, "F_L_N": pb.sF}
    over = {k: r / sigma[k] for k, r in rms.items()}
    th = sol.x[: len(names)]
    stuck = pb.log_scale & ((th <= lo[: len(names)] + 1e-6) | (th >= hi[: len(names)] - 1e-6))  # C_t = 0 is physical
    at_bounds = tuple(nm for nm, b in zip(names, stuck) if b)
    return FitResult(
        names,
        values,
        ci,
        pb.start,
        ee,
        rms,
        over,
        at_bounds,
        float(sol.cost),
        int(nfev),
        time.perf_counter() - t0,
        int(v.sum()),
        int((~v).sum()),
        str(sol.message),
        X,
    )


def fitted_scenario(sc, result: FitResult) -> dict:
    """The scenario file's data with the fitted values in ``[plant]`` (and no ``[plant_scale]``)."""
    data = dict(sc.source)
    plant = dict(data.get("plant", {}))
    plant.update({nm: float(v) for nm, v in zip(result.names, result.values)})
    data["plant"] = plant
    data.pop("plant_scale", None)
    data["name"] = f"{sc.name}_fitted"
    return data


def plot_fit(path: Path, log: Log, result: FitResult, A3: float) -> None:
    """Measured against fitted position, pressures and load force."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend is left alone

    X = result.simulated
    t = log.t - log.t[0]
    rows = [("x_p [m]", log.x_p, X[:, 0]), ("P1 [Pa]", log.P1, X[:, 2]), ("P2 [Pa]", log.P2, X[:, 3])]
    if log.F_L is not None:
        rows.append(("F_L [N]", log.F_L, A3 * X[:, 4]))
    fig = Figure(figsize=(8, 2.2 * len(rows)))
    axes = fig.subplots(len(rows), 1, sharex=True)
    for ax, (label, meas, sim) in zip(axes, rows):
        ax.plot(t, meas, lw=0.6, label="measured")
        ax.plot(t, sim, lw=0.8, label="fitted model")
        ax.set_ylabel(label)
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


# ----------------------------------------------------------------------------- design
def design(sc, *, duration: float = 10.0, seed: int = 0, rate: float = 1000.0) -> dict:
    """An identification experiment for ``sc``'s plant and load as scenario data (module docstring)."""
    from arfic.simulation.simulate import simulate
    from arfic.control.open_loop import OpenLoop

    if not (math.isfinite(duration) and 2.0 <= duration <= 600.0):
        raise ConfigError("--duration", duration, "s", "a duration in [2, 600] s")
    rng = np.random.default_rng(seed)
    dt_s = 1.0 / 500.0  # the schedule's sampling (linear interpolation in between)
    t = np.arange(0.0, duration + dt_s / 2, dt_s)
    f_lo = 1.0 / duration * 2.0  # two slow cycles: out and back twice
    freqs = np.geomspace(0.5, 120.0, 40)
    k = np.arange(1, len(freqs) + 1)
    phases = -np.pi * k * (k - 1) / len(freqs) + rng.uniform(-0.2, 0.2, len(freqs))  # Schroeder
    ms = np.sum(np.sin(2 * np.pi * freqs[:, None] * t[None, :] + phases[:, None]), axis=0)
    ms /= np.sqrt(np.mean(ms**2))
    taper = np.clip(t / 0.2, 0, 1) * np.clip((duration - t) / 0.2, 0, 1)

    def schedule(a_lo: float, a_ms: float, offset: float) -> np.ndarray:
        return taper * (a_lo * np.sin(2 * np.pi * f_lo * t) + a_ms * ms + offset)

    plant = sc.plant
    margin_lo, margin_hi = 0.8 * plant.x_min, 0.8 * plant.x_max  # x_p = 0 is the start position
    a_lo, a_ms, offset = A_SLOW, 0.6, 0.0
    corners = [plant] + [plant.scaled(m=s, b=s, F_fc0=s, beta_e=1 / s, k_qx=s) for s in (0.7, 1.3)]
    for _ in range(12):
        u = schedule(a_lo, a_ms, offset)
        sched = Schedule(tuple(t.tolist()), tuple(u.tolist()), "linear", name="controller.schedule")
        worst_lo, worst_hi, drift = np.inf, -np.inf, 0.0
        ok = True
        for pl in corners:
            res = simulate(
                OpenLoop(schedule=sched, dt=1.0 / rate, u_max=10.0),
                actuator=sc.actuator(plant=pl),
                duration=duration,
                dt=1.0 / rate,
                substeps=sc.substeps,
            )
            x = res["x_p"]
            ok &= res.completed
            worst_lo, worst_hi = min(worst_lo, x.min()), max(worst_hi, x.max())
            if pl is plant:
                drift = x[-1] - x[0]
        if ok and worst_lo > margin_lo and worst_hi < margin_hi and abs(drift) < 0.02:
            break
        # mean-velocity correction of the nominal drift, and less amplitude if the stroke is exceeded
        offset -= drift / duration / 0.03
        if not ok or worst_lo <= margin_lo or worst_hi >= margin_hi:
            a_lo *= 0.8
    else:
        raise ConfigError(
            "scenario",
            sc.name,
            "",
            "a plant and load for which an experiment inside the stroke could be designed (none found in 12 attempts)",
        )
    data = dict(sc.source)
    for key in ("reference", "controller", "calibration", "metrics", "plant_scale"):
        data.pop(key, None)
    data.update(
        name=f"{sc.name}_identification",
        duration=float(duration),
        control_rate=float(rate),
        description=(
            f"identification experiment: slow sine {a_lo:.3g} V at {f_lo:.3g} Hz + multisine "
            f"{a_ms:.3g} V rms 0.5-120 Hz, offset {offset:.3g} V (arfic identify design, seed {seed})"
        ),
    )
    data["controller"] = {
        "kind": "open_loop",
        "u_max": 10.0,
        "schedule": {"times": [float(x) for x in t], "values": [float(x) for x in u], "interpolation": "linear"},
    }
    data["reference"] = {"kind": "constant", "value": 0.0}
    data["metrics"] = {"settle_time": 0.0, "force_reference": "none"}
    return data
