"""Adaptive robust velocity control (ARC, paper Sec. 4) and its deterministic variant (DRC).

Derivation (re-done with θ̃ = θ − θ̂, θ = [1/m, d_n, β_e], [D2]–[D10])
-------------------------------------------------------------------------
Step 1 (velocity loop).  With z1 = x2 − ẋ_s and z2 = z1 + k1∫z1 (Eq 16),
ż2 = ẋ2 − ẋ2eq, ẋ2eq = ẍ_s − k1 z1.  The virtual pressure command (Eq 18,
erratum #2: the acceleration is divided by θ̂1, not multiplied) is

    α2  = α2a + α2s,
    α2a = [b x2 + F_L − G + F_fc(x2) + (ẋ2eq − θ̂2)/θ̂1] / A1,
    α2s = −k2s1 z2 − h2 tanh(z2/ε2)        (h2 = 0 by default, [D7]).

Substituting x̄3 = z3 + α2 gives ż2 = θ1 A1 z3 + θ1 A1 α2s + θ̃ᵀφ2 + d̃ with
φ2 = [(ẋ2eq − θ̂2)/θ̂1, 1, 0] (Eq 19, whose first entry A1α2a − b x2 − F_L + G
− F_fc is the same number) and τ2 = w2 φ2 z2.

Step 2 (pressure loop).  z3 = x̄3 − α2, x̄3 = P1 − (A2/A1) P2, and
ż3 = θ3 [Q + k_qx f3 u] − α̇2 with Q = −f1 x2 − f2 C_t (P1 − P2).  α2 depends on
x2, F_L, ẋ_s, ẍ_s, ∫z1 and θ̂ (not on x1), so ([D5])

    α̇2c = ∂α2/∂x2·x̂̇2 + ∂α2/∂F_L·Ḟ_L + ∂α2/∂ẋ_s·ẍ_s + ∂α2/∂ẍ_s·x⃛_s + ∂α2/∂(∫z1)·z1,
    x̂̇2  = θ̂1 Φ + θ̂2,   Φ = A1 x̄3 − b x2 − F_L + G − F_fc     (Eq 25)

and the uncomputable rest is ∂α2/∂x2 (θ̃1 Φ + θ̃2 + d̃) + ∂α2/∂θ̂·θ̂̇.  The input
(Eq 26, erratum #3: + (1/θ̂3) ∂α2/∂θ̂·θ̂̇) is u = N / (k_qx f3) with

    N  = N_a + N_s,
    N_a = f1 x2 + f2 C_t (P1 − P2) + [α̇2c − (w2/w3) θ̂1 A1 z2 + ∂α2/∂θ̂·θ̂̇] / θ̂3,
    N_s = −k3s1 z3 − h3 tanh(z3/ε3)            (h3 = 0 by default, [D7]),

which leaves ż3 = −(w2/w3) θ̂1 A1 z2 + θ3 k_qx f3 u_s + θ̃ᵀφ3 − ∂α2/∂x2 d̃ with
(Eq 27) φ3 = [(w2/w3) A1 z2 − ∂α2/∂x2 Φ, −∂α2/∂x2, Q + N_a] and τ = τ2 + w3 φ3 z3.

sign(u) ([D9]): f3 = h1 g1 + (A2/A1) h2 g2 > 0 whatever the sign, so
sign(u) = sign(N) and u = N / (k_qx f3(sign N)) exactly; N = 0 gives u = 0.

Discretisation at the control period T (all explicit, one step per call):

* Ḟ_L: filtered backward difference ([D6]), a first-order low-pass of
  (F_L,k − F_L,k−1)/T with time constant ``tau_FL_dot`` (a = e^(−T/τ)); the
  first sample returns 0 and seeds the filter, so there is no start-up spike.
* Robust law (``law = "robust"``, the default; docs/robustness.md): the law runs on
  observed pressures and the motion observer's lumped load force and its rate (:func:`observe`),
  takes x̂̇2 (Eq 25) at the observer's velocity, compensates the flow at ẋ_s and advances
  ∫z1 by the measured position change minus the trapezoid T(ẋ_s,k + ẋ_s,k−1)/2 over the
  last period (``integral_position``; nothing on the first sample); ``law = "paper"`` runs
  it on the raw measurements as written above.
* Adaptation (Eqs 13–14): θ̂_{k+1} = clip(θ̂_k + T Γτ_k, θ_min, θ_max).  This is
  the discontinuous projection applied over one period: an estimate on a bound
  stays there while Γτ pushes outward, and every estimate is in bounds after
  every step for any finite (or even infinite) τ; a NaN increment is dropped.
  The θ̂̇ fed forward in N_a is the realised (θ̂_{k+1} − θ̂_k)/T.
  While the valve saturates (|u| beyond u_max without the θ̂̇ term) the
  estimates are frozen (``adapt_when_saturated = False``, the default): the
  model-based τ means nothing when u is not applied, and adapting then drives
  θ̂ to its bounds (measured: θ̂3 at 7e7 Pa after a 1.5 s saturation, with
  recovery 20× slower than without adaptation).
* ∫z1: forward rectangle with conditional integration (anti-windup).  ∫z1
  enters u with a negative sign (∂u/∂∫z1 = −k3s1 k2s1 k1/(k_qx f3) − … < 0),
  so integration is skipped while the unsaturated u is above +u_max and z1 < 0
  or below −u_max and z1 > 0, i.e. whenever it would deepen the saturation.

Guards: the position used for the chamber volumes is clamped to the nominal
stroke (so V1, V2 ≥ the dead volumes) and every pressure difference under a
square root is floored at ``dp_min`` (default 0.1 % of P_s − P_t): with a chamber
at or beyond the supply the flow gain is small but finite, u is large and the
kernel limits it to ±u_max instead of dividing by zero.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import field

import numpy as np
from arfic.core.cache import njit

from arfic.control.base import CTRL_P, CTRL_S, DIAG, MEAS, REF, CompiledController, register_controller
from arfic.core.declare import declared, field_values, param, slot_names, slots
from arfic.core.errors import ConfigError
from arfic.control.plausibility import Plausibility
from arfic.plant.params import PLANT, PlantParams
from arfic.plant.physics import chamber_volumes, friction, ssqrt, valve_drops
from arfic.plant.sensors import SensorParams

LAWS = ("robust", "paper")
#: Pressure-loop gain of each law, 1/(Pa·s): Table 5's, and the robust law's (see ARCParams.k3s1).
K3S1_DEFAULT = {"paper": 5.0e-7, "robust": 1.0e-7}
#: Adaptation modifications of each law: (dead zone on |z2| [m/s], σ [1/s]).
ADAPT_DEFAULTS = {"paper": (0.0, 0.0), "robust": (0.0, 1.0e-3)}
#: The noise the robust law's bandwidths and k3s1 are given at: the realistic sensor profile's
#: (σ_x [m] with the quantum, σ_p [Pa]; :meth:`arfic.plant.sensors.SensorParams.noise_sigmas`).
NOISE_REFERENCE = SensorParams(profile="realistic").noise_sigmas()
#: Fastest motion observer and force filter, as bandwidth × T: beyond ``F_WT_MAX`` (ω_F T) the
#: α-β-γ filter is replaced by the raw force, the motion observer is held at ``M_FT_MAX`` (f_M T).
F_WT_MAX, M_FT_MAX = 0.5, 0.25


@declared()
class ARCParams:
    """Gains of the adaptive robust velocity controller (paper Tables 4–5, [D6]–[D8]).

    ``gamma`` is in units of θ_i²/(τ_i·s); all zeros gives the deterministic robust controller
    (DRC).  θ = [1/m (1/kg), d_n (N/kg = m/s²), β_e (Pa)].  Every field (unit, bound, equation,
    meaning) is declared below; ``docs/parameters.md`` lists them.
    """

    law: str = param(
        "robust",
        "",
        choices=LAWS,
        doc=(
            "'robust': the law on observed signals (observer_pressure, observer_force, observer_motion, "
            "integral_position, desired_compensation) with the robust default k3s1 (docs/robustness.md); 'paper': "
            "the literal law of Sec. 4 on the raw measurements (Ḟ_L from the [D6] filter, Table 5's k3s1), ignoring "
            "those fields"
        ),
    )
    k1: float = param(
        56.0, "1/s", "positive", eq="Eq 16, Table 5", doc="Integral weight of the sliding surface z2 = z1 + k1∫z1"
    )
    k2s1: float = param(
        1.86e7, "Pa*s/m", "positive", eq="Eq 18, Table 5", doc="Velocity-loop feedback gain in α2s1 = −k2s1 z2"
    )
    k3s1: float | None = param(
        None,
        "1/(Pa*s)",
        "positive",
        optional=True,
        packed=False,
        eq="Eq 26, Table 5",
        doc=(
            "Pressure-loop feedback gain in u_s1 = −k3s1 z3/(k_qx f3); omitted: the law's default, 5e-7 (Table 5) "
            "for 'paper', 1e-7 for 'robust' (the z3 loop at θ3·k3s1 = 70 rad/s instead of 350 rad/s no longer "
            "turns the 20 kPa pressure noise into valve chatter)"
        ),
    )
    gamma: tuple[float, float, float] = param(
        (1.0e-18, 5.0e-12, 1.0e4),
        "",
        "nonneg",
        size=3,
        eq="Eq 14, Table 4",
        doc="Adaptation rates Γ = diag(Γ1, Γ2, Γ3); zeros: DRC",
    )
    w2: float = param(1.0, "", "positive", eq="Eq 21 ([D8])", doc="Lyapunov weight of the velocity loop")
    w3: float = param(1.0, "", "positive", eq="Eq 29 ([D8])", doc="Lyapunov weight of the pressure loop")
    theta_min: tuple[float, float, float] = param(
        (5.0e-4, -30.0, 7.0e7),
        ("1/kg", "N/kg", "Pa"),
        size=3,
        eq="Eq 13, Table 4",
        doc="Lower bounds of θ = [1/m, d_n, β_e]",
    )
    theta_max: tuple[float, float, float] = param(
        (6.0e-2, 30.0, 7.0e9), ("1/kg", "N/kg", "Pa"), size=3, eq="Eq 13, Table 4", doc="Upper bounds of θ"
    )
    theta0: tuple[float, float, float] | None = param(
        None,
        ("1/kg", "N/kg", "Pa"),
        size=3,
        optional=True,
        packed=False,
        doc="Initial estimates; omitted: the nominal model [1/m, 0, β_e]",
    )
    tau_FL_dot: float = param(
        2.0e-3, "s", "nonneg", eq="[D6]", doc="Time constant of the Ḟ_L filter; 0 = raw backward difference"
    )
    include_theta_dot: bool = param(
        True, "", "bool", eq="Eq 26 ([D3])", doc="Feed the + (1/θ̂3) ∂α2/∂θ̂·θ̂̇ term forward in u_a"
    )
    adapt_when_saturated: bool = param(
        False, "", "bool", doc="Keep adapting while the valve saturates (False: freeze θ̂, anti-windup)"
    )
    h2: float = param(
        0.0, "Pa", "nonneg", eq="Eq 18 ([D7])", doc="Smooth robust term α2s2 = −h2 tanh(z2/eps2); 0 = off"
    )
    eps2: float = param(1.0e-3, "m/s", "positive", eq="Eq 18", doc="Width of the α2s2 term")
    h3: float = param(
        0.0, "1/s", "nonneg", eq="Eq 26 ([D7])", doc="Smooth robust term u_s2 = −h3 tanh(z3/eps3)/(k_qx f3); 0 = off"
    )
    eps3: float = param(1.0e5, "Pa", "positive", eq="Eq 26", doc="Width of the u_s2 term")
    dp_min: float | None = param(
        None,
        "Pa",
        "positive",
        optional=True,
        packed=False,
        doc="Floor of the pressure drops under the valve square roots; omitted: 1e-3·(P_s − P_t) of the model",
    )
    sensor_noise: tuple[float, float] | None = param(
        None,
        ("m", "Pa"),
        "nonneg",
        size=2,
        optional=True,
        packed=False,
        doc=(
            "Robust law: the sensor noise the observers are designed for, [σ_x (position, its quantum included), σ_p "
            "(each pressure)]; omitted: the scenario's [sensors] (ideal: [0, 0]), or the realistic profile's "
            "[5.77e-7, 2e4] for a controller built without a scenario. Each observer_* bandwidth is the one at the "
            "realistic profile's noise and scales as the steady-state Kalman filter's of its model (observer_design)"
        ),
    )
    observer_pressure: float = param(
        1.0,
        "Hz",
        "nonneg",
        packed=False,
        doc=(
            "Robust law: bandwidth of the chamber-pressure observer at the realistic profile's noise, × σ_p,ref/σ_p "
            "(0 = raw P1, P2; so is σ_p = 0). It integrates the nominal "
            "chamber model (Eqs 2–3 with θ̂3 for β_e, the applied voltage, the measured position change) and "
            "corrects toward the measurement at this bandwidth: no sensor noise and no filter lag"
        ),
    )
    observer_force: float = param(
        3.0,
        "Hz",
        "nonneg",
        packed=False,
        doc=(
            "Robust law: bandwidth of the critically damped α-β-γ tracking filter of the measured load force at the "
            "realistic profile's noise, × (σ_p,ref/σ_p)^(1/3) (0 = raw F_L and the [D6] Ḟ_L filter; so is a bandwidth "
            "beyond 0.5/(2πT)); F̂_L, Ḟ̂_L feed the impedance layer, and α2, α̇2c when the motion observer is off"
        ),
    )
    observer_motion: float = param(
        25.0,
        "Hz",
        "nonneg",
        packed=False,
        doc=(
            "Robust law: bandwidth of the motion observer at the realistic profile's noise, × (σ_x,ref/σ_x)^(1/4), at "
            "most 0.25/T, so a noiseless position gives 250 Hz at 1 kHz (0 = off: the law takes F̂_L, Ḟ̂_L of "
            "observer_force). It "
            "integrates the motion equation (Eq 1 with θ̂1, θ̂2 and the observed pressures) for x̂_p, x̂̇_p and a lumped "
            "load force F̂_d with its rate (a constant-rate model), corrected by the measured position (four poles at "
            "this bandwidth); F̂_d and its rate replace F_L and Ḟ_L in α2 and α̇2c. The impedance layer keeps the "
            "measured force (observer_force)"
        ),
    )
    integral_position: bool = param(
        True,
        "",
        "bool",
        packed=False,
        doc=(
            "Robust law: ∫z1 (Eq 16) advances by the measured position change minus the trapezoid T(ẋ_s,k + "
            "ẋ_s,k−1)/2 instead of T·z1, so the integral is the position error itself and a single velocity sample "
            "never enters it"
        ),
    )
    desired_compensation: bool = param(
        True,
        "",
        "bool",
        packed=False,
        doc=(
            "Robust law: the flow compensation f1·x2 of Eq 26 uses ẋ_s instead of the measured velocity "
            "(desired-compensation ARC, Yao 1997); the feedback terms keep the measurement"
        ),
    )
    velocity_gate: float = param(
        0.05,
        "m/s",
        "nonneg",
        packed=False,
        doc=(
            "Robust law: the most a velocity sample may differ from the law's prediction of it, the last velocity "
            "it used plus T times its model acceleration x̂̇2 (Eq 25); beyond, the law takes the prediction ± the "
            "gate, so one wild but plausible sample moves the valve by at most the gate times ∂u/∂v; 0 = off"
        ),
    )
    adapt_deadzone: float | None = param(
        None,
        "m/s",
        "nonneg",
        optional=True,
        packed=False,
        doc=(
            "Dead zone of the adaptation: θ̂ moves only while |z2| exceeds it; omitted: the law's default, "
            "0 for 'paper', 0 for 'robust' (docs/robustness.md, section 5)"
        ),
    )
    sigma: float | None = param(
        None,
        "1/s",
        "nonneg",
        optional=True,
        packed=False,
        doc=(
            "σ-modification of the adaptation, θ̂̇ = Proj(Γτ − σ(θ̂ − θ̂(0))): without excitation the estimates "
            "relax to θ̂(0) with time constant 1/σ; omitted: the law's default, 0 for 'paper', 1e-3 for 'robust' "
            "(docs/robustness.md, section 5)"
        ),
    )
    name: str = field(default="arc", compare=False)

    @property
    def robust(self) -> bool:
        return self.law == "robust"

    @property
    def k3s1_value(self) -> float:
        """k3s1 in use, 1/(Pa·s): the given one or the law's default (:func:`observer_design`)."""
        return self.k3s1 if self.k3s1 is not None else observer_design(self, 1.0)[3]

    def _check(self) -> None:
        n = self.name
        units = ("1/kg", "N/kg", "Pa")
        for i in range(3):
            lo, hi = self.theta_min[i], self.theta_max[i]
            if not lo < hi:
                raise ConfigError(f"{n}.theta_max[{i}]", hi, units[i], f"greater than theta_min[{i}] = {lo}")
        for i in (0, 2):
            if self.theta_min[i] <= 0:
                raise ConfigError(
                    f"{n}.theta_min[{i}]",
                    self.theta_min[i],
                    units[i],
                    "> 0 (θ1 = 1/m and θ3 = β_e are positive, Assumption 3)",
                )
        if self.theta0 is not None:
            for i in range(3):
                if not self.theta_min[i] <= self.theta0[i] <= self.theta_max[i]:
                    raise ConfigError(
                        f"{n}.theta0[{i}]",
                        self.theta0[i],
                        units[i],
                        f"in [theta_min, theta_max] = [{self.theta_min[i]}, {self.theta_max[i]}]",
                    )

    def initial_theta(self, model: PlantParams) -> tuple[float, float, float]:
        """θ̂(0): ``theta0`` or the nominal model [1/m, 0, β_e], checked against the bounds."""
        th0 = self.theta0 if self.theta0 is not None else (1.0 / model.m, 0.0, model.beta_e)
        for i, u in enumerate(("1/kg", "N/kg", "Pa")):
            if not self.theta_min[i] <= th0[i] <= self.theta_max[i]:
                raise ConfigError(
                    f"{self.name}.theta0[{i}]",
                    th0[i],
                    u,
                    f"in [theta_min, theta_max] = [{self.theta_min[i]}, {self.theta_max[i]}] "
                    "(the nominal model's value is used when theta0 is omitted)",
                )
        return th0


