"""The actuator's equations of motion (paper Eqs 1–6) as pure compiled functions.

State ``x = [x_p, ẋ_p, P1, P2, P_L]`` (m, m/s, Pa, Pa, Pa), followed by the servo valve's
``u_v, u̇_v`` (V, V/s) when the actuator has spool dynamics ([D25], :mod:`arfic.plant.rig`); input
``u`` is the drive-valve voltage, V.  :func:`derivatives` is the single implementation used
by the fixed-step integrator, by the fast simulation loop and (through
:func:`rhs_into` and :func:`rhs`) by scipy's ``solve_ivp`` or python-control.
Time enters only through the exogenous inputs (load command or force,
disturbance), which the simulator samples once per control period and holds.
"""

from __future__ import annotations

import functools
import math
from collections import namedtuple
from dataclasses import dataclass, field
from functools import cached_property
from typing import Mapping

import numpy as np
from arfic.core.cache import entry, njit, variant
from arfic.plant.loads import (
    X_LQ,
    LoadModel,
    ThrottlingCylinder,
    _keep,
    _no_params,
    _no_rates,
    _no_states,
    _no_store,
    _schedule_input,
    _stateless_force,
    load_bindings,
    load_class,
    load_states,
)
from arfic.core.errors import ConfigError
from arfic.plant.params import PLANT, PlantParams
from arfic.plant.rig import N_RIG, RIG, VALVE_STATE, EndStops, ServoValve, rig_values
from arfic.plant.physics import (  # noqa: F401 (ssqrt re-exported)
    chamber_volumes,
    friction,
    mixture_bulk_modulus,
    mixture_pressure,
    mixture_volume,
    ssqrt,
    valve_drops,
)
from arfic.core.declare import signal, signals, slot_values
from arfic.core.schedule import Schedule, schedule_eval

#: The plant state integrated by :func:`rk4_advance`, in state order.
STATE = signals(
    "STATE",
    __name__,
    "plant (state)",
    signal("x_p", "m", "Piston position from the start position"),
    signal("v", "m/s", "Piston velocity"),
    signal("P1", "Pa", "Cap-side chamber pressure (gauge)", eq="Eq 2"),
    signal("P2", "Pa", "Rod-side chamber pressure (gauge)", eq="Eq 2"),
    signal("P_L", "Pa", "Load-chamber pressure (gauge)", eq="[D18]"),
)
N_STATE = len(STATE)
STATE_NAMES = STATE._fields
X_P, X_V, X_P1, X_P2, X_PL = STATE

#: The plant's other outputs.
OUTPUTS = signals(
    "OUTPUTS",
    __name__,
    "plant (outputs)",
    signal("F_L", "N", "Load force on the mass (positive opposes +x motion, Eq 1)", eq="Eq 1"),
)

#: The plant's exogenous inputs (held over a control period, :func:`exogenous`).
INPUTS = signals(
    "INPUTS",
    __name__,
    "plant (exogenous inputs)",
    signal("u_L", "V", "Load-valve command (the load cylinder's opening is proportional to -u_L)"),
    signal("F_load", "N", "Prescribed load force (positive opposes +x motion)"),
    signal("f_d", "N", "Lumped disturbance force of Eq 1", eq="Eq 1"),
)
#: Where the servo valve's states (:data:`~arfic.plant.rig.VALVE_STATE`, [D25]) sit in the state array.
X_UV, X_UVD = N_STATE + VALVE_STATE.u_v, N_STATE + VALVE_STATE.u_v_dot


@njit(cache=True, inline="always")
def orifice_flows(
    u: float, P1: float, P2: float, k_qx: float, P_s: float, P_t: float, dp_tr: float
) -> tuple[float, float]:
    """Drive valve flows Q1 (into chamber 1) and Q2 (out of chamber 2), m³/s (Eqs 3–4).

    ``x_v = k_x·u``; for u >= 0 chamber 1 connects to supply and chamber 2 to tank,
    for u < 0 the reverse.  The signed square root keeps mass conservation when a
    chamber pressure crosses the supply or tank pressure.
    """
    kq = k_qx * u
    d1, d2 = valve_drops(u >= 0.0, P1, P2, P_s, P_t)
    return kq * ssqrt(d1, dp_tr), kq * ssqrt(d2, dp_tr)


