"""The actuator's equations of motion (paper Eqs 1–6) as pure compiled functions.

State ``x = [x_p, ẋ_p, P1, P2, P_L]`` (m, m/s, Pa, Pa, Pa); input ``u`` is the
drive-valve voltage, V.  :func:`rhs_into` is the single implementation used by
the fixed-step integrator, by the fast simulation loop and (through
:func:`rhs`) by scipy's ``solve_ivp`` or python-control.  Time enters only
through the exogenous inputs (load command or force, disturbance), which the
simulator samples once per control period and holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numba import njit

from arfic.plant.loads import (
    LOAD_CYLINDER, LOAD_FORCE, LOAD_SPRING_DAMPER, LoadModel, ThrottlingCylinder,
)
from arfic.plant.params import (
    I_A1, I_A2, I_A3, I_B, I_INVM, I_BETA, I_CT, I_ETA, I_FFC0, I_G, I_KQX, I_KQXL, I_M,
    I_DPTR, I_PS, I_PT, I_V01, I_V02, I_VL0, I_XMAX, I_XMIN, PlantParams,
)
from arfic.schedule import Schedule, schedule_eval

N_STATE = 5
STATE_NAMES = ("x_p", "v", "P1", "P2", "P_L")
X_P, X_V, X_P1, X_P2, X_PL = range(5)


@njit(cache=True, inline="always")
def ssqrt(d: float, d_tr: float) -> float:
    """Orifice law: signed square root sign(d)·√|d| [√Pa], so flow reverses with Δp.

    With ``d_tr > 0`` the root is regularised as ``d / (d² + d_tr²)^¼``: equal
    to the signed root to a relative 1e-3 for |d| > 22·d_tr, linear (laminar)
    near d = 0, and smooth everywhere, so that fixed-step RK4 keeps its fourth
    order when a pressure difference crosses zero (a pure root has an infinite
    slope there).  ``d_tr = 0`` gives the pure signed root.
    """
    if d_tr > 0.0:
        return d / math.sqrt(math.sqrt(d * d + d_tr * d_tr))
    return math.sqrt(d) if d >= 0.0 else -math.sqrt(-d)


@njit(cache=True, inline="always")
def valve_flows(u: float, P1: float, P2: float, p: np.ndarray) -> tuple[float, float]:
    """Drive valve flows Q1 (into chamber 1) and Q2 (out of chamber 2), m³/s (Eqs 3–4).

    ``x_v = k_x·u``; for u >= 0 chamber 1 connects to supply and chamber 2 to tank,
    for u < 0 the reverse.  The signed square root keeps mass conservation when a
    chamber pressure crosses the supply or tank pressure.
    """
    kq = p[I_KQX] * u
    tr = p[I_DPTR]
    if u >= 0.0:
        return kq * ssqrt(p[I_PS] - P1, tr), kq * ssqrt(P2 - p[I_PT], tr)
    return kq * ssqrt(P1 - p[I_PT], tr), kq * ssqrt(p[I_PS] - P2, tr)


N_EXO = 2  # exogenous inputs: load input (u_L [V] or prescribed F_L [N]), disturbance f [N]


@njit(cache=True, inline="always")
def exogenous(t: float, load: np.ndarray, dist: np.ndarray, exo: np.ndarray) -> None:
    """Sample the exogenous inputs at ``t``: ``exo = [u_L or F_L(t), f(t)]``.

    The simulator samples them at the start of each control period and holds
    them, like the valve voltage (a rig's DAQ writes u_L at the control rate).
    """
    kind = load[0]
    exo[0] = schedule_eval(load[1:], t) if kind != LOAD_SPRING_DAMPER else 0.0
    exo[1] = schedule_eval(dist, t)


@njit(cache=True, inline="always")
def load_force(x: np.ndarray, exo: np.ndarray, p: np.ndarray, load: np.ndarray) -> float:
    """Load force F_L on the mass, N (positive opposes +x motion, Eq 1)."""
    kind = load[0]
    if kind == LOAD_CYLINDER:
        return p[I_A3] * x[X_PL]
    if kind == LOAD_SPRING_DAMPER:
        pen = x[X_P] - load[3]
        if pen <= 0.0:
            return 0.0
        return max(0.0, load[1] * pen + load[2] * x[X_V])
    return exo[0]


@njit(cache=True, inline="always", error_model="numpy")
def rhs_into(x: np.ndarray, u: float, exo: np.ndarray, p: np.ndarray, load: np.ndarray,
             dx: np.ndarray) -> None:
    """Write ẋ into ``dx`` for state ``x`` with valve voltage ``u`` [V].

    ``exo`` are the exogenous inputs (see :func:`exogenous`), ``p`` is
    ``PlantParams.pack()`` and ``load`` a packed load model.
    """
    xp, v, P1, P2, PL = x[0], x[1], x[2], x[3], x[4]
    A1, A2, A3 = p[I_A1], p[I_A2], p[I_A3]
    cylinder = load[0] == LOAD_CYLINDER
    FL = A3 * PL if cylinder else load_force(x, exo, p, load)
    Ffc = p[I_FFC0] * math.tanh(p[I_ETA] * v)
    # Eq 1: m ẍ_p = P1 A1 − P2 A2 − b ẋ_p − F_L + G − F_fc + f
    dx[0] = v
    dx[1] = (A1 * P1 - A2 * P2 - p[I_B] * v - FL + p[I_G] - Ffc + exo[1]) * p[I_INVM]
    # Eqs 2–3: chamber pressures; β_e/V of the chambers from one division.
    V1 = p[I_V01] + A1 * xp
    V2 = p[I_V02] - A2 * xp
    VL = p[I_VL0] - A3 * xp if cylinder else 1.0
    r = p[I_BETA] / (V1 * V2 * VL)
    Q1, Q2 = valve_flows(u, P1, P2, p)
    leak = p[I_CT] * (P1 - P2)
    dx[2] = r * V2 * VL * (Q1 - A1 * v - leak)
    dx[3] = r * V1 * VL * (-Q2 + A2 * v + leak)
    # Load chamber (NOTES.md, "The load cylinder"); other loads hold P_L.
    if cylinder:
        qL = p[I_KQXL] * abs(exo[0]) * ssqrt(PL - p[I_PT], p[I_DPTR])
        dx[4] = r * V1 * V2 * (A3 * v - qL)
    else:
        dx[4] = 0.0


@njit(cache=True, inline="always")
def rk4_advance(x: np.ndarray, u: float, exo: np.ndarray, h: float, n: int, p: np.ndarray,
                load: np.ndarray, work: np.ndarray) -> int:
    """Advance ``x`` in place by ``n`` classical RK4 steps of ``h`` [s], ``u`` and ``exo`` held.

    ``work`` is scratch of shape (5, N_STATE).  Returns 0 on success, 1 if the
    piston reached an end of the stroke, 2 if the state became non-finite; on
    an event ``x`` holds the state at the end of the step that crossed it.
    """
    k1, k2, k3, k4, xs = work[0], work[1], work[2], work[3], work[4]
    ns = N_STATE
    for _ in range(n):
        rhs_into(x, u, exo, p, load, k1)
        for i in range(ns):
            xs[i] = x[i] + 0.5 * h * k1[i]
        rhs_into(xs, u, exo, p, load, k2)
        for i in range(ns):
            xs[i] = x[i] + 0.5 * h * k2[i]
        rhs_into(xs, u, exo, p, load, k3)
        for i in range(ns):
            xs[i] = x[i] + h * k3[i]
        rhs_into(xs, u, exo, p, load, k4)
        for i in range(ns):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        for i in range(ns):
            if not np.isfinite(x[i]):
                return 2
        if x[X_P] <= p[I_XMIN] or x[X_P] >= p[I_XMAX]:
            return 1
    return 0


_ZERO = Schedule.constant(0.0, name="disturbance")


@dataclass(frozen=True)
class Actuator:
    """The plant: parameters, a load model and a lumped disturbance f(t) [N].

    ``Actuator(...).rhs(t, x, u)`` and :func:`rhs` evaluate Eqs 1–6 through the
    compiled :func:`rhs_into`; ``packed()`` gives the arrays for the fast path.
    """

    plant: PlantParams = field(default_factory=PlantParams)
    load: LoadModel = field(default_factory=ThrottlingCylinder)
    disturbance: Schedule = _ZERO

    @cached_property
    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(plant, load, disturbance)`` as float64 arrays for the kernels."""
        return self.plant.pack(), self.load.pack(), self.disturbance.pack()

    def initial_state(self) -> np.ndarray:
        return self.plant.initial_state()

    def rhs(self, t: float, x: np.ndarray, u: float) -> np.ndarray:
        return rhs(t, x, u, self)


def rhs(t: float, x: np.ndarray, u: float | np.ndarray, params: Actuator | None = None) -> np.ndarray:
    """Plain ``f(t, x, u, params)`` form of the dynamics, for ``solve_ivp`` or python-control.

    Parameters
    ----------
    t : float
        Time, s.
    x : array_like, shape (5,)
        ``[x_p, ẋ_p, P1, P2, P_L]`` in m, m/s, Pa, Pa, Pa.
    u : float or array_like of one element
        Drive-valve voltage, V.
    params : Actuator, optional
        Plant, load and disturbance; the paper's defaults if omitted.

    Returns
    -------
    ndarray, shape (5,)
        dx/dt.
    """
    act = Actuator() if params is None else params
    p, load, dist = act.packed
    exo = np.empty(N_EXO)
    exogenous(float(t), load, dist, exo)
    dx = np.empty(N_STATE)
    rhs_into(np.asarray(x, dtype=np.float64), float(np.asarray(u).reshape(-1)[0]), exo, p, load, dx)
    return dx