#: The nominal model's slots an ARC-based controller reads (values of :data:`arfic.plant.params.PLANT`).
ARC_MODEL = ("A1", "A2", "b", "F_fc0", "eta", "G", "P_s", "P_t", "C_t", "k_qx", "V01", "V02", "x_min", "x_max")

#: Parameter slots of ARC: the common prefix, the nominal model, the gains, and derived entries:
#: the Ḟ_L filter pole ``FL_a`` = e^(−T/τ), the pressure floor ``dp_min`` in use [Pa], k3s1 in use,
#: and the robust law's switches: ``robust`` (1/0), the pressure observer's correction gain
#: ``obs_P_gain`` = 1 − e^(−2π f_P T), the force filter's ``obs_F_wT`` = 2π f_F T, ``dc`` (1/0),
#: ``int_pos`` (1/0: ∫z1 from the position), the motion observer's ``obs_M_on`` (1/0) and its
#: correction gains ``obs_M_l0..3`` (:func:`motion_observer_values`).
ARC_P = slots(
    "ARC_P",
    __name__,
    CTRL_P,
    ARC_MODEL,
    slot_names(ARCParams),
    "FL_a dp_min k3s1 robust obs_P_gain obs_F_wT dc deadzone sigma theta0_0 theta0_1 theta0_2",
    "int_pos obs_M_on obs_M_l0 obs_M_l1 obs_M_l2 obs_M_l3 v_gate",
)
#: State slots of ARC: ∫z1 [m], θ̂ (1/kg, N/kg, Pa), the Ḟ_L filter (previous F_L [N], Ḟ_L [N/s], seeded
#: flag), and the robust law's observers: P̂1, P̂2 [Pa], F̂_L [N], its rate [N/s] and acceleration [N/s²],
#: the previous position [m] and applied voltage [V], and their seeded flag; the motion observer's
#: x̂_p [m], x̂̇_p [m/s], F̂_d [N] and Ḟ̂_d [N/s]; the position [m] and ẋ_s [m/s] at the last ∫z1 step
#: (``integral_position``) and their seeded flag; the velocity gate's last velocity [m/s] and model
#: acceleration [m/s²] (``velocity_gate``).
ARC_S = slots(
    "ARC_S",
    __name__,
    CTRL_S,
    "integ theta1 theta2 theta3 FL_prev FL_dot FL_seeded",
    "obs_P1 obs_P2 obs_F obs_Fd obs_Fdd obs_x_prev obs_u_prev obs_seeded",
    "obs_Mx obs_Mv obs_MF obs_MFd int_x_prev int_xs_prev int_seeded gate_v gate_a",
)
N_ARC_PARAMS = len(ARC_P)
N_ARC_STATE = len(ARC_S)