@njit(cache=True, inline="always")
def valve_flows(u: float, P1: float, P2: float, p: np.ndarray) -> tuple[float, float]:
    """:func:`orifice_flows` with the valve numbers of ``p = PlantParams.pack()``."""
    return orifice_flows(u, P1, P2, p[PLANT.k_qx], p[PLANT.P_s], p[PLANT.P_t], p[PLANT.dp_transition])


N_EXO = 2  # exogenous inputs: load input (u_L [V] or prescribed F_L [N]), disturbance f [N]


# The load kind's compiled parts (arfic.plant.loads.load_bindings).  These are the template's: every function
# below that reads them is compiled once per load kind by plant_kernels(), with the kind's own.
LOAD_FORCE, LOAD_INPUT, LOAD_PARAMS, LOAD_CHAMBER = _stateless_force, _schedule_input, _no_params, True
# A load's own states q (x[X_LQ:], after the valve's): read, stored, their rates and RK4's q + a·k.
LOAD_STATES, LOAD_STORE, LOAD_RATES, LOAD_ADD = _no_states, _no_store, _no_rates, _keep
assert X_LQ == N_STATE + len(VALVE_STATE)


@njit(cache=True, inline="always")
def exogenous(t: float, load: np.ndarray, dist: np.ndarray, exo: np.ndarray) -> None:
    """Sample the exogenous inputs at ``t``: ``exo = [u_L or F_L(t) or 0, f(t)]``.

    The simulator samples them at the start of each control period and holds
    them, like the valve voltage (a rig's DAQ writes u_L at the control rate).
    """
    exo[0] = LOAD_INPUT(load, t)
    exo[1] = schedule_eval(dist, t)


def contact_force(kind: float, xp: float, v: float, PL: float, F_in: float, A3: float, lp: tuple) -> float:
    """Load force F_L on the mass, N (positive opposes +x motion, Eq 1), of the load of code ``kind``.

    ``F_in`` is the exogenous load input (the prescribed force of a force load), ``lp`` the
    load's numbers (``params_kernel`` of its class, e.g. stiffness, damping, contact position).
    """
    return entry(load_class(kind).force_kernel)(xp, v, PL, F_in, A3, lp)


@njit(cache=True, inline="always")
def load_force(x: np.ndarray, exo: np.ndarray, p: np.ndarray, load: np.ndarray) -> float:
    """Load force F_L on the mass, N, for state ``x`` and packed ``load``."""
    return LOAD_FORCE(x[X_P], x[X_V], x[X_PL], exo[0], p[PLANT.A3], LOAD_PARAMS(load), LOAD_STATES(x))


#: What :func:`derivatives` reads, held over a control period: every slot of :data:`~arfic.plant.params.PLANT`
#: under its declared name (fields, then derived numbers), the load's numbers ``lp`` and the inputs.
PlantNumbers = namedtuple("PlantNumbers", PLANT._fields + ("lp", "u_L", "f"))


@njit(cache=True, inline="always")
def plant_numbers(exo: np.ndarray | tuple, p: np.ndarray, load: np.ndarray) -> PlantNumbers:
    """The :class:`PlantNumbers` of ``p = PlantParams.pack()``, a packed ``load`` and the inputs ``exo``."""
    return PlantNumbers(*slot_values(p, PLANT), LOAD_PARAMS(load), exo[0], exo[1])


