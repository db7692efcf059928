"""Industrial PI velocity controller with flow feed-forward: the honest baseline.

Feed-forward (from the nominal model, C_t = 0): in steady motion chamber 1
takes Q1 = A1 ẋ through the metering edge of Eq 3, Q1 = k_qx u √ΔP with
ΔP = P_s − P1 when extending (u ≥ 0) and P1 − P_t when retracting, so

    u_ff = A1 ẋ_d / (k_qx √ΔP).

ΔP is the measured one (floored at ``dp_min``), or a fixed ``dp_ff`` if given.

Gains from the linearised plant.  Around an operating point with valve
gain K_q = k_qx √ΔP the velocity obeys (Eqs 1–3 linearised, K_c ≈ 0)

    v/u = K_v k_h / (m s² + b s + k_h),   K_v = K_q/A1,   k_h = β_e (A1²/V1 + A2²/V2).

With u = u_ff + k_p e + k_i ∫e the characteristic polynomial is
m s³ + b s² + k_h (1 + K_v k_p) s + k_h K_v k_i, which Routh–Hurwitz makes
stable iff K_v k_i < (b/m)(1 + K_v k_p): independent of β_e and the volumes.
We set K_v k_p = ``kp_loop`` (0.5) and K_v k_i = ``omega_i`` (60 1/s, a loop
crossover of ≈ 70 rad/s), with K_v at the design pressure drop ``dp_design``
(default the zero-load value (P_s − P_t) A1³/(A1³ + A2³) ≈ 17.1 MPa,
K_v ≈ 0.0293 m/(s·V)).  Nominal b/m = 571 1/s gives a Routh limit of 857 1/s;
with b ×0.7 and m ×1.3 (the ±30 % errors) it is 461 1/s, 7.7× the design
value; a heavier load lowers K_v and only slows the loop.

Anti-windup: conditional integration, the integral stops while the
unsaturated output is beyond ±u_max and the error would push it further.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from arfic.control.arc import common_params
from arfic.control.base import (
    CompiledController, D_XS, D_XS_D1, D_XS_D2, D_Z1, K_PI, M_P1, M_V, P_DT, P_FIRST, P_UMAX,
    R_A, R_J, R_V, S_FIRST,
)
from arfic.errors import ConfigError
from arfic.plant.params import PlantParams

(PI_KP, PI_KI, PI_A1, PI_KQX, PI_PS, PI_PT, PI_FF, PI_DPFF, PI_DPMIN) = range(P_FIRST, P_FIRST + 9)
N_PI_PARAMS = P_FIRST + 9
S_PI_INT = S_FIRST                 # integral part of u, V
N_PI_STATE = S_FIRST + 1


@dataclass(frozen=True)
class PIParams:
    """Tuning of :class:`PIVelocity`.

    Attributes
    ----------
    kp_loop : float
        Dimensionless proportional loop gain K_v k_p.
    omega_i : float
        Integral loop gain K_v k_i, 1/s.
    kp, ki : float or None
        Explicit gains k_p [V·s/m] and k_i [V/m]; ``None`` derives them from
        ``kp_loop``, ``omega_i`` and the nominal model.
    dp_design : float or None
        Pressure drop of the design point, Pa; ``None`` = zero-load value.
    feedforward : bool
        Add the flow feed-forward u_ff.
    dp_ff : float or None
        Fixed pressure drop for u_ff, Pa; ``None`` uses the measured P1.
    dp_min : float
        Floor of the pressure drop under the square root, Pa.
    """

    kp_loop: float = 0.5
    omega_i: float = 60.0
    kp: float | None = None
    ki: float | None = None
    dp_design: float | None = None
    feedforward: bool = True
    dp_ff: float | None = None
    dp_min: float = 1.0e5
    name: str = field(default="pi", compare=False)

    def __post_init__(self) -> None:
        checks = (("kp_loop", ""), ("omega_i", "1/s"), ("kp", "V*s/m"), ("ki", "V/m"),
                  ("dp_design", "Pa"), ("dp_ff", "Pa"), ("dp_min", "Pa"))
        for key, unit in checks:
            v = getattr(self, key)
            if v is None:
                continue
            ok = math.isfinite(v) and (v >= 0 if key in ("kp_loop", "kp", "ki") else v > 0)
            if not ok:
                raise ConfigError(f"{self.name}.{key}", v, unit,
                                  "a finite number >= 0" if key in ("kp_loop", "kp", "ki") else "a finite number > 0")
        if not isinstance(self.feedforward, (bool, np.bool_)):
            raise ConfigError(f"{self.name}.feedforward", self.feedforward, "", "true or false")

    def gains(self, model: PlantParams) -> tuple[float, float]:
        """(k_p [V·s/m], k_i [V/m]) for the nominal ``model``."""
        a1c, a2c = model.A1 ** 3, model.A2 ** 3
        dp = self.dp_design if self.dp_design is not None else (model.P_s - model.P_t) * a1c / (a1c + a2c)
        kv = model.k_qx * math.sqrt(dp) / model.A1
        kp = self.kp if self.kp is not None else self.kp_loop / kv
        ki = self.ki if self.ki is not None else self.omega_i / kv
        return kp, ki


@njit(cache=True, inline="always")
def _pi_step(params, state, meas, ref, diag):
    """PI on the velocity error with flow feed-forward and conditional integration."""
    p = params
    xd = ref[R_V]
    e = xd - meas[M_V]
    u_ff = 0.0
    if p[PI_FF] != 0.0:
        if p[PI_DPFF] > 0.0:
            dp = p[PI_DPFF]
        elif xd >= 0.0:
            dp = p[PI_PS] - meas[M_P1]
        else:
            dp = meas[M_P1] - p[PI_PT]
        u_ff = p[PI_A1] * xd / (p[PI_KQX] * math.sqrt(max(dp, p[PI_DPMIN])))
    integ = state[S_PI_INT]
    u = u_ff + p[PI_KP] * e + integ
    umax = p[P_UMAX]
    if not ((u > umax and e > 0.0) or (u < -umax and e < 0.0)):
        state[S_PI_INT] = integ + p[PI_KI] * p[P_DT] * e
    diag[D_XS], diag[D_XS_D1], diag[D_XS_D2] = xd, ref[R_A], ref[R_J]
    diag[D_Z1] = -e
    return u


class PIVelocity(CompiledController):
    """PI velocity controller with velocity feed-forward and anti-windup.

    Parameters
    ----------
    model : PlantParams
        Nominal model used for the feed-forward and the derived gains (SI).
    params : PIParams
        Tuning (defaults derived from the linearised plant, see module docs).
    dt : float
        Control period, s.
    u_max : float
        Valve-voltage limit, V.
    u_safe : float
        Output after a fault, V.
    """

    kind = K_PI

    def __init__(self, *, model: PlantParams = PlantParams(), params: PIParams = PIParams(),
                 dt: float = 1e-3, u_max: float = 10.0, u_safe: float = 0.0) -> None:
        self.model, self.pi_params = model, params
        p = common_params(N_PI_PARAMS, dt, u_max, u_safe)
        p[PI_KP], p[PI_KI] = params.gains(model)
        p[PI_A1], p[PI_KQX], p[PI_PS], p[PI_PT] = model.A1, model.k_qx, model.P_s, model.P_t
        p[PI_FF] = 1.0 if params.feedforward else 0.0
        p[PI_DPFF] = params.dp_ff if params.dp_ff is not None else 0.0
        p[PI_DPMIN] = params.dp_min
        super().__init__(p, np.zeros(N_PI_STATE))