def observer_design(g: ARCParams, dt: float) -> tuple[float, float, float, float]:
    """The robust law's bandwidths at its declared sensor noise: (f_P, f_F, f_M [Hz], default k3s1 [1/(Pa·s)]).

    Each ``observer_*`` field is the bandwidth at :data:`NOISE_REFERENCE` (where the law was tuned,
    docs/robustness.md); at other noise it scales as the steady-state Kalman filter of the observer's
    model does: a chain of n integrators driven by white noise of intensity q, measured with white noise
    of intensity r ∝ σ²T, has its optimal observer poles on a Butterworth pattern of radius (q/r)^(1/2n)
    (Kwakernaak & Sivan, *Linear Optimal Control Systems*, 1972: the asymptotic optimal observer poles,
    dual to the regulator's), so the bandwidth ∝ σ^(−1/n).  Pressure observer: n = 1 (a random
    walk of the model's error), so f_P ∝ 1/σ_p; force filter: n = 3 (constant F̈_L), ∝ σ_p^(−1/3) (the
    load force is A3·(P_L + noise)); motion observer: n = 4 (x, v, F_d, Ḟ_d), ∝ σ_x^(−1/4).  A zero σ
    gives the raw measurement (f = inf); the force filter beyond ω_F T = ``F_WT_MAX`` is the raw force
    too, the motion observer stops at ``M_FT_MAX``/T (it stays on with a noiseless force sensor: its F̂_d
    also carries what the nominal model misses, 30 % of mass, friction and β_e on the perturbed plant).
    k3s1 (the law's default when omitted): the pressure loop's share of the valve noise is k3s1 times the observed
    pressures' noise, σ_p·√(l/2) for the first-order observer with gain
    l ∝ 1/σ_p, so ∝ k3s1·√σ_p; the robust default 1e-7 at the reference noise scales as √(σ_p,ref/σ_p)
    and stops at Table 5's 5e-7.  The paper law: its Table 5 k3s1 and no observers (zeros).
    """
    if not g.robust:
        return 0.0, 0.0, 0.0, K3S1_DEFAULT["paper"]
    sx, sp = g.sensor_noise if g.sensor_noise is not None else NOISE_REFERENCE
    rx, rp = sx / NOISE_REFERENCE[0], sp / NOISE_REFERENCE[1]
    inf = math.inf
    f_P = g.observer_pressure / rp if rp > 0.0 else (inf if g.observer_pressure > 0.0 else 0.0)
    f_F = g.observer_force / rp ** (1.0 / 3.0) if rp > 0.0 else (inf if g.observer_force > 0.0 else 0.0)
    if 2.0 * math.pi * f_F * dt > F_WT_MAX:
        f_F = inf
    f_M = min(g.observer_motion / rx**0.25 if rx > 0.0 else inf, M_FT_MAX / dt) if g.observer_motion > 0.0 else 0.0
    k3 = min(K3S1_DEFAULT["paper"], K3S1_DEFAULT["robust"] / math.sqrt(rp)) if rp > 0.0 else K3S1_DEFAULT["paper"]
    return f_P, f_F, f_M, k3