@njit(cache=True, inline="always", error_model="numpy")
def derivatives(
    s: tuple,
    u: float,
    c: PlantNumbers,
    valve: bool,
    content: bool = False,
    guess: tuple = (0.0, 0.0, 0.0),
    q: tuple = (0.0,),
    air: bool = True,
) -> tuple:
    """ẋ as a tuple for the state tuple ``s = (x_p, ẋ_p, P1, P2, P_L, u_v, u̇_v)`` with valve voltage ``u`` [V].

    ``q``: the load's own states (the load force reads them; their rates are ``LOAD_RATES``).
    ``c`` holds the plant, load and exogenous inputs (:func:`plant_numbers`).  ``content`` (the
    entrained-air model in :func:`rk4_advance`, [D23]): the chambers' entries of ``s`` are their oil
    contents M = V/(e + g) [m³] instead of pressures, each pressure is solved from V/M
    (:func:`~arfic.plant.physics.mixture_pressure`, Newton from ``guess``) and the rates returned for
    them are Ṁ = (M/V)·(net inflow), the same Eqs 2–3 (d(V/(e+g))/dt = Q/(e+g) since β = (e+g)/−d(e+g)/dP).
    ``air`` False: the plant has no entrained air (``c.air == 0``, as the RK4 steps of the constant-β plant
    know when compiled), so the stages do not test it.
    With the servo valve on (``valve``: ``c.valve != 0``, [D25]) the orifices see the spool's clip(u_v, ±u_sat)
    and u_v follows u (second order); else u itself and the spool's rates are 0.  With contact stops, beyond an end of
    the stroke the stop's force max(0, k·δ + c·ẋ_p) (δ the penetration) acts on the mass.
    Returns the seven rates and the three pressures it used (the next solve's guesses).
    Only scalars, no arrays: an array in use across a branch costs numba two
    atomic reference-count updates per call, which were most of the fast
    loop's time.
    """
    xp, v, P1, P2, PL, uv, uvd = s
    A1, A2, A3 = c.A1, c.A2, c.A3
    cylinder = LOAD_CHAMBER
    V1, V2 = chamber_volumes(c.V01, c.V02, A1, A2, xp)
    VL = c.V_L0 - A3 * xp if cylinder else 1.0
    M1, M2, ML = P1, P2, PL
    if content:
        for i in range(3 if cylinder else 2):  # one call site: numba inlines it once
            M, V, G = (M1, V1, guess[0]) if i == 0 else ((M2, V2, guess[1]) if i == 1 else (ML, VL, guess[2]))
            P = mixture_pressure(V / M, c.inv_beta_e, c.air_g0, c.inv_n, c.p_off, G)
            if i == 0:
                P1 = P
            elif i == 1:
                P2 = P
            else:
                PL = P
    FL = LOAD_FORCE(xp, v, PL, c.u_L, A3, c.lp, q)
    Ffc = friction(c.F_fc0, c.eta, v)[0]
    # Eq 1: m ẍ_p = P1 A1 − P2 A2 − b ẋ_p − F_L + G − F_fc + f
    acc = (A1 * P1 - A2 * P2 - c.b * v - FL + c.G - Ffc + c.f) * c.inv_m
    if c.stops != 0.0 and (xp > c.x_max or xp < c.x_min):  # a stiff, damped stop ([D25]): it pushes, never pulls
        if xp > c.x_max:
            F_stop = max(c.k_stop * (xp - c.x_max) + c.c_stop * v, 0.0)
        else:
            F_stop = min(c.k_stop * (xp - c.x_min) + c.c_stop * v, 0.0)
        acc -= F_stop * c.inv_m
    u_o, duv, duvd = u, 0.0, 0.0
    if valve:  # the spool's second order; the orifices see its position within its travel ([D25])
        u_o = min(max(uv, -c.u_sat), c.u_sat)
        duv, duvd = uvd, c.w_v * (c.w_v * (u - uv) - 2.0 * c.zeta_v * uvd)
    # Eqs 2–3: chamber pressures, dP/dt = β(P)/V · (net inflow).
    if content:  # oil contents: Ṁ = (M/V)·(inflow); the volume change is in V
        k1, k2, kL = M1 / V1, M2 / V2, ML / VL
    elif air and c.air != 0.0:  # the mixture bulk modulus of each chamber's oil with entrained air ([D21])
        k1 = k2 = kL = 0.0
        for i in range(3 if cylinder else 2):  # one call site: numba inlines it once
            P, V = (P1, V1) if i == 0 else ((P2, V2) if i == 1 else (PL, VL))
            k = mixture_bulk_modulus(P, c.inv_beta_e, c.air_g0, c.inv_n, c.p_off) / V
            if i == 0:
                k1 = k
            elif i == 1:
                k2 = k
            else:
                kL = k
    else:  # the constant β_e of Eq 2: β_e/V of the chambers from one division
        r = c.beta_e / (V1 * V2 * VL)
        k1, k2, kL = r * V2 * VL, r * V1 * VL, r * V1 * V2
    Q1, Q2 = orifice_flows(u_o, P1, P2, c.k_qx, c.P_s, c.P_t, c.dp_transition)
    leak = c.C_t * (P1 - P2)
    w = 0.0 if content else v  # the displacement flows A·v: in the volumes when integrating contents
    dP1 = k1 * (Q1 - A1 * w - leak)
    dP2 = k2 * (-Q2 + A2 * w + leak)
    # Load chamber ([D18], the load cylinder); other loads hold P_L.
    dPL = kL * (A3 * w - c.k_qxL * abs(c.u_L) * ssqrt(PL - c.P_t, c.dp_transition)) if cylinder else 0.0
    return v, acc, dP1, dP2, dPL, duv, duvd, P1, P2, PL


