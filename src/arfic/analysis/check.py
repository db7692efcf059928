"""``arfic check``: the paper's gain conditions (Eqs 18, 26) and the sampled loop's stability.

Conditions, each reported with its numbers:

* **Eq 18** ``k2s1 ≥ (‖C_φ2 Γ φ2‖² + k2) / (θ1min A1)`` and **Eq 26**
  ``k3s1 ≥ (k3 + ‖∂α2/∂θ̂ C_θ3‖² + ‖C_φ3 Γ φ3‖²) / θ3min``, with the paper's
  coupling ``c_φkl² ≥ 3 w_k w3 / (4 c_θ3l²)`` (Sec. 4.4).  The paper leaves k2,
  k3, C_φ and C_θ open; with ``c_l = c_θ3l²`` and the smallest allowed C_φ the
  two margins are

      k2(c) = θ1min A1 k2s1 − Σ_l (3/4) w2 w3 Γ_l² φ2l² / c_l
      k3(c) = θ3min k3s1 − Σ_l [c_l (∂α2/∂θ̂_l)² + (3/4) w3² Γ_l² φ3l² / c_l]

  and the report gives the c that maximises min(k2, k3) (the decay rate λ_V
  = 2 min{k2, k3} of Eq 31), i.e. the largest k2, k3 the gains allow.  φ2, φ3
  and ∂α2/∂θ̂ are taken, in absolute value, at their largest over the
  scenario's operating points (steady motion) and over the corners of the
  projection box θ̂ ∈ [θmin, θmax].  Each condition holds when its k > 0.
* **Sampled closed loop**: the spectral radius ρ of the linearised closed loop
  over one control period (:mod:`arfic.analysis.closed_loop`) at every
  operating point; it holds when ρ < 1 and the valve is not saturated there.
* **Noise-driven drift** (realistic sensors, the paper's literal ARC law): the sensor noise
  gives the adaptation a mean drift that the frozen-θ̂ loop above does not see; following it
  from θ̂(0) (:func:`~arfic.analysis.closed_loop.drift_path`), the loop must stay stable until
  θ̂ reaches a projection bound (or for an hour).  Not applied to the robust law, whose
  observers and σ-modification stop the drift in hour-long runs (docs/robustness.md) and for
  which the second-order drift estimate is not validated against simulation.  The stationary
  spread of the velocity and of the valve voltage under the noise is reported for every law.

The operating points are the scenario's velocity levels (a sine's offset and
extremes, a table's values; zero left out) times its load levels (the load
command's values), at the start position, at the farthest positions the velocity command
travels to within the run and where the oil columns are softest between them (:func:`positions`):
a loop stable at the start can lose its stability further along (a 30 Hz valve and 2 periods of
delay under the robust ARC on the Fig 5 sine, ideal sensors, v_ref = 0.01 m/s: ρ = 0.9993 at the
start and 0.9991 at the end of the travel, 0.6 m, but 1.0102 at the softest point, 0.36 m; the
simulated error grows by about 1.010 a period, at 30 Hz, from x_p ≈ 0.3 m).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from arfic.analysis.closed_loop import (
    DYNAMIC_STATE,
    DriftPath,
    NoiseResponse,
    PeriodMap,
    Stability,
    discrete_stability,
    drift_path,
    noise_response,
)
from arfic.core.cache import entry, njit
from arfic.control.arc import ARC_P, ARC_S, alpha2_terms
from arfic.core.errors import ConfigError
from arfic.plant.loads import PrescribedForce, SpringDamper, ThrottlingCylinder
from arfic.simulation.references import Sine, reference_eval

MAX_POINTS = 12


def operating_points(sc) -> list[tuple[float, float]]:
    """``(v_ref [m/s], load input)`` pairs at which a scenario runs in steady motion."""
    ref = sc.reference
    if isinstance(ref, Sine):
        vs = [ref.offset - ref.amplitude, ref.offset, ref.offset + ref.amplitude]
    else:
        vs = list(ref.schedule.values)
    vs = sorted({float(v) for v in vs if abs(v) > 1e-6})
    if isinstance(sc.load, ThrottlingCylinder):
        loads = sorted({float(u) for u in sc.load.u_L.values}, key=abs)
    elif isinstance(sc.load, PrescribedForce):
        loads = sorted({float(f) for f in sc.load.force.values})
    else:
        loads = [0.0]
    if not vs:
        raise ConfigError(
            "reference",
            "zero velocity",
            "m/s",
            "a scenario with a non-zero velocity command "
            "for a linearised check (the valve is not differentiable at u = 0)",
        )
    pts = list(itertools.product(vs, loads))
    if len(pts) > MAX_POINTS:  # keep the extremes and an even spread
        idx = np.unique(np.linspace(0, len(pts) - 1, MAX_POINTS).round().astype(int))
        pts = [pts[i] for i in idx]
    return pts


#: A position the command travels to is checked when it is this far from the start, m.
TRAVEL_MIN = 0.01


def positions(sc) -> list[float]:
    """Where the plant is held [m]: the start position, then the farthest positions on either side that
    the velocity command reaches over the run (∫ẋ_d dt at the control rate, within the stroke less
    :data:`TRAVEL_MIN`) and the position between them where the oil columns are softest (the smallest
    β_e·(A1²/V1 + A2²/V2 + A3²/V_L) on 101 points, the load chamber's term for a cylinder), each when
    at least TRAVEL_MIN from those before it.  A spring–damper: only just before its contact
    (:func:`_position`)."""
    start = _position(sc)
    if isinstance(sc.load, SpringDamper):
        return [start]
    lo, hi = entry(_travel)(sc.reference.pack(), int(round(sc.duration / sc.dt)), sc.dt, start)
    p = sc.true_plant
    lo, hi = max(lo, p.x_min + TRAVEL_MIN), min(hi, p.x_max - TRAVEL_MIN)
    chamber = isinstance(sc.load, ThrottlingCylinder)

    def stiffness(xp: float) -> float:  # N/m over β_e
        k = p.A1**2 / (p.V01 + p.A1 * xp) + p.A2**2 / (p.V02 - p.A2 * xp)
        return k + (p.A3**2 / (p.V_L0 - p.A3 * xp) if chamber else 0.0)

    soft = min((lo + (hi - lo) * i / 100 for i in range(101)), key=stiffness)
    out = [start]
    for xp in (hi, lo, soft):
        if all(abs(xp - q) >= TRAVEL_MIN for q in out):
            out.append(float(xp))
    return out


@njit(cache=True)
def _travel(ref: np.ndarray, n: int, dt: float, start: float) -> tuple[float, float]:
    """The lowest and highest position [m] of ``start + Σ ẋ_d(k·dt)·dt`` over the ``n`` control periods."""
    out = np.zeros(3)
    x, lo, hi = start, start, start
    for k in range(n):
        reference_eval(ref, k * dt, out)
        x += out[0] * dt
        if x < lo:
            lo = x
        if x > hi:
            hi = x
    return lo, hi


def _load_text(unit: str, w: float) -> str:
    """An operating point's load input with its meaning and unit: ``u_L = -1 V``, ``force 15000 N``."""
    return {"V": f"u_L = {w:g} V", "N": f"force {w:g} N"}.get(unit, f"{w:g}")


def _position(sc) -> float:
    """Where the plant is held: the start position, or just before a spring's contact."""
    if isinstance(sc.load, SpringDamper) and sc.load.contact_position <= 0.0:
        return max(sc.load.contact_position - 0.01, 0.5 * (sc.true_plant.x_min + sc.load.contact_position))
    return 0.0


@dataclass
class GainCondition:
    """Eq 18 or Eq 26 at the worst operating point and estimate."""

    equation: str
    gain: str
    value: float
    unit: str
    k_max: float
    required: float
    terms: dict = field(default_factory=dict)

    @property
    def holds(self) -> bool:
        return self.k_max > 0.0


def _regressors(pm: PeriodMap, z: np.ndarray, theta: tuple[float, float, float]) -> tuple[np.ndarray, ...]:
    """|φ2|, |φ3| and |∂α2/∂θ̂| (Eqs 19, 27, 24) at the steady point ``z`` with estimates ``theta``.

    The same expressions as :func:`arfic.control.arc.arc_core`, with ẍ_s = Ḟ_L = 0 (steady motion).
    """
    p = pm.params
    meas, cstate = pm.measure(z)
    x2, P1, P2, F_L = meas[2], meas[3], meas[4], meas[5]
    th1, th2, th3 = theta
    w = z[pm.names.index("w")] if "w" in pm.names else 0.0
    xs = pm.v_ref - w
    w2, w3 = p[ARC_P.w2], p[ARC_P.w3]
    _, d_x2, _, _, _, d_int, d_th1, d_th2, x2eq, z2 = entry(alpha2_terms)(
        p, x2, F_L, xs, 0.0, cstate[ARC_S.integ], th1, th2
    )
    A1 = p[ARC_P.A1]
    x3b = P1 - p[ARC_P.A2] / A1 * P2
    Phi = A1 * x3b - p[ARC_P.b] * x2 - F_L + p[ARC_P.G] - p[ARC_P.F_fc0] * math.tanh(p[ARC_P.eta] * x2)
    a2c_dot = d_x2 * (th1 * Phi + th2) + d_int * (x2 - xs)
    phi2 = np.array([(x2eq - th2) / th1, 1.0, 0.0])
    phi3 = np.array([w2 / w3 * A1 * z2 - d_x2 * Phi, -d_x2, (a2c_dot - w2 / w3 * th1 * A1 * z2) / th3])
    return np.abs(phi2), np.abs(phi3), np.abs(np.array([d_th1, d_th2, 0.0]))


def _margins(K2: float, K3: float, a: np.ndarray, b: np.ndarray, d: np.ndarray) -> tuple[float, float, np.ndarray]:
    """max over c of min(k2(c), k3(c)) (module docstring): ``(k2, k3, c_θ3 diagonal)``.

    For a weight λ the c minimising λ(K2 − k2) + (1 − λ)(K3 − k3) is
    c_l² = (λ a_l + (1 − λ) b_l) / ((1 − λ) d_l); λ is scanned over [0, 1), all 1000 values at once
    (each the same float operations, in the same order, as one λ at a time); the first best λ wins.
    """
    lam = np.linspace(0.0, 0.999, 1000)[:, None]
    num = lam * a + (1.0 - lam) * b
    use = (num != 0.0) & (d != 0.0)  # num = 0: c_l → 0 costs nothing; d = 0: c_l → ∞ costs nothing
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(use, np.sqrt(num / ((1.0 - lam) * d)), np.where(num != 0.0, np.inf, 0.0))
        k2, k3 = np.full(len(lam), K2), np.full(len(lam), K3)
        for l in range(3):
            k2 = k2 - np.where(use[:, l], a[l] / c[:, l], 0.0)
            k3 = k3 - np.where(use[:, l], c[:, l] * d[l] + b[l] / c[:, l], 0.0)
    m = np.where(k3 < k2, k3, k2)  # Python's min(k2, k3)
    i = 0 if np.isnan(m[0]) else int(np.argmax(np.where(np.isnan(m), -np.inf, m)))
    return k2[i], k3[i], c[i].copy()


def gain_conditions(pms: list[PeriodMap], zs: list[np.ndarray], arc, theta0) -> tuple[GainCondition, GainCondition]:
    """Eqs 18 and 26 for the ARC gains ``arc`` (:class:`ARCParams`) over the steady points ``zs``.

    The conditions use φ at the estimates ``theta0`` (θ̂(0)); the same margins
    with θ̂ anywhere in the projection box are reported as ``*_box`` (the paper's
    gains do not meet Eq 26 at θ̂1 = θ1min, where ∂α2/∂θ̂2 = −1/(θ̂1 A1) is largest).
    """
    A1 = float(pms[0].params[ARC_P.A1])
    lo, hi = arc.theta_min, arc.theta_max
    g = np.asarray(arc.gamma)
    K2 = lo[0] * A1 * arc.k2s1
    K3 = lo[2] * arc.k3s1_value

    def worst(thetas):
        phi2, phi3, dth = np.zeros(3), np.zeros(3), np.zeros(3)
        for pm, z in zip(pms, zs):
            for th in thetas:
                a, b, c = _regressors(pm, z, th)
                phi2, phi3, dth = np.maximum(phi2, a), np.maximum(phi3, b), np.maximum(dth, c)
        a = 0.75 * arc.w2 * arc.w3 * (g * phi2) ** 2
        b = 0.75 * arc.w3 * arc.w3 * (g * phi3) ** 2
        return phi2, phi3, dth, _margins(K2, K3, a, b, dth**2)

    phi2, phi3, dth, (k2, k3, c) = worst([tuple(theta0)])
    *_, (k2b, k3b, _) = worst(list(itertools.product((lo[0], hi[0]), (lo[1], hi[1]), (lo[2], hi[2]))))
    c_list = [float(x) if np.isfinite(x) else None for x in np.sqrt(c)]
    eq18 = GainCondition(
        "Eq 18",
        "k2s1",
        arc.k2s1,
        "Pa*s/m",
        k2,
        (K2 - k2) / (lo[0] * A1),
        {"phi2_max": phi2.tolist(), "c_theta3": c_list, "largest_k_box": k2b},
    )
    eq26 = GainCondition(
        "Eq 26",
        "k3s1",
        arc.k3s1_value,
        "1/(Pa*s)",
        k3,
        (K3 - k3) / lo[2],
        {"phi3_max": phi3.tolist(), "dalpha2_dtheta_max": dth.tolist(), "c_theta3": c_list, "largest_k_box": k3b},
    )
    return eq18, eq26


@dataclass
class CheckReport:
    """What :func:`check` found: the gain conditions (ARC-based controllers) and the loop's stability."""

    scenario: str
    controller: str
    dt: float
    eq18: GainCondition | None
    eq26: GainCondition | None
    stability: list[Stability]
    failures: list[str] = field(default_factory=list)
    noise: list[NoiseResponse] = field(default_factory=list)  #: realistic sensors, at θ̂(0)
    drift: list[DriftPath] = field(default_factory=list)  #: realistic sensors, adaptive: a condition
    load_unit: str = ""  #: unit of the operating points' load input: "V" (load valve u_L), "N" (force) or ""

    @property
    def passed(self) -> bool:
        conds = [c.holds for c in (self.eq18, self.eq26) if c is not None]
        return (
            all(conds)
            and all(s.stable for s in self.stability)
            and all(d.holds for d in self.drift)
            and not self.failures
        )

    def to_dict(self) -> dict:
        def cond(c):
            if c is None:
                return None
            return {
                "equation": c.equation,
                "gain": c.gain,
                "value": c.value,
                "unit": c.unit,
                "largest_k": c.k_max,
                "k_unit": "1/s",
                "required_for_k_to_0": c.required,
                "holds": c.holds,
                **c.terms,
            }

        return {
            "scenario": self.scenario,
            "controller": self.controller,
            "control_period_s": self.dt,
            "eq18": cond(self.eq18),
            "eq26": cond(self.eq26),
            "sampled_loop": [
                {
                    "v_ref": s.v_ref,
                    "load_input": s.load_input,
                    "u": s.u,
                    "spectral_radius": s.spectral_radius,
                    "margin": s.margin,
                    "saturated": s.saturated,
                    "stable": s.stable,
                    "x_p": s.x_p,
                }
                for s in self.stability
            ],
            "load_input_unit": self.load_unit,
            "failures": self.failures,
            "passed": self.passed,
            "sensor_noise": [
                {
                    "v_ref": r.v_ref,
                    "load_input": r.load_input,
                    "v_std_m_s": r.v_std,
                    "u_std_V": r.u_std,
                    "chatter_V": r.chatter,
                    "theta_drift_per_s": list(r.theta_rate),
                    "time_to_projection_bound_s": r.time_to_bound,
                }
                for r in self.noise
            ],
            "noise_drift": [
                {
                    "v_ref": d.v_ref,
                    "load_input": d.load_input,
                    "seconds": d.seconds,
                    "end": d.end,
                    "theta_end": list(d.theta_end),
                    "holds": d.holds,
                }
                for d in self.drift
            ],
        }

    def lines(self) -> list[str]:
        """The report as text, one condition a line."""
        out = [f"{self.scenario}: controller {self.controller}, control period {self.dt * 1e3:g} ms"]
        forms = {
            "Eq 18": "(|C_phi2 Gamma phi2|^2 + k2)/(theta1_min A1)",
            "Eq 26": "(k3 + |dalpha2/dtheta C_theta3|^2 + |C_phi3 Gamma phi3|^2)/theta3_min",
        }
        for c, k in ((self.eq18, "k2"), (self.eq26, "k3")):
            if c is not None:
                out.append(
                    f"  {c.equation}: {c.gain} = {c.value:.4g} {c.unit} >= {forms[c.equation]} "
                    f"holds for {k} up to {c.k_max:.4g} 1/s (with {k} -> 0 it needs {c.required:.3g} "
                    f"{c.unit})  {'ok' if c.holds else 'FAILS'}"
                )
        for s in self.stability:
            state = "ok" if s.stable else ("FAILS (valve saturated)" if s.saturated else "FAILS")
            at = f", x_p = {s.x_p:.3g} m" if s.x_p != self.stability[0].x_p else ""
            out.append(
                f"  sampled loop at v_ref = {s.v_ref:g} m/s, "
                f"load {_load_text(self.load_unit, s.load_input)}{at}: u = {s.u:.3g} V, "
                f"spectral radius {s.spectral_radius:.4f} (margin {s.margin:+.4f})  {state}"
            )
        for r in self.noise:
            drift = (
                f"; the noise drifts theta-hat to a projection bound in {r.time_to_bound:.3g} s at its start rate"
                if any(r.theta_rate)
                else ""
            )
            out.append(
                f"  sensor noise at v_ref = {r.v_ref:g} m/s, load {_load_text(self.load_unit, r.load_input)}: "
                f"velocity std {r.v_std:.3g} m/s, "
                f"valve std {r.u_std:.3g} V, chatter {r.chatter:.3g} V{drift}"
            )
        for d in self.drift:
            what = {
                "bound": f"theta-hat reaches a projection bound after {d.seconds:.3g} s, the loop stable all the way",
                "horizon": f"the loop stays stable for the {d.seconds:.3g} s checked",
                "unstable": f"the loop turns unstable after {d.seconds:.3g} s",
                "no steady point": f"the loop loses its steady point after {d.seconds:.3g} s",
                "no drift": "no drift",
            }[d.end]
            out.append(
                f"  noise-driven drift at v_ref = {d.v_ref:g} m/s, "
                f"load {_load_text(self.load_unit, d.load_input)}: {what}  "
                f"{'ok' if d.holds else 'FAILS'}"
            )
        out.extend(f"  {f}  FAILS" for f in self.failures)
        out.append(f"  check: {'pass' if self.passed else 'FAIL'}")
        return out


def check(sc, controller=None) -> CheckReport:
    """Check a scenario (parsed; resolved here if needed) or ``controller`` in its place."""
    if sc.F_Ln_calibrate or sc.calibration.start_at_nominal_force:
        sc = sc.resolve()
    ctrl = sc.make_controller() if controller is None else controller
    if str(ctrl.kind) not in DYNAMIC_STATE:
        raise ConfigError(
            "controller.kind",
            sc.controller_kind,
            "",
            "a feedback controller (arc, drc, arfic, fixed_impedance, pi) for a closed-loop check",
        )
    unit = {ThrottlingCylinder: "V", PrescribedForce: "N"}.get(type(sc.load), "")
    pms, zs, stab, failures, noise, drift = [], [], [], [], [], []
    start, *along = positions(sc)
    points = [(v, w, start) for v, w in operating_points(sc)] + [
        (v, w, xp) for xp in along for v, w in operating_points(sc)
    ]
    for v, w, xp in points:
        pm = PeriodMap(sc, v, w, x_p=xp, controller=ctrl)
        try:
            st, z = discrete_stability(pm)
        except ConfigError as e:
            at = "" if xp == start else f", x_p = {xp:.3g} m"
            failures.append(f"no steady point at v_ref = {v:g} m/s, load {_load_text(unit, w)}{at} ({e.allowed})")
            continue
        stab.append(st)
        if xp != start:  # the stability along the travel; the noise and the gain conditions at the start
            continue
        if pm.realistic and st.stable:
            noise.append(noise_response(pm, z))
            if str(ctrl.kind) != "pi" and ctrl.params[ARC_P.robust] == 0.0:
                drift.append(drift_path(pm))
        pms.append(pm)
        zs.append(z)
    eq18 = eq26 = None
    if str(ctrl.kind) != "pi" and pms:
        th0 = ctrl.initial_state[[ARC_S.theta1, ARC_S.theta2, ARC_S.theta3]]
        eq18, eq26 = gain_conditions(pms, zs, ctrl.arc_params, th0)
    return CheckReport(sc.name, sc.controller_kind, sc.dt, eq18, eq26, stab, failures, noise, drift, unit)


def lyapunov_log(sc) -> dict[str, np.ndarray]:
    """V3 = ½ w2 z2² + ½ w3 z3² (Eq 29) along a run of an ARC-based scenario: ``{t, z2, z3, V3}``.

    The run is the simulator's (same inputs, noise, sensors and compiled plant and controller
    step), stepped from Python so that z2 = z1 + k1∫z1 (Eq 16) and z3 = x̄3 − α2 (Eq 18) are
    taken from the controller's state before each step, as its law computes them.  With the
    robust law they are formed from the raw measurements, not from its observers.
    """
    from arfic.core.layout import DIAG
    from arfic.plant.sensors import N_SENSOR_STATE
    from arfic.simulation.simulate import load_parts, prepare_run

    if sc.F_Ln_calibrate or sc.calibration.start_at_nominal_force:
        sc = sc.resolve()
    ctrl = sc.make_controller()
    if str(ctrl.kind) not in ("arc", "drc", "arfic", "fixed_impedance"):
        raise ConfigError("controller.kind", sc.controller_kind, "", "an ARC-based controller for V3")
    act = sc.actuator()
    n = int(round(sc.duration / sc.dt))
    p, load, R, E, sp, noise, _ = prepare_run(sc.reference, act, sc.sensors, n, sc.dt, sc.seed)
    _, sense, rk4 = load_parts(type(act.load))
    x = act.initial_state()
    ctrl.reset()
    sstate = np.zeros(N_SENSOR_STATE)
    meas = np.zeros(6)
    cp = ctrl.params
    ar, w2, w3 = cp[ARC_P.A2] / cp[ARC_P.A1], cp[ARC_P.w2], cp[ARC_P.w3]
    out = {k: np.full(n, np.nan) for k in ("t", "z2", "z3", "V3")}
    for k in range(n):
        t = k * sc.dt
        sense(t, x, p, load, E[k], sp, noise[k], sstate, meas)
        st = ctrl.get_state()
        u = ctrl.step(meas, R[k])
        xs, xs1 = ctrl.diag[DIAG.xs_dot], ctrl.diag[DIAG.xs_ddot]
        if np.isfinite(xs):
            a2, *_, z2 = entry(alpha2_terms)(
                cp, meas[2], meas[5], xs, xs1, st[ARC_S.integ], st[ARC_S.theta1], st[ARC_S.theta2]
            )
            z3 = meas[3] - ar * meas[4] - a2
            out["z2"][k], out["z3"][k] = z2, z3
            out["V3"][k] = 0.5 * w2 * z2 * z2 + 0.5 * w3 * z3 * z3
        out["t"][k] = t
        if rk4(x, u, E[k], sc.dt / sc.substeps, sc.substeps, p, load) != 0:
            break
    return out