def arc_values(model: PlantParams, g: ARCParams, dt: float) -> dict[str, float]:
    """The nominal model's and the gains' entries of :data:`ARC_P` (all but the common prefix)."""
    try:
        return dict(_arc_values(model, g, dt))
    except TypeError:  # a field that cannot be hashed (a list): computed without the cache
        return dict(_arc_values.__wrapped__(model, g, dt))


@functools.lru_cache(maxsize=64)  # a sweep builds the same controller for each point (and its calibration's ARC)
def _arc_values(model: PlantParams, g: ARCParams, dt: float) -> dict[str, float]:
    plant = dict(zip(PLANT._fields, model.pack()))
    f_P, f_F, _, _ = observer_design(g, dt)
    return {
        **{k: plant[k] for k in ARC_MODEL},
        **field_values(g),
        "FL_a": math.exp(-dt / g.tau_FL_dot) if g.tau_FL_dot > 0 else 0.0,  # Ḟ_L filter pole
        "dp_min": g.dp_min if g.dp_min is not None else 1e-3 * (model.P_s - model.P_t),
        "k3s1": g.k3s1_value,
        "robust": 1.0 if g.robust else 0.0,
        "obs_P_gain": 1.0 - math.exp(-2.0 * math.pi * f_P * dt) if f_P < math.inf else 0.0,
        "obs_F_wT": 2.0 * math.pi * f_F * dt if f_F < math.inf else 0.0,
        "dc": 1.0 if (g.robust and g.desired_compensation) else 0.0,
        "int_pos": 1.0 if (g.robust and g.integral_position) else 0.0,
        "v_gate": g.velocity_gate if g.robust else 0.0,
        "deadzone": g.adapt_deadzone if g.adapt_deadzone is not None else ADAPT_DEFAULTS[g.law][0],
        "sigma": g.sigma if g.sigma is not None else ADAPT_DEFAULTS[g.law][1],
        **dict(zip(("theta0_0", "theta0_1", "theta0_2"), g.initial_theta(model))),
        **motion_observer_values(model, g, dt),
    }