@njit(cache=True, inline="always", error_model="numpy")
def _rhs_into(x: np.ndarray, u: float, exo: np.ndarray, p: np.ndarray, load: np.ndarray, dx: np.ndarray) -> None:
    """Write ẋ (:func:`derivatives`) into ``dx`` for the state array ``x`` (7 entries with the servo valve,
    then the load's own states)."""
    valve = p[PLANT.valve] != 0.0
    s = (x[0], x[1], x[2], x[3], x[4], x[X_UV] if valve else 0.0, x[X_UVD] if valve else 0.0)
    c = plant_numbers(exo, p, load)
    q = LOAD_STATES(x)
    d = derivatives(s, u, c, valve, False, (0.0, 0.0, 0.0), q)
    dx[0], dx[1], dx[2], dx[3], dx[4] = d[:5]
    if valve:
        dx[X_UV], dx[X_UVD] = d[5], d[6]
    LOAD_STORE(dx, LOAD_RATES(x[0], x[1], q, c.u_L, c.lp))


@njit(cache=True, inline="always")
def _add(s: tuple, a: float, k: tuple, valve: bool) -> tuple:
    """``s + a·k`` for 7-tuples; without the servo valve its two entries of ``s`` as they are (its rates are 0)."""
    return (
        s[0] + a * k[0],
        s[1] + a * k[1],
        s[2] + a * k[2],
        s[3] + a * k[3],
        s[4] + a * k[4],
        s[5] + a * k[5] if valve else s[5],
        s[6] + a * k[6] if valve else s[6],
    )


@njit(cache=True, inline="always")
def _rk4_steps(
    s: tuple,
    q: tuple,
    u: float,
    c: PlantNumbers,
    h: float,
    n: int,
    content: bool,
    valve: bool,
    guess: tuple,
    x_min: float,
    x_max: float,
) -> tuple:
    """The ``n`` RK4 steps of :func:`rk4_advance` from ``s`` and the load's states ``q`` (``content``: oil
    contents, [D23]; ``valve``: the servo valve's dynamics, [D25]): ``(s, q, guess, event, touched)``."""
    event, step, touched = 0, 0, False
    if not valve:  # the spool's entries: zeros that no stage moves, constants in this copy of the steps
        s = (s[0], s[1], s[2], s[3], s[4], 0.0, 0.0)
    while event == 0 and step < n:
        step += 1
        # the four stages written out: derivatives() is compiled once and inlined by LLVM at each (forceinline,
        # plant_kernels), not copied by numba; the sum is k1 + 2 k2 + 2 k3 + k4, left to right
        d = derivatives(s, u, c, valve, content, guess, q, content)
        k1, kq1 = d[:7], LOAD_RATES(s[0], s[1], q, c.u_L, c.lp)
        y, qy = _add(s, 0.5 * h, k1, valve), LOAD_ADD(q, 0.5 * h, kq1)
        d = derivatives(y, u, c, valve, content, d[7:], qy, content)
        k2, kq2 = d[:7], LOAD_RATES(y[0], y[1], qy, c.u_L, c.lp)
        y, qy = _add(s, 0.5 * h, k2, valve), LOAD_ADD(q, 0.5 * h, kq2)
        d = derivatives(y, u, c, valve, content, d[7:], qy, content)
        k3, kq3 = d[:7], LOAD_RATES(y[0], y[1], qy, c.u_L, c.lp)
        y, qy = _add(s, h, k3, valve), LOAD_ADD(q, h, kq3)
        d = derivatives(y, u, c, valve, content, d[7:], qy, content)
        k4, kq4 = d[:7], LOAD_RATES(y[0], y[1], qy, c.u_L, c.lp)
        guess = d[7:]
        acc = _add(_add(_add(k1, 2.0, k2, valve), 2.0, k3, valve), 1.0, k4, valve)
        qacc = LOAD_ADD(LOAD_ADD(LOAD_ADD(kq1, 2.0, kq2), 2.0, kq3), 1.0, kq4)
        s = _add(s, h / 6.0, acc, valve)
        q = LOAD_ADD(q, h / 6.0, qacc)
        for i in range(N_STATE + 2):
            if not math.isfinite(s[i]):
                event = 2
        for i in range(len(q)):
            if not math.isfinite(q[i]):
                event = 2
        if event == 0 and (s[X_P] <= x_min or s[X_P] >= x_max):
            if c.stops != 0.0:
                touched = True
            else:
                event = 1
    return s, q, guess, event, touched


