"""Adaptive robust velocity control (ARC, paper Sec. 4) and its deterministic variant (DRC).

Derivation (re-done with θ̃ = θ − θ̂, θ = [1/m, d_n, β_e], NOTES.md #2–#10)
-------------------------------------------------------------------------
Step 1 (velocity loop).  With z1 = x2 − ẋ_s and z2 = z1 + k1∫z1 (Eq 16),
ż2 = ẋ2 − ẋ2eq, ẋ2eq = ẍ_s − k1 z1.  The virtual pressure command (Eq 18,
erratum #2: the acceleration is divided by θ̂1, not multiplied) is

    α2  = α2a + α2s,
    α2a = [b x2 + F_L − G + F_fc(x2) + (ẋ2eq − θ̂2)/θ̂1] / A1,
    α2s = −k2s1 z2 − h2 tanh(z2/ε2)        (h2 = 0 by default, NOTES #7).

Substituting x̄3 = z3 + α2 gives ż2 = θ1 A1 z3 + θ1 A1 α2s + θ̃ᵀφ2 + d̃ with
φ2 = [(ẋ2eq − θ̂2)/θ̂1, 1, 0] (Eq 19, whose first entry A1α2a − b x2 − F_L + G
− F_fc is the same number) and τ2 = w2 φ2 z2.

Step 2 (pressure loop).  z3 = x̄3 − α2, x̄3 = P1 − (A2/A1) P2, and
ż3 = θ3 [Q + k_qx f3 u] − α̇2 with Q = −f1 x2 − f2 C_t (P1 − P2).  α2 depends on
x2, F_L, ẋ_s, ẍ_s, ∫z1 and θ̂ (not on x1), so (NOTES #5)

    α̇2c = ∂α2/∂x2·x̂̇2 + ∂α2/∂F_L·Ḟ_L + ∂α2/∂ẋ_s·ẍ_s + ∂α2/∂ẍ_s·x⃛_s + ∂α2/∂(∫z1)·z1,
    x̂̇2  = θ̂1 Φ + θ̂2,   Φ = A1 x̄3 − b x2 − F_L + G − F_fc     (Eq 25)

and the uncomputable rest is ∂α2/∂x2 (θ̃1 Φ + θ̃2 + d̃) + ∂α2/∂θ̂·θ̂̇.  The input
(Eq 26, erratum #3: + (1/θ̂3) ∂α2/∂θ̂·θ̂̇) is u = N / (k_qx f3) with

    N  = N_a + N_s,
    N_a = f1 x2 + f2 C_t (P1 − P2) + [α̇2c − (w2/w3) θ̂1 A1 z2 + ∂α2/∂θ̂·θ̂̇] / θ̂3,
    N_s = −k3s1 z3 − h3 tanh(z3/ε3)            (h3 = 0 by default, NOTES #7),

which leaves ż3 = −(w2/w3) θ̂1 A1 z2 + θ3 k_qx f3 u_s + θ̃ᵀφ3 − ∂α2/∂x2 d̃ with
(Eq 27) φ3 = [(w2/w3) A1 z2 − ∂α2/∂x2 Φ, −∂α2/∂x2, Q + N_a] and τ = τ2 + w3 φ3 z3.

sign(u) (NOTES #9): f3 = h1 g1 + (A2/A1) h2 g2 > 0 whatever the sign, so
sign(u) = sign(N) and u = N / (k_qx f3(sign N)) exactly; N = 0 gives u = 0.

Discretisation at the control period T (all explicit, one step per call):

* Ḟ_L: filtered backward difference (NOTES #6), a first-order low-pass of
  (F_L,k − F_L,k−1)/T with time constant ``tau_FL_dot`` (a = e^(−T/τ)); the
  first sample returns 0 and seeds the filter, so there is no start-up spike.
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
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from arfic.control.base import (
    CompiledController, D_FL_DOT, D_TH1, D_TH2, D_TH3, D_XS, D_XS_D1, D_XS_D2, D_Z1,
    K_ARC, M_FL, M_P1, M_P2, M_V, M_X, P_DT, P_FIRST, P_UMAX, P_USAFE, R_A, R_J, R_V,
    S_FIRST,
)
from arfic.errors import ConfigError
from arfic.plant.params import PlantParams

# Parameter layout (after the common prefix): the nominal model, then the gains.
(A_A1, A_A2, A_B, A_FFC0, A_ETA, A_G, A_PS, A_PT, A_CT, A_KQX, A_V01, A_V02,
 A_XMIN, A_XMAX) = range(P_FIRST, P_FIRST + 14)
(A_K1, A_K2S1, A_K3S1, A_GAM1, A_GAM2, A_GAM3, A_W2, A_W3,
 A_TH1MIN, A_TH2MIN, A_TH3MIN, A_TH1MAX, A_TH2MAX, A_TH3MAX,
 A_TAUF, A_THDOT, A_H2, A_EPS2, A_H3, A_EPS3, A_DPMIN, A_FLA, A_ADSAT) = range(P_FIRST + 14, P_FIRST + 37)
N_ARC_PARAMS = P_FIRST + 37

# State layout (after the fault flag).
S_INT = S_FIRST                               # ∫z1 [m]
S_TH1, S_TH2, S_TH3 = S_FIRST + 1, S_FIRST + 2, S_FIRST + 3
S_FPREV, S_FDOT, S_FSEEDED = S_FIRST + 4, S_FIRST + 5, S_FIRST + 6
N_ARC_STATE = S_FIRST + 7


# ----------------------------------------------------------------------------- parameters
def _finite(name: str, v: float, unit: str) -> None:
    if not math.isfinite(v):
        raise ConfigError(name, v, unit, "a finite number")


def _pos(name: str, v: float, unit: str) -> None:
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(name, v, unit, "a finite number > 0")


def _nonneg(name: str, v: float, unit: str) -> None:
    if not (math.isfinite(v) and v >= 0):
        raise ConfigError(name, v, unit, "a finite number >= 0")


@dataclass(frozen=True)
class ARCParams:
    """Gains of the adaptive robust velocity controller (paper Tables 4–5, NOTES #6–#8).

    Attributes
    ----------
    k1 : float
        Integral weight of the sliding surface z2 = z1 + k1∫z1 (Eq 16), 1/s.
    k2s1 : float
        Velocity-loop feedback gain in α2s1 = −k2s1 z2 (Eq 18), Pa·s/m.
    k3s1 : float
        Pressure-loop feedback gain in u_s1 = −k3s1 z3/(k_qx f3) (Eq 26), 1/(Pa·s).
    gamma : tuple of 3 float
        Adaptation rates Γ = diag(Γ1, Γ2, Γ3) (Eq 14), units of θ_i²/(τ_i·s).
        All zeros gives the deterministic robust controller (DRC).
    w2, w3 : float
        Lyapunov weights (Eqs 21, 29); NOTES #8: w2 = w3 = 1.
    theta_min, theta_max : tuple of 3 float
        Bounds of θ = [1/m (1/kg), d_n (N/kg = m/s²), β_e (Pa)] (Table 4).
    theta0 : tuple of 3 float or None
        Initial estimates; ``None`` takes the nominal model: [1/m, 0, β_e].
    tau_FL_dot : float
        Time constant of the Ḟ_L filter (NOTES #6), s; 0 = raw backward difference.
    include_theta_dot : bool
        Feed the + (1/θ̂3) ∂α2/∂θ̂·θ̂̇ term forward in u_a (NOTES #3).
    adapt_when_saturated : bool
        Keep adapting while the valve saturates (False: freeze θ̂, anti-windup).
    h2, eps2 : float
        Smooth robust term α2s2 = −h2 tanh(z2/eps2): h2 in Pa (0 = off), eps2 in m/s.
    h3, eps3 : float
        Smooth robust term u_s2 = −h3 tanh(z3/eps3)/(k_qx f3): h3 in 1/s (0 = off), eps3 in Pa.
    dp_min : float or None
        Floor of the pressure drops under the valve square roots, Pa;
        ``None`` = 1e-3·(P_s − P_t) of the nominal model.
    """

    k1: float = 56.0
    k2s1: float = 1.86e7
    k3s1: float = 5.0e-7
    gamma: tuple[float, float, float] = (1.0e-18, 5.0e-12, 1.0e4)
    w2: float = 1.0
    w3: float = 1.0
    theta_min: tuple[float, float, float] = (5.0e-4, -30.0, 7.0e7)
    theta_max: tuple[float, float, float] = (6.0e-2, 30.0, 7.0e9)
    theta0: tuple[float, float, float] | None = None
    tau_FL_dot: float = 2.0e-3
    include_theta_dot: bool = True
    adapt_when_saturated: bool = False
    h2: float = 0.0
    eps2: float = 1.0e-3
    h3: float = 0.0
    eps3: float = 1.0e5
    dp_min: float | None = None
    name: str = field(default="arc", compare=False)

    def __post_init__(self) -> None:
        n = self.name
        for key in ("gamma", "theta_min", "theta_max") + (("theta0",) if self.theta0 is not None else ()):
            v = tuple(float(x) for x in getattr(self, key))
            if len(v) != 3:
                raise ConfigError(f"{n}.{key}", getattr(self, key), "", "a list of 3 numbers")
            object.__setattr__(self, key, v)
        _pos(f"{n}.k1", self.k1, "1/s")
        _pos(f"{n}.k2s1", self.k2s1, "Pa*s/m")
        _pos(f"{n}.k3s1", self.k3s1, "1/(Pa*s)")
        for i, g in enumerate(self.gamma):
            _nonneg(f"{n}.gamma[{i}]", g, "")
        _pos(f"{n}.w2", self.w2, "")
        _pos(f"{n}.w3", self.w3, "")
        units = ("1/kg", "N/kg", "Pa")
        for i in range(3):
            lo, hi = self.theta_min[i], self.theta_max[i]
            _finite(f"{n}.theta_min[{i}]", lo, units[i])
            _finite(f"{n}.theta_max[{i}]", hi, units[i])
            if not lo < hi:
                raise ConfigError(f"{n}.theta_max[{i}]", hi, units[i], f"greater than theta_min[{i}] = {lo}")
        for i in (0, 2):
            if self.theta_min[i] <= 0:
                raise ConfigError(f"{n}.theta_min[{i}]", self.theta_min[i], units[i],
                                  "> 0 (θ1 = 1/m and θ3 = β_e are positive, Assumption 3)")
        if self.theta0 is not None:
            for i in range(3):
                if not self.theta_min[i] <= self.theta0[i] <= self.theta_max[i]:
                    raise ConfigError(f"{n}.theta0[{i}]", self.theta0[i], units[i],
                                      f"in [theta_min, theta_max] = [{self.theta_min[i]}, {self.theta_max[i]}]")
        _nonneg(f"{n}.tau_FL_dot", self.tau_FL_dot, "s")
        for key in ("include_theta_dot", "adapt_when_saturated"):
            if not isinstance(getattr(self, key), (bool, np.bool_)):
                raise ConfigError(f"{n}.{key}", getattr(self, key), "", "true or false")
        _nonneg(f"{n}.h2", self.h2, "Pa")
        _pos(f"{n}.eps2", self.eps2, "m/s")
        _nonneg(f"{n}.h3", self.h3, "1/s")
        _pos(f"{n}.eps3", self.eps3, "Pa")
        if self.dp_min is not None:
            _pos(f"{n}.dp_min", self.dp_min, "Pa")

    def initial_theta(self, model: PlantParams) -> tuple[float, float, float]:
        """θ̂(0): ``theta0`` or the nominal model [1/m, 0, β_e], checked against the bounds."""
        th0 = self.theta0 if self.theta0 is not None else (1.0 / model.m, 0.0, model.beta_e)
        for i, u in enumerate(("1/kg", "N/kg", "Pa")):
            if not self.theta_min[i] <= th0[i] <= self.theta_max[i]:
                raise ConfigError(f"{self.name}.theta0[{i}]", th0[i], u,
                                  f"in [theta_min, theta_max] = [{self.theta_min[i]}, {self.theta_max[i]}] "
                                  "(the nominal model's value is used when theta0 is omitted)")
        return th0


def pack_arc(params: np.ndarray, model: PlantParams, g: ARCParams) -> None:
    """Write the nominal model and the gains ``g`` into ``params[P_FIRST:N_ARC_PARAMS]``."""
    p = params
    p[A_A1], p[A_A2], p[A_B], p[A_FFC0], p[A_ETA], p[A_G] = model.A1, model.A2, model.b, model.F_fc0, model.eta, model.G
    p[A_PS], p[A_PT], p[A_CT], p[A_KQX] = model.P_s, model.P_t, model.C_t, model.k_qx
    p[A_V01], p[A_V02], p[A_XMIN], p[A_XMAX] = model.V01, model.V02, model.x_min, model.x_max
    p[A_K1], p[A_K2S1], p[A_K3S1] = g.k1, g.k2s1, g.k3s1
    p[A_GAM1], p[A_GAM2], p[A_GAM3] = g.gamma
    p[A_W2], p[A_W3] = g.w2, g.w3
    p[A_TH1MIN], p[A_TH2MIN], p[A_TH3MIN] = g.theta_min
    p[A_TH1MAX], p[A_TH2MAX], p[A_TH3MAX] = g.theta_max
    p[A_TAUF] = g.tau_FL_dot
    p[A_FLA] = math.exp(-p[P_DT] / g.tau_FL_dot) if g.tau_FL_dot > 0 else 0.0   # Ḟ_L filter pole
    p[A_THDOT] = 1.0 if g.include_theta_dot else 0.0
    p[A_ADSAT] = 1.0 if g.adapt_when_saturated else 0.0
    p[A_H2], p[A_EPS2], p[A_H3], p[A_EPS3] = g.h2, g.eps2, g.h3, g.eps3
    p[A_DPMIN] = g.dp_min if g.dp_min is not None else 1e-3 * (model.P_s - model.P_t)


def init_arc_state(state: np.ndarray, th0: tuple[float, float, float]) -> None:
    state[S_TH1], state[S_TH2], state[S_TH3] = th0


def common_params(n: int, dt: float, u_max: float, u_safe: float) -> np.ndarray:
    """A parameter array of length ``n`` with the validated common prefix filled in."""
    _pos("dt", dt, "s")
    _pos("u_max", u_max, "V")
    if not (math.isfinite(u_safe) and abs(u_safe) <= u_max):
        raise ConfigError("u_safe", u_safe, "V", f"a finite voltage within ±u_max = ±{u_max} V")
    p = np.zeros(n)
    p[P_DT], p[P_UMAX], p[P_USAFE] = dt, u_max, u_safe
    return p


# ----------------------------------------------------------------------------- compiled maths
@njit(cache=True, inline="always")
def alpha2_terms(p, x2, F_L, xs, xs_d1, integ, th1, th2):
    """Virtual pressure command α2 (Eq 18 with NOTES #2) and all its partial derivatives.

    Parameters
    ----------
    p : ndarray
        Controller parameter array (``A_*`` layout).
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
    A1, k1, b, G, F_fc0, eta = p[A_A1], p[A_K1], p[A_B], p[A_G], p[A_FFC0], p[A_ETA]
    k2s1, h2, eps2 = p[A_K2S1], p[A_H2], p[A_EPS2]         # (read before any branch: see plant.dynamics.derivatives)
    z1 = x2 - xs
    z2 = z1 + k1 * integ                                   # Eq 16
    x2eq = xs_d1 - k1 * z1                                 # ẋ2eq, Eq 17
    th_ = math.tanh(eta * x2)
    f_fc = F_fc0 * th_
    df_fc = F_fc0 * eta * (1.0 - th_ * th_)                # d/dx2 of F_fc0 tanh(η x2)
    a2a = (b * x2 + F_L - G + f_fc + (x2eq - th2) / th1) / A1   # Eq 18, NOTES #2
    a2s = -k2s1 * z2                                       # α2s1
    da2s = -k2s1                                           # dα2s/dz2
    if h2 != 0.0:                                          # α2s2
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
    """Ḟ_L estimate [N/s]: low-pass filtered backward difference (NOTES #6); 0 on the first sample."""
    T, a = params[P_DT], params[A_FLA]
    seeded, f_prev, fd_prev = state[S_FSEEDED], state[S_FPREV], state[S_FDOT]
    fd = a * fd_prev + (1.0 - a) * (F_L - f_prev) / T if seeded != 0.0 else 0.0
    state[S_FSEEDED], state[S_FPREV], state[S_FDOT] = 1.0, F_L, fd
    return fd


@njit(cache=True, inline="always")
def _project_step(th, inc, lo, hi):
    """One period of Proj(Γτ) (Eqs 13–14): the estimate never leaves [lo, hi]."""
    c = th + inc
    if c != c:                     # NaN increment: no update
        c = th
    return min(max(c, lo), hi)


@njit(cache=True, inline="always")
def _valve_input(n, valve):
    """u = N / (k_qx f3(sign N)) [V] (Eq 26, NOTES #9: k_qx f3 > 0, so sign(u) = sign(N)).

    ``valve = (P1, P2, h1, h2, A2/A1, P_s, P_t, dp_min, k_qx)``; the pressure drops
    under the roots are floored at dp_min so f3 stays positive.
    """
    P1, P2, h1, h2, ar, ps, pt, dpm, kqx = valve
    if n >= 0.0:
        g1 = math.sqrt(max(ps - P1, dpm))
        g2 = math.sqrt(max(P2 - pt, dpm))
    else:
        g1 = math.sqrt(max(P1 - pt, dpm))
        g2 = math.sqrt(max(ps - P2, dpm))
    return n / (kqx * (h1 * g1 + ar * h2 * g2))


@njit(cache=True, inline="always")
def arc_core(params, state, meas, xs, xs_d1, xs_d2, fl_dot, diag):
    """ARC law (Eqs 16–27, NOTES #2–#10) tracking ẋ_s; updates ∫z1 and θ̂; returns u [V] unlimited."""
    p = params
    T = p[P_DT]
    A1, A2 = p[A_A1], p[A_A2]
    ar = A2 / A1
    x1 = min(max(meas[M_X], p[A_XMIN]), p[A_XMAX])
    x2, P1, P2, F_L = meas[M_V], meas[M_P1], meas[M_P2], meas[M_FL]
    th1, th2, th3 = state[S_TH1], state[S_TH2], state[S_TH3]
    integ = state[S_INT]
    w2, w3 = p[A_W2], p[A_W3]

    a2, d_x2, d_fl, d_xs, d_xs1, d_int, d_th1, d_th2, x2eq, z2 = alpha2_terms(
        p, x2, F_L, xs, xs_d1, integ, th1, th2)
    z1 = x2 - xs
    x3b = P1 - ar * P2
    z3 = x3b - a2
    phi = A1 * x3b - p[A_B] * x2 - F_L + p[A_G] - p[A_FFC0] * math.tanh(p[A_ETA] * x2)
    x2hat_dot = th1 * phi + th2                                                  # Eq 25
    a2c_dot = d_x2 * x2hat_dot + d_fl * fl_dot + d_xs * xs_d1 + d_xs1 * xs_d2 + d_int * z1  # NOTES #5

    h1 = 1.0 / (p[A_V01] + A1 * x1)
    h2 = 1.0 / (p[A_V02] - A2 * x1)
    f1 = h1 * A1 + ar * h2 * A2                                                   # Eq 8
    f2 = h1 + ar * h2
    q = -f1 * x2 - f2 * p[A_CT] * (P1 - P2)
    n_a0 = -q + (a2c_dot - w2 / w3 * th1 * A1 * z2) / th3                        # k_qx f3 u_a, Eq 26 …
    n_s = -p[A_K3S1] * z3                                                        # k_qx f3 u_s
    if p[A_H3] != 0.0:
        n_s -= p[A_H3] * math.tanh(z3 / p[A_EPS3])
    valve = (P1, P2, h1, h2, ar, p[A_PS], p[A_PT], p[A_DPMIN], p[A_KQX])
    umax = p[P_UMAX]
    gam1, gam2, gam3 = p[A_GAM1], p[A_GAM2], p[A_GAM3]
    bounds = (p[A_TH1MIN], p[A_TH2MIN], p[A_TH3MIN], p[A_TH1MAX], p[A_TH2MAX], p[A_TH3MAX])
    thdot_on, adapt_sat = p[A_THDOT], p[A_ADSAT]

    u0 = _valve_input(n_a0 + n_s, valve)
    if adapt_sat == 0.0 and (u0 > umax or u0 < -umax):
        th1n, th2n, th3n, u = th1, th2, th3, u0    # saturated: θ̂ frozen (anti-windup)
    else:
        # Adaptation of θ̂1, θ̂2 (τ = w2 φ2 z2 + w3 φ3 z3, Eqs 19, 27, 14).
        tau1 = w2 * (x2eq - th2) / th1 * z2 + (w2 * A1 * z2 - w3 * d_x2 * phi) * z3
        tau2 = w2 * z2 - w3 * d_x2 * z3
        th1n = _project_step(th1, T * gam1 * tau1, bounds[0], bounds[3])
        th2n = _project_step(th2, T * gam2 * tau2, bounds[1], bounds[4])
        a2_th_dot = thdot_on * (d_th1 * (th1n - th1) + d_th2 * (th2n - th2)) / T  # ∂α2/∂θ̂·θ̂̇
        n_a = n_a0 + a2_th_dot / th3                                              # … with its θ̂̇ term
        tau3 = w3 * (q + n_a) * z3                                                # φ3[2] = k_qx f3 u_a + Q
        th3n = _project_step(th3, T * gam3 * tau3, bounds[2], bounds[5])
        u = _valve_input(n_a + n_s, valve)

    if not ((u > umax and z1 < 0.0) or (u < -umax and z1 > 0.0)):   # conditional integration
        integ = integ + T * z1
    state[S_INT], state[S_TH1], state[S_TH2], state[S_TH3] = integ, th1n, th2n, th3n

    diag[D_XS], diag[D_XS_D1], diag[D_XS_D2] = xs, xs_d1, xs_d2
    diag[D_TH1], diag[D_TH2], diag[D_TH3] = th1n, th2n, th3n
    diag[D_FL_DOT] = fl_dot
    diag[D_Z1] = z1
    return u


@njit(cache=True, inline="always")
def _arc_step(params, state, meas, ref, diag):
    """ARC alone: ẋ_s = ẋ_d."""
    fl_dot = load_rate_update(params, state, meas[M_FL])
    return arc_core(params, state, meas, ref[R_V], ref[R_A], ref[R_J], fl_dot, diag)


# ----------------------------------------------------------------------------- classes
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

    kind = K_ARC

    def __init__(self, *, model: PlantParams = PlantParams(), params: ARCParams = ARCParams(),
                 dt: float = 1e-3, u_max: float = 10.0, u_safe: float = 0.0) -> None:
        self.model = model
        self.arc_params = params
        p = common_params(N_ARC_PARAMS, dt, u_max, u_safe)
        pack_arc(p, model, params)
        s = np.zeros(N_ARC_STATE)
        init_arc_state(s, params.initial_theta(model))
        super().__init__(p, s)


class DRC(ARC):
    """Deterministic robust control: ARC with the adaptation switched off (Γ = 0).

    Same parameters as :class:`ARC`; the ``gamma`` of ``params`` is replaced by zeros,
    so θ̂ stays at θ̂(0) (the nominal model by default).
    """

    def __init__(self, *, model: PlantParams = PlantParams(), params: ARCParams = ARCParams(),
                 dt: float = 1e-3, u_max: float = 10.0, u_safe: float = 0.0) -> None:
        super().__init__(model=model, params=dataclasses.replace(params, gamma=(0.0, 0.0, 0.0)),
                         dt=dt, u_max=u_max, u_safe=u_safe)