def motion_observer_values(model: PlantParams, g: ARCParams, dt: float) -> dict[str, float]:
    """The motion observer's switches and its correction gains (slots ``obs_M_*`` of :data:`ARC_P`).

    The error of the prediction in :func:`observe` (state x̂, x̂̇, F̂_d, Ḟ̂_d; the damping
    c = b/m discretised exactly over T) evolves as e⁺ = A e; the correction by the position
    residual r is e ← (I − l Hᵀ) e with H = [1, 0, 0, 0].  l puts the four poles of
    A (I − l Hᵀ) at e^(−2π f_M T) (Ackermann's formula for the predictor gain A l), f_M the bandwidth
    at the declared noise (:func:`observer_design`).
    """
    f_M = observer_design(g, dt)[2]
    on = f_M > 0.0
    out = {"obs_M_on": 1.0 if on else 0.0, "obs_M_l0": 0.0, "obs_M_l1": 0.0, "obs_M_l2": 0.0, "obs_M_l3": 0.0}
    if not on:
        return out
    T, th1 = dt, 1.0 / model.m
    E, kv = damped_decay.py_func(th1 * model.b, T)
    # e = [x, v, F, Fd]; v⁺ = E v − kv θ1 (F + T/2 Fd); x⁺ = x + T (v + v⁺)/2; F⁺ = F + T Fd
    A = [
        [1.0, 0.5 * T * (1.0 + E), -0.5 * T * kv * th1, -0.25 * T * T * kv * th1],
        [0.0, E, -kv * th1, -0.5 * T * kv * th1],
        [0.0, 0.0, 1.0, T],
        [0.0, 0.0, 0.0, 1.0],
    ]
    z = math.exp(-2.0 * math.pi * f_M * T)
    # Ackermann (dual): K = φ(A) O⁻¹ e4, φ(s) = (s − z)⁴, O = [H; H A; H A²; H A³].  Plain floats in a
    # fixed order, not BLAS/LAPACK, whose kernels (picked by CPU) round differently ([D22]).
    obs, row = [], [1.0, 0.0, 0.0, 0.0]
    for _ in range(4):
        obs.append(row)
        row = _mat_mul([row], A)[0]
    Az = [[a - (z if i == j else 0.0) for j, a in enumerate(r)] for i, r in enumerate(A)]
    phi = _mat_mul(_mat_mul(Az, Az), _mat_mul(Az, Az))
    K = [r[0] for r in _mat_mul(phi, [[c] for c in _solve(obs, [0.0, 0.0, 0.0, 1.0])])]
    l = _solve(A, K)
    out.update({f"obs_M_l{i}": float(l[i]) for i in range(4)})
    return out


def _mat_mul(a: list[list[float]], b: list[list[float]]) -> list[list[float]]:
    """a·b of small matrices as lists, each sum taken left to right (the same bytes on every CPU)."""
    return [[math.fsum(a[i][k] * b[k][j] for k in range(len(b))) for j in range(len(b[0]))] for i in range(len(a))]


def _solve(M: list[list[float]], rhs: list[float]) -> list[float]:
    """x with M x = rhs for a small square M: Gaussian elimination with partial pivoting, plain floats."""
    n = len(M)
    a = [list(r) + [rhs[i]] for i, r in enumerate(M)]
    for c in range(n):
        piv = max(range(c, n), key=lambda r: abs(a[r][c]))
        if a[piv][c] == 0.0:
            raise ZeroDivisionError("singular matrix")
        a[c], a[piv] = a[piv], a[c]
        for r in range(c + 1, n):
            f = a[r][c] / a[c][c]
            a[r] = [x - f * y for x, y in zip(a[r], a[c])]
    x = [0.0] * n
    for r in range(n - 1, -1, -1):
        x[r] = (a[r][n] - math.fsum(a[r][k] * x[k] for k in range(r + 1, n))) / a[r][r]
    return x


def init_arc_state(state: np.ndarray, th0: tuple[float, float, float]) -> None:
    state[ARC_S.theta1], state[ARC_S.theta2], state[ARC_S.theta3] = th0


# ----------------------------------------------------------------------------- compiled maths
@njit(cache=True, inline="always")
def damped_decay(c, T):
    """(e^(−cT), ∫₀ᵀ e^(−cs) ds [s]) for a damping rate c = θ1·b ≥ 0 [1/s] over T [s].

    Below cT = 1e-5 the integral is its series T (1 − cT/2) (relative error < 2e-11; (1 − e^(−cT))/c
    loses digits to cancellation there and divides by zero at c = 0).
    """
    x = c * T
    E = math.exp(-x)
    return E, ((1.0 - E) / c if x > 1e-5 else T * (1.0 - 0.5 * x))


@njit(cache=True, inline="always")
def alpha2_terms(p, x2, F_L, xs, xs_d1, integ, th1, th2):
    """Virtual pressure command α2 (Eq 18 with [D2]) and all its partial derivatives.

    Parameters
    ----------
    p : ndarray
        Controller parameter array (slots :data:`ARC_P`).
    x2 : float
        Velocity, m/s.
    F_L : float
        Load force, N.
    xs, xs_d1 : float
        Regulated velocity command ẋ_s [m/s] and its derivative ẍ_s [m/s²].
    integ : float
        ∫z1 dt, m.
    th1, th2 : float
        Estimates θ̂1 [1/kg] and θ̂2 [m/s²].

    Returns
    -------
    tuple of float
        (α2 [Pa], ∂α2/∂x2 [Pa·s/m], ∂α2/∂F_L [1/m²], ∂α2/∂ẋ_s [Pa·s/m],
        ∂α2/∂ẍ_s [Pa·s²/m], ∂α2/∂∫z1 [Pa/m], ∂α2/∂θ̂1 [Pa·kg], ∂α2/∂θ̂2 [Pa·s²/m],
        ẋ2eq [m/s²], z2 [m/s]).  ∂α2/∂x1 = ∂α2/∂θ̂3 = 0.
    """
    A1, k1, b, G, F_fc0, eta = p[ARC_P.A1], p[ARC_P.k1], p[ARC_P.b], p[ARC_P.G], p[ARC_P.F_fc0], p[ARC_P.eta]
    k2s1, h2, eps2 = (
        p[ARC_P.k2s1],
        p[ARC_P.h2],
        p[ARC_P.eps2],
    )  # (read before any branch: see plant.dynamics.derivatives)
    z1 = x2 - xs
    z2 = z1 + k1 * integ  # Eq 16
    x2eq = xs_d1 - k1 * z1  # ẋ2eq, Eq 17
    f_fc, df_fc = friction(F_fc0, eta, x2)  # F_fc0 tanh(η x2) and its slope
    a2a = (b * x2 + F_L - G + f_fc + (x2eq - th2) / th1) / A1  # Eq 18, [D2]
    a2s = -k2s1 * z2  # α2s1
    da2s = -k2s1  # dα2s/dz2
    if h2 != 0.0:  # α2s2
        tz = math.tanh(z2 / eps2)
        a2s -= h2 * tz
        da2s -= h2 / eps2 * (1.0 - tz * tz)
    d_x2 = (b + df_fc - k1 / th1) / A1 + da2s
    d_fl = 1.0 / A1
    d_xs = k1 / (th1 * A1) - da2s
    d_xs1 = 1.0 / (th1 * A1)
    d_int = da2s * k1
    d_th1 = -(x2eq - th2) / (th1 * th1 * A1)
    d_th2 = -1.0 / (th1 * A1)
    return a2a + a2s, d_x2, d_fl, d_xs, d_xs1, d_int, d_th1, d_th2, x2eq, z2