@njit(cache=True, inline="always")
def rk4_advance(
    x: np.ndarray, u: float, exo: np.ndarray | tuple, h: float, n: int, p: np.ndarray, load: np.ndarray
) -> int:
    """Advance ``x`` in place by ``n`` classical RK4 steps of ``h`` [s], ``u`` and ``exo`` held.

    Returns 0 on success, 1 if the piston reached an end of the stroke, 2 if
    the state became non-finite; on an event ``x`` holds the state at the end
    of the step that crossed it.  With contact stops ([D25]) an end of the stroke is no event: the
    steps go on and 3 says that the piston was beyond an end after one of them.  The state lives in
    scalars and the loop has one exit, so numba's reference counting stays out of it.
    """
    c = plant_numbers(exo, p, load)
    valve = c.valve != 0.0
    s = (x[0], x[1], x[2], x[3], x[4], x[X_UV] if valve else 0.0, x[X_UVD] if valve else 0.0)
    x_min, x_max = p[PLANT.x_min], p[PLANT.x_max]
    content, cylinder = c.air != 0.0, LOAD_CHAMBER
    guess = (x[2], x[3], x[4])
    q = LOAD_STATES(x)  # the load's own states (a 0.0 that stays 0.0 for a load without)
    if content:  # integrate the chambers' oil contents M = V/(e + g) ([D23]), pressures back at the end
        V1, V2 = chamber_volumes(c.V01, c.V02, c.A1, c.A2, s[0])
        VL = c.V_L0 - c.A3 * s[0] if cylinder else 1.0
        ML = VL / mixture_volume(s[4], c.inv_beta_e, c.air_g0, c.inv_n, c.p_off) if cylinder else s[4]
        s = (
            s[0],
            s[1],
            V1 / mixture_volume(s[2], c.inv_beta_e, c.air_g0, c.inv_n, c.p_off),
            V2 / mixture_volume(s[3], c.inv_beta_e, c.air_g0, c.inv_n, c.p_off),
            ML,
            s[5],
            s[6],
        )
    # the bulk model and the valve's presence constants in each copy of the steps: the constant-β plant's stages
    # test nothing of the air's, and without the valve's dynamics they carry no arithmetic for its two states
    if content and valve:
        s, q, guess, event, touched = _rk4_steps(s, q, u, c, h, n, True, True, guess, x_min, x_max)
    elif content:
        s, q, guess, event, touched = _rk4_steps(s, q, u, c, h, n, True, False, guess, x_min, x_max)
    elif valve:
        s, q, guess, event, touched = _rk4_steps(s, q, u, c, h, n, False, True, guess, x_min, x_max)
    else:
        s, q, guess, event, touched = _rk4_steps(s, q, u, c, h, n, False, False, guess, x_min, x_max)
    if content:
        V1, V2 = chamber_volumes(c.V01, c.V02, c.A1, c.A2, s[0])
        VL = c.V_L0 - c.A3 * s[0] if cylinder else 1.0
        PL = mixture_pressure(VL / s[4], c.inv_beta_e, c.air_g0, c.inv_n, c.p_off, guess[2]) if cylinder else s[4]
        s = (
            s[0],
            s[1],
            mixture_pressure(V1 / s[2], c.inv_beta_e, c.air_g0, c.inv_n, c.p_off, guess[0]),
            mixture_pressure(V2 / s[3], c.inv_beta_e, c.air_g0, c.inv_n, c.p_off, guess[1]),
            PL,
            s[5],
            s[6],
        )
        if event == 0 and not (math.isfinite(s[2]) and math.isfinite(s[3]) and math.isfinite(s[4])):
            event = 2
    x[0], x[1], x[2], x[3], x[4] = s[:5]
    if valve:
        x[X_UV], x[X_UVD] = s[5], s[6]
    LOAD_STORE(x, q)
    return 3 if event == 0 and touched else event


@njit(cache=True, inline="always")
def period_advance(
    x: np.ndarray,
    u: float,
    exo: np.ndarray | tuple,
    dt: float,
    n: int,
    p: np.ndarray,
    load: np.ndarray,
    rig: np.ndarray,
) -> int:
    """One control period ``dt`` [s] of the plant after the controller output ``u`` [V], with the DAQ's delay.

    ``rig`` (:meth:`arfic.plant.rig.DAQ.state`) holds the delay d = n_d + f periods and the FIFO of the
    last n_d + 1 commands ([D25]).  Without delay: ``n`` RK4 steps of dt/n with ``u`` (:func:`rk4_advance`).
    Else the command of n_d + 1 periods ago drives the first f·dt and that of n_d periods ago (``u`` if
    n_d = 0) the rest, each part ``n`` RK4 steps, and ``u`` enters the FIFO.  Returns rk4_advance's event
    (a stroke end or divergence of the first part ends the period there).
    """
    nd, f = int(rig[RIG.n_delay]), rig[RIG.frac]
    if nd == 0 and f == 0.0:
        return rk4_advance(x, u, exo, dt / n, n, p, load)
    u_new = u if nd == 0 else rig[N_RIG + nd - 1]
    u_old = rig[N_RIG + nd]
    for j in range(nd):  # the FIFO moves up by one, from its end
        rig[N_RIG + nd - j] = rig[N_RIG + nd - j - 1]
    rig[N_RIG] = u
    ev = 0
    if f > 0.0:
        ev = rk4_advance(x, u_old, exo, f * dt / n, n, p, load)
        if ev == 1 or ev == 2:
            return ev
    ev2 = rk4_advance(x, u_new, exo, (1.0 - f) * dt / n, n, p, load)
    return ev2 if ev2 != 0 else ev


Mode = namedtuple("Mode", "rate what")
Mode.__doc__ = "A linear mode: its eigenvalue ``rate`` λ [1/s] (complex) and what it is, in words."


def fastest_mode(plant: PlantParams, load: LoadModel, stops: EndStops | None = None) -> Mode:
    """The fastest linear mode of the plant at its start position, at rest with the valve closed.

    Plain Python from the declared parameters (nothing is compiled), for the check of the RK4 step.
    Linearised, Eqs 1–2 are the mass on the oil columns, m s² + C s + K = 0, with the hydraulic
    stiffness K_h = β_e·(A1²/V1 + A2²/V2) at the start volumes V1 = V01, V2 = V02 (x_p = 0), plus
    the load's stiffness (``linear_terms``: the load chamber's β_e·A3²/V_L0, a contact spring k), and
    C = b + F_fc0·η (the friction's slope at rest) + the load's damping; and the leakage's decay of
    P1 − P2, β_e·C_t·(1/V1 + 1/V2).  β_e bounds the entrained-air modulus from above ([D21]), so the
    estimate errs fast where a chamber holds free air.  Left out: the valve orifices' slopes, which
    depend on the state and the command (zero for a closed valve, largest in the laminar band).
    Contact ``stops`` ([D25]) add their stiffness and damping to the load's (the mass on a stop).
    """
    k_load, c_L = load.linear_terms(plant)  # every registered kind has them (finite differences if not given)
    stop = stops is not None and stops.on
    k_L = k_load + stops.stiffness if stop else k_load
    if stop:
        c_L += stops.damping
    k_h = plant.beta_e * (plant.A1**2 / plant.V01 + plant.A2**2 / plant.V02)
    K, C, m = k_h + k_L, plant.b + plant.F_fc0 * plant.eta + c_L, plant.m
    w, zeta = math.sqrt(K / m), C / (2.0 * math.sqrt(m) * math.sqrt(K))  # rad/s, damping ratio (no overflow)
    if zeta < 1.0:
        names, terms = ["the oil columns"], [f"{k_h:.4g}"]
        if k_load:
            names, terms = names + ["the load"], terms + [f"{k_load:.4g}"]
        if stop:  # named by its field: the stiffness a user lowers (or raises substeps for)
            names, terms = names + ["the end stops"], terms + [f"end_stops.stiffness {stops.stiffness:.4g}"]
        on = (", ".join(names[:-1]) + " and " + names[-1] if len(names) > 1 else names[0]) + (
            f" (K = {' + '.join(terms)} N/m"
        )
        mode = Mode(
            w * complex(-zeta, math.sqrt(1.0 - zeta * zeta)), f"the oscillation of the mass on {on}, m = {m:.4g} kg)"
        )
    else:
        mode = Mode(
            complex(-w * zeta * (1.0 + math.sqrt(1.0 - 1.0 / (zeta * zeta)))),
            f"the damping decay of the mass (C = {C:.4g} N*s/m, K = {K:.4g} N/m, m = {m:.4g} kg)",
        )
    leak = plant.beta_e * plant.C_t * (1.0 / plant.V01 + 1.0 / plant.V02)
    if leak > abs(mode.rate):
        mode = Mode(complex(-leak), f"the leakage's decay of P1 - P2 (C_t = {plant.C_t:.4g} m^5/(N*s))")
    return mode