@njit(cache=True, inline="always")
def load_rate_update(params, state, F_L):
    """Ḟ_L estimate [N/s]: low-pass filtered backward difference ([D6]); 0 on the first sample."""
    T, a = params[ARC_P.dt], params[ARC_P.FL_a]
    seeded, f_prev, fd_prev = state[ARC_S.FL_seeded], state[ARC_S.FL_prev], state[ARC_S.FL_dot]
    fd = a * fd_prev + (1.0 - a) * (F_L - f_prev) / T if seeded != 0.0 else 0.0
    state[ARC_S.FL_seeded], state[ARC_S.FL_prev], state[ARC_S.FL_dot] = 1.0, F_L, fd
    return fd


# observe, arc_core and the kernels are compiled once each (the ARC and ARFIC steps share the first two) and
# inlined by LLVM (forceinline); numba's inline="always" copied their whole IR into every caller, twice.
@njit(cache=True, forceinline=True)
def observe(params, state, meas):
    """The signals the law and the impedance layer use: ``(law_meas, law_Ḟ_L, F̂_L, Ḟ̂_L)``.

    ``law_meas`` is the measurement with P̂1, P̂2 and the law's load force in place of P1, P2,
    F_L, and ``law_Ḟ_L`` that force's rate; ``F̂_L``, ``Ḟ̂_L`` are the measured load force as
    the impedance layer takes it.  Paper law: the raw measurement and the filtered
    backward-difference Ḟ_L ([D6]) for both.
    Robust law (see :class:`ARCParams`), per period T:

    * pressures: P̂ ← P̂ + T·θ̂3/V·(Q(u_{k−1}, P̂) ∓ A·Δx/T − leakage), then
      P̂ ← P̂ + l·(P_meas − P̂), l = 1 − e^(−2π f_P T) (prediction from the
      nominal chamber model, correction toward the measurement);
    * load force: the α-β-γ filter with gains 3ωT, 3(ωT)², (ωT)³ (all three poles
      near e^(−ωT), ω = 2π f_F), giving F̂_L and Ḟ̂_L (f_F = 0: the raw F_L and the
      Ḟ_L filter of [D6]): the impedance layer's force, and the law's when the motion
      observer is off;
    * motion (``observer_motion`` f_M > 0): the prediction of Eq 1 over the period with
      θ̂1, θ̂2, the friction at x̂̇_p, the hydraulic force A1P̂1 − A2P̂2 averaged over the
      period and the lumped force F̂_d + T/2·Ḟ̂_d (the damping θ̂1·b integrated exactly),
      F̂_d advanced at Ḟ̂_d; then all four states corrected by the position residual
      x_meas − x̂_p with the gains of :func:`motion_observer_values`.  F̂_d is whatever
      force the nominal model misses (the load and any model error), so the law's α2
      cancels that, and it never reads the load-pressure sensor;
    * velocity (``velocity_gate`` δ > 0): the law's velocity is the sample, or, where it differs from
      the prediction v̂ = v_{k−1} + T·x̂̇2,{k−1} (the last velocity the law used and its Eq 25
      acceleration) by more than δ, v̂ ± δ.

    The first sample seeds every observer with the measurement (the motion observer with
    F̂_d balancing the measured state at zero acceleration).  Arrays are read
    first and written last (see :func:`arfic.plant.dynamics.derivatives`).
    """
    p = params
    if p[ARC_P.robust] == 0.0:
        fd = load_rate_update(params, state, meas[MEAS.F_L])
        return meas, fd, meas[MEAS.F_L], fd
    T, lp, wt = p[ARC_P.dt], p[ARC_P.obs_P_gain], p[ARC_P.obs_F_wT]
    A1, A2, kqx, ps, pt, ct = p[ARC_P.A1], p[ARC_P.A2], p[ARC_P.k_qx], p[ARC_P.P_s], p[ARC_P.P_t], p[ARC_P.C_t]
    V01, V02, xmin, xmax = p[ARC_P.V01], p[ARC_P.V02], p[ARC_P.x_min], p[ARC_P.x_max]
    p1, p2, f, fd, fdd = (
        state[ARC_S.obs_P1],
        state[ARC_S.obs_P2],
        state[ARC_S.obs_F],
        state[ARC_S.obs_Fd],
        state[ARC_S.obs_Fdd],
    )
    x_prev, u_prev, seeded, th3 = (
        state[ARC_S.obs_x_prev],
        state[ARC_S.obs_u_prev],
        state[ARC_S.obs_seeded],
        state[ARC_S.theta3],
    )
    xm, P1m, P2m, Fm = meas[MEAS.x_p], meas[MEAS.P1], meas[MEAS.P2], meas[MEAS.F_L]
    mx, mv, mF, mFd = state[ARC_S.obs_Mx], state[ARC_S.obs_Mv], state[ARC_S.obs_MF], state[ARC_S.obs_MFd]
    v_pred = state[ARC_S.gate_v] + T * state[ARC_S.gate_a]
    fh_prev = A1 * p1 - A2 * p2
    if seeded == 0.0:
        p1, p2, f, fd, fdd, x_prev = P1m, P2m, Fm, 0.0, 0.0, xm
        fh_prev = A1 * p1 - A2 * p2
    if lp > 0.0:
        x1 = min(max(xm, xmin), xmax)
        kq = kqx * u_prev
        d1, d2 = valve_drops(u_prev >= 0.0, p1, p2, ps, pt)
        q1, q2 = kq * ssqrt(d1, 0.0), kq * ssqrt(d2, 0.0)
        dx = xm - x_prev
        leak = ct * (p1 - p2) * T
        V1, V2 = chamber_volumes(V01, V02, A1, A2, x1)
        p1 += th3 / V1 * (q1 * T - A1 * dx - leak)
        p2 += th3 / V2 * (-q2 * T + A2 * dx + leak)
        p1 += lp * (P1m - p1)
        p2 += lp * (P2m - p2)
    else:
        p1, p2 = P1m, P2m
    if wt > 0.0:
        fp = f + T * fd + 0.5 * T * T * fdd
        r = Fm - fp
        f = fp + 3.0 * wt * r
        fd = fd + T * fdd + 3.0 * wt * wt / T * r
        fdd = fdd + wt * wt * wt / (T * T) * r
    else:
        f, fd = Fm, load_rate_update(params, state, Fm)
    law_F, law_Fd = f, fd
    if p[ARC_P.obs_M_on] != 0.0:
        b, G, th1, th2 = p[ARC_P.b], p[ARC_P.G], state[ARC_S.theta1], state[ARC_S.theta2]
        fh = A1 * p1 - A2 * p2
        if seeded == 0.0:  # at rest in the model: the lumped force that balances the measured state
            mx, mv, mFd = xm, meas[MEAS.v], 0.0
            mF = fh - b * mv - friction(p[ARC_P.F_fc0], p[ARC_P.eta], mv)[0] + G + th2 / th1
        else:  # prediction over the last period (Eq 1; damping exact, pressures trapezoidal)
            E, kv = damped_decay(th1 * b, T)
            a0 = (
                th1 * (0.5 * (fh_prev + fh) - friction(p[ARC_P.F_fc0], p[ARC_P.eta], mv)[0] + G - mF - 0.5 * T * mFd)
                + th2
            )
            v_next = E * mv + kv * a0
            mx = mx + 0.5 * T * (mv + v_next)
            mv = v_next
            mF = mF + T * mFd
            r = xm - mx  # correction by the measured position
            mx += p[ARC_P.obs_M_l0] * r
            mv += p[ARC_P.obs_M_l1] * r
            mF += p[ARC_P.obs_M_l2] * r
            mFd += p[ARC_P.obs_M_l3] * r
        law_F, law_Fd = mF, mFd
    state[ARC_S.obs_P1], state[ARC_S.obs_P2], state[ARC_S.obs_F], state[ARC_S.obs_Fd], state[ARC_S.obs_Fdd] = (
        p1,
        p2,
        f,
        fd,
        fdd,
    )
    state[ARC_S.obs_Mx], state[ARC_S.obs_Mv], state[ARC_S.obs_MF], state[ARC_S.obs_MFd] = mx, mv, mF, mFd
    vm = meas[MEAS.v]
    gate = p[ARC_P.v_gate]
    if gate > 0.0 and seeded != 0.0:
        vm = min(max(vm, v_pred - gate), v_pred + gate)
    state[ARC_S.obs_x_prev], state[ARC_S.obs_seeded], state[ARC_S.gate_v] = xm, 1.0, vm
    return (meas[MEAS.t], xm, vm, p1, p2, law_F), law_Fd, f, fd