def valve_mode(valve: ServoValve) -> Mode | None:
    """The servo valve's faster mode (an eigenvalue of its second order, [D25]); None for an ideal valve."""
    if not valve.on:
        return None
    w, z = valve.omega, valve.damping
    what = f"the servo valve's spool (frequency {valve.frequency:.4g} Hz, damping {z:.3g})"
    if z < 1.0:
        return Mode(w * complex(-z, math.sqrt(1.0 - z * z)), what)
    return Mode(complex(-w * (z + math.sqrt(z * z - 1.0))), what)


PlantKernels = namedtuple("PlantKernels", "exogenous load_force rk4_advance rhs_into period_advance")
PlantKernels.__doc__ = "The compiled plant of one load kind (:func:`plant_kernels`)."


@functools.lru_cache(maxsize=None)
def plant_kernels(load_cls: type) -> PlantKernels:
    """The plant functions compiled for load model ``load_cls`` (cached on disk, see :mod:`arfic.core.cache`).

    Each is a copy of the template above with the kind's ``force_kernel``, ``input_kernel``,
    ``params_kernel``, ``chamber`` and its own states' functions (:func:`~arfic.plant.loads.load_bindings`):
    no branch on the kind at run time, none missing.
    """
    tag = f"{load_cls.__module__}.{load_cls.__qualname__}"
    own = load_bindings(load_cls)
    pn = variant(plant_numbers, tag, own)
    # derivatives and the RK4 steps compiled once each and inlined by LLVM (forceinline) where they are called
    # (four stages in each of rk4_advance's four copies of the steps), not copied by numba into each call site
    der = variant(derivatives, tag, own, inline="never", forceinline=True)
    steps = variant(_rk4_steps, tag, {**own, "derivatives": der}, inline="never", forceinline=True)
    parts = {**own, "plant_numbers": pn, "derivatives": der, "_rk4_steps": steps}
    # rk4_advance is compiled once per process and inlined by LLVM (forceinline), not copied by numba into
    # every loop: the loops of all controller kinds share it, and a loop compiled second loads it from the cache
    rk4 = variant(rk4_advance, tag, parts, inline="never", forceinline=True)
    return PlantKernels(
        exogenous=variant(exogenous, tag, own),
        load_force=variant(load_force, tag, own),
        rk4_advance=rk4,
        rhs_into=variant(_rhs_into, tag, parts, inline="never"),
        period_advance=variant(period_advance, tag, {"rk4_advance": rk4}, inline="never", forceinline=True),
    )


def rhs_into(x: np.ndarray, u: float, exo: np.ndarray, p: np.ndarray, load: np.ndarray, dx: np.ndarray) -> None:
    """Write ẋ (:func:`derivatives`) into ``dx`` for the state array ``x`` and packed ``load``."""
    plant_kernels(load_class(load[0])).rhs_into(x, u, exo, p, load, dx)


_ZERO = Schedule.constant(0.0, name="disturbance")