@njit(cache=True, inline="always")
def remember_output(params, state, u):
    """Store the voltage the valve gets (limited) for the pressure observer's next prediction."""
    umax = params[ARC_P.u_max]
    state[ARC_S.obs_u_prev] = min(max(u, -umax), umax)


@njit(cache=True, inline="always")
def _project_step(th, inc, lo, hi):
    """One period of Proj(Γτ) (Eqs 13–14): the estimate never leaves [lo, hi]."""
    c = th + inc
    if c != c:  # NaN increment: no update
        c = th
    return min(max(c, lo), hi)


@njit(cache=True, inline="always")
def _valve_input(n, valve):
    """u = N / (k_qx f3(sign N)) [V] (Eq 26, [D9]: k_qx f3 > 0, so sign(u) = sign(N)).

    ``valve = (P1, P2, h1, h2, A2/A1, P_s, P_t, dp_min, k_qx)``; the pressure drops
    under the roots are floored at dp_min so f3 stays positive.
    """
    P1, P2, h1, h2, ar, ps, pt, dpm, kqx = valve
    d1, d2 = valve_drops(n >= 0.0, P1, P2, ps, pt)
    g1 = math.sqrt(max(d1, dpm))
    g2 = math.sqrt(max(d2, dpm))
    return n / (kqx * (h1 * g1 + ar * h2 * g2))