@dataclass(frozen=True)
class Actuator:
    """The plant: parameters, a load model, a lumped disturbance f(t) [N], the servo valve's spool
    dynamics and the end stops ([D25]; both off by default).

    ``Actuator(...).rhs(t, x, u)`` and :func:`rhs` evaluate Eqs 1–6 through the
    compiled :func:`rhs_into`; ``packed()`` gives the arrays for the fast path.
    """

    plant: PlantParams = field(default_factory=PlantParams)
    load: LoadModel = field(default_factory=ThrottlingCylinder)
    disturbance: Schedule = _ZERO
    valve: ServoValve = field(default_factory=ServoValve)
    end_stops: EndStops = field(default_factory=EndStops)

    def __post_init__(self) -> None:
        if self.load.chamber:  # only a load cylinder has a chamber that the stroke empties
            self.plant.check_load_chamber()

    @cached_property
    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(plant, load, disturbance)`` as float64 arrays for the kernels."""
        p = self.plant.pack()
        for name, value in rig_values(self.valve, self.end_stops).items():
            p[getattr(PLANT, name)] = value
        return p, self.load.pack(), self.disturbance.pack()

    def require_paper_states(self, what: str) -> None:
        """Refuse (ConfigError on ``valve.kind`` or ``load.kind``) spool dynamics or a load with states of its
        own where ``what`` has the paper plant's five states."""
        if self.valve.on:
            raise ConfigError("valve.kind", self.valve.kind, "", f"'ideal' for {what} (the paper plant's five states)")
        if self.load_states is not None:
            raise ConfigError(
                "load.kind", type(self.load).load_kind, "", f"a load without states of its own for {what}"
            )

    @property
    def load_states(self):
        """The load's own states (:func:`~arfic.plant.loads.load_states`), None for a load without."""
        return load_states(type(self.load))

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the entries of :meth:`initial_state`: the plant's, then the valve's if it has dynamics
        or the load has states (0 for an ideal valve), then the load's own (at :data:`~arfic.plant.loads.X_LQ`)."""
        lq = self.load_states
        return STATE_NAMES + (VALVE_STATE._fields if self.valve.on or lq else ()) + (lq._fields if lq else ())

    def initial_state(self) -> np.ndarray:
        """The plant's initial state; with spool dynamics, the spool centred and at rest (u_v = u̇_v = 0);
        then the load's own states at their declared initial values."""
        x = self.plant.initial_state()
        lq = self.load_states
        if not (self.valve.on or lq):
            return x
        own = [s.initial for s in lq.signals] if lq else []
        return np.concatenate((x, np.zeros(2), np.array(own, dtype=np.float64)))

    def rhs(self, t: float, x: np.ndarray, u: float) -> np.ndarray:
        return rhs(t, x, u, self)


_DEFAULT_ACTUATOR: list[Actuator] = []


def _actuator(params: "Actuator | Mapping | None") -> Actuator:
    """The plant of ``params``: an :class:`Actuator`, a mapping with key ``"actuator"`` or nothing."""
    if isinstance(params, Actuator):
        return params
    if isinstance(params, Mapping) and params.get("actuator") is not None:
        act = params["actuator"]
        if not isinstance(act, Actuator):
            raise TypeError(f"params['actuator'] must be an arfic.plant.Actuator, got {type(act).__name__}")
        return act
    if params is not None and not isinstance(params, Mapping):
        raise TypeError(f"params must be an Actuator, a dict or None, got {type(params).__name__}")
    if not _DEFAULT_ACTUATOR:
        _DEFAULT_ACTUATOR.append(Actuator())
    return _DEFAULT_ACTUATOR[0]


def rhs(t: float, x: np.ndarray, u: float | np.ndarray, params: "Actuator | Mapping | None" = None) -> np.ndarray:
    """Plain ``f(t, x, u, params)`` form of the dynamics, for ``solve_ivp`` or python-control.

    ``control.nlsys(arfic.plant.rhs, None, states=5, inputs=1)`` works as it
    stands: python-control passes its parameters as a dict, read here for the
    key ``"actuator"`` (the paper's plant when absent).  For named signals, the
    load input and the disturbance as inputs, see :func:`arfic.plant.nlsys`.

    Parameters
    ----------
    t : float
        Time, s.
    x : array_like, shape (5,) or (7,)
        ``[x_p, ẋ_p, P1, P2, P_L]`` in m, m/s, Pa, Pa, Pa, then ``u_v, u̇_v`` [V, V/s] for an actuator
        with spool dynamics (:attr:`Actuator.state_names`).
    u : float or array_like of one element
        Drive-valve voltage, V.
    params : Actuator or dict, optional
        Plant, load and disturbance, or a dict holding one under ``"actuator"``
        (python-control's parameters); the paper's defaults if omitted.

    Returns
    -------
    ndarray, shape (5,)
        dx/dt.
    """
    act = _actuator(params)
    p, load, dist = act.packed
    x = np.asarray(x, dtype=np.float64)
    if x.shape != (len(act.state_names),):
        raise ValueError(f"x must have {len(act.state_names)} entries {act.state_names}, got shape {x.shape}")
    exo = np.empty(N_EXO)
    plant_kernels(load_class(load[0])).exogenous(float(t), load, dist, exo)
    dx = np.zeros(len(x))  # an ideal valve's entries stay 0 before a load's own states
    rhs_into(x, float(np.asarray(u).reshape(-1)[0]), exo, p, load, dx)
    return dx