@njit(cache=True, forceinline=True)
def arc_core(params, state, meas, xs, xs_d1, xs_d2, fl_dot, diag):
    """ARC law (Eqs 16–27, [D2]–[D10]) tracking ẋ_s; updates ∫z1 and θ̂; returns u [V] unlimited."""
    p = params
    T = p[ARC_P.dt]
    A1, A2 = p[ARC_P.A1], p[ARC_P.A2]
    ar = A2 / A1
    x1 = min(max(meas[MEAS.x_p], p[ARC_P.x_min]), p[ARC_P.x_max])
    x2, P1, P2, F_L = meas[MEAS.v], meas[MEAS.P1], meas[MEAS.P2], meas[MEAS.F_L]
    th1, th2, th3 = state[ARC_S.theta1], state[ARC_S.theta2], state[ARC_S.theta3]
    integ = state[ARC_S.integ]
    w2, w3 = p[ARC_P.w2], p[ARC_P.w3]

    a2, d_x2, d_fl, d_xs, d_xs1, d_int, d_th1, d_th2, x2eq, z2 = alpha2_terms(p, x2, F_L, xs, xs_d1, integ, th1, th2)
    z1 = x2 - xs
    x3b = P1 - ar * P2
    z3 = x3b - a2
    phi = A1 * x3b - p[ARC_P.b] * x2 - F_L + p[ARC_P.G] - friction(p[ARC_P.F_fc0], p[ARC_P.eta], x2)[0]
    x2hat_dot = th1 * phi + th2  # Eq 25
    if p[ARC_P.obs_M_on] != 0.0:  # the motion observer's acceleration: its velocity, not the measured one
        xa = state[ARC_S.obs_Mv]
        x2hat_dot = (
            th1 * (A1 * x3b - p[ARC_P.b] * xa - F_L + p[ARC_P.G] - friction(p[ARC_P.F_fc0], p[ARC_P.eta], xa)[0]) + th2
        )
    a2c_dot = d_x2 * x2hat_dot + d_fl * fl_dot + d_xs * xs_d1 + d_xs1 * xs_d2 + d_int * z1  # [D5]
    state[ARC_S.gate_a] = x2hat_dot  # the velocity gate's prediction of the next sample (observe)

    V1, V2 = chamber_volumes(p[ARC_P.V01], p[ARC_P.V02], A1, A2, x1)
    h1 = 1.0 / V1
    h2 = 1.0 / V2
    f1 = h1 * A1 + ar * h2 * A2  # Eq 8
    f2 = h1 + ar * h2
    x2c = xs if p[ARC_P.dc] != 0.0 else x2  # desired compensation
    q = -f1 * x2c - f2 * p[ARC_P.C_t] * (P1 - P2)
    n_a0 = -q + (a2c_dot - w2 / w3 * th1 * A1 * z2) / th3  # k_qx f3 u_a, Eq 26 …
    n_s = -p[ARC_P.k3s1] * z3  # k_qx f3 u_s
    if p[ARC_P.h3] != 0.0:
        n_s -= p[ARC_P.h3] * math.tanh(z3 / p[ARC_P.eps3])
    valve = (P1, P2, h1, h2, ar, p[ARC_P.P_s], p[ARC_P.P_t], p[ARC_P.dp_min], p[ARC_P.k_qx])
    umax = p[ARC_P.u_max]
    gam1, gam2, gam3 = p[ARC_P.gamma_0], p[ARC_P.gamma_1], p[ARC_P.gamma_2]
    bounds = (
        p[ARC_P.theta_min_0],
        p[ARC_P.theta_min_1],
        p[ARC_P.theta_min_2],
        p[ARC_P.theta_max_0],
        p[ARC_P.theta_max_1],
        p[ARC_P.theta_max_2],
    )
    thdot_on, adapt_sat = p[ARC_P.include_theta_dot], p[ARC_P.adapt_when_saturated]

    dz, sig = p[ARC_P.deadzone], p[ARC_P.sigma]
    th01, th02, th03 = p[ARC_P.theta0_0], p[ARC_P.theta0_1], p[ARC_P.theta0_2]
    on = 1.0 if abs(z2) > dz else 0.0  # adaptation dead zone
    gam1, gam2, gam3 = on * gam1, on * gam2, on * gam3
    u0 = _valve_input(n_a0 + n_s, valve)
    if adapt_sat == 0.0 and (u0 > umax or u0 < -umax):
        th1n, th2n, th3n, u = th1, th2, th3, u0  # saturated: θ̂ frozen (anti-windup)
    else:
        # Adaptation of θ̂1, θ̂2 (τ = w2 φ2 z2 + w3 φ3 z3, Eqs 19, 27, 14).
        tau1 = w2 * (x2eq - th2) / th1 * z2 + (w2 * A1 * z2 - w3 * d_x2 * phi) * z3
        tau2 = w2 * z2 - w3 * d_x2 * z3
        th1n = _project_step(th1, T * (gam1 * tau1 - sig * (th1 - th01)), bounds[0], bounds[3])  # σ-modification
        th2n = _project_step(th2, T * (gam2 * tau2 - sig * (th2 - th02)), bounds[1], bounds[4])
        a2_th_dot = thdot_on * (d_th1 * (th1n - th1) + d_th2 * (th2n - th2)) / T  # ∂α2/∂θ̂·θ̂̇
        n_a = n_a0 + a2_th_dot / th3  # … with its θ̂̇ term
        tau3 = w3 * (q + n_a) * z3  # φ3[2] = k_qx f3 u_a + Q
        th3n = _project_step(th3, T * (gam3 * tau3 - sig * (th3 - th03)), bounds[2], bounds[5])
        u = _valve_input(n_a + n_s, valve)

    dint = T * z1
    if p[ARC_P.int_pos] != 0.0:  # the position change over the last period minus ∫ẋ_s over it (trapezoid)
        xm = meas[MEAS.x_p]
        dint = (
            xm - state[ARC_S.int_x_prev] - 0.5 * T * (xs + state[ARC_S.int_xs_prev])
            if state[ARC_S.int_seeded] != 0.0
            else 0.0
        )
        state[ARC_S.int_x_prev], state[ARC_S.int_xs_prev], state[ARC_S.int_seeded] = xm, xs, 1.0
    if not ((u > umax and z1 < 0.0) or (u < -umax and z1 > 0.0)):  # conditional integration
        integ = integ + dint
    state[ARC_S.integ], state[ARC_S.theta1], state[ARC_S.theta2], state[ARC_S.theta3] = integ, th1n, th2n, th3n

    diag[DIAG.xs_dot], diag[DIAG.xs_ddot], diag[DIAG.xs_dddot] = xs, xs_d1, xs_d2
    diag[DIAG.theta1], diag[DIAG.theta2], diag[DIAG.theta3] = th1n, th2n, th3n
    diag[DIAG.FL_dot] = fl_dot
    diag[DIAG.z1] = z1
    return u


@njit(cache=True, forceinline=True)
def _arc_step(params, state, fuzzy, meas, ref, diag):
    """ARC alone: ẋ_s = ẋ_d."""
    obs, fl_dot, _, _ = observe(params, state, meas)
    u = arc_core(params, state, obs, ref[REF.xd_dot], ref[REF.xd_ddot], ref[REF.xd_dddot], fl_dot, diag)
    remember_output(params, state, u)
    return u


# ----------------------------------------------------------------------------- classes
@register_controller("arc")
class ARC(CompiledController):
    """Adaptive robust velocity controller (paper Sec. 4) tracking ẋ_s = ẋ_d.

    Parameters
    ----------
    model : PlantParams
        Nominal model: the controller's knowledge of the plant (SI).
    params : ARCParams
        Gains, adaptation rates and bounds (Tables 4–5 defaults).
    dt : float
        Control period, s.
    u_max : float
        Valve-voltage limit, V.
    u_safe : float
        Output after a fault, V.
    """

    kernel, layout = _arc_step, ARC_P

    def __init__(
        self,
        *,
        model: PlantParams = PlantParams(),
        params: ARCParams = ARCParams(),
        dt: float = 1e-3,
        u_max: float = 10.0,
        u_safe: float = 0.0,
        plausibility: Plausibility = Plausibility(),
    ) -> None:
        self.arc_params = params
        s = np.zeros(N_ARC_STATE)
        init_arc_state(s, params.initial_theta(model))
        super().__init__(
            lambda: arc_values(model, params, dt),
            s,
            model=model,
            dt=dt,
            u_max=u_max,
            u_safe=u_safe,
            plausibility=plausibility,
        )


@register_controller("drc")
class DRC(ARC):
    """Deterministic robust control: ARC with the adaptation switched off (Γ = 0).

    Same parameters as :class:`ARC`; the ``gamma`` of ``params`` is replaced by zeros,
    so θ̂ stays at θ̂(0) (the nominal model by default).
    """

    def __init__(
        self,
        *,
        model: PlantParams = PlantParams(),
        params: ARCParams = ARCParams(),
        dt: float = 1e-3,
        u_max: float = 10.0,
        u_safe: float = 0.0,
        plausibility: Plausibility = Plausibility(),
    ) -> None:
        super().__init__(
            model=model,
            params=dataclasses.replace(params, gamma=(0.0, 0.0, 0.0)),
            dt=dt,
            u_max=u_max,
            u_safe=u_safe,
            plausibility=plausibility,
        )
