"""Adaptive robust fuzzy impedance control (ARFIC, paper Secs. 3–5) and its fixed-impedance variant.

The impedance layer (:mod:`arfic.control.impedance`) turns the force deviation
into the regulated command ẋ_s, ẍ_s, x⃛_s; the ARC law of :mod:`arfic.control.arc`
tracks it.  Both run in one compiled step (:func:`_arfic_step`, kind ``K_ARFIC``).
In fuzzy mode m_c, b_c are re-evaluated whenever ẋ_d changes (F_Ln is constant);
the fuzzy system's inputs, outputs and scratch live in the state array, so the
step allocates nothing.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from arfic.control.arc import (
    N_ARC_PARAMS, N_ARC_STATE, ARCParams, arc_core, common_params, init_arc_state,
    load_rate_update, pack_arc,
)
from arfic.control.base import CompiledController, D_BC, D_MC, K_ARFIC, M_FL, M_T, P_DT, R_A, R_J, R_V
from arfic.control.impedance import (
    IMP_FUZZY, ImpedanceParams, force_deviation, impedance_advance, impedance_outputs,
)
from arfic.errors import ConfigError
from arfic.fuzzy.engine import MamdaniSystem
from arfic.fuzzy.kernel import H_NIN, H_NOUT, H_WORK, eval_packed_work
from arfic.fuzzy.scaling import denormalise, normalise
from arfic.plant.params import PlantParams

# Impedance parameters after the ARC block (order of ImpedanceParams.values()).
(I_MODE, I_FLN, I_MC, I_BC, I_BAND, I_TEN, I_VMIN, I_VMAX, I_FMIN, I_FMAX,
 I_MCMIN, I_MCMAX, I_BCMIN, I_BCMAX) = range(N_ARC_PARAMS, N_ARC_PARAMS + 14)
N_ARFIC_PARAMS = N_ARC_PARAMS + 14

# State after the ARC block: w = ė_x [m/s], the cached fuzzy evaluation, fuzzy I/O and scratch.
S_W = N_ARC_STATE
S_FZ_VALID, S_FZ_VD, S_MC, S_BC = N_ARC_STATE + 1, N_ARC_STATE + 2, N_ARC_STATE + 3, N_ARC_STATE + 4
S_FZ_IN, S_FZ_OUT = N_ARC_STATE + 5, N_ARC_STATE + 7
S_FZ_WORK = N_ARC_STATE + 9


@njit(cache=True)
def _fuzzy_gains(params, state, fuzzy, xd):
    """The fuzzy system at (V_c(ẋ_d), F_c(F_Ln)) (Eq 10): (m_c [kg], b_c [N·s/m]); I/O and scratch in ``state``."""
    state[S_FZ_IN] = normalise(xd, params[I_VMIN], params[I_VMAX])
    state[S_FZ_IN + 1] = normalise(params[I_FLN], params[I_FMIN], params[I_FMAX])
    eval_packed_work(fuzzy, state[S_FZ_IN:S_FZ_IN + 2], state[S_FZ_OUT:S_FZ_OUT + 2], state[S_FZ_WORK:])
    return (denormalise(state[S_FZ_OUT], params[I_MCMIN], params[I_MCMAX]),
            denormalise(state[S_FZ_OUT + 1], params[I_BCMIN], params[I_BCMAX]))


@njit(cache=True, inline="always")
def _impedance_gains(params, state, fuzzy, xd):
    """(m_c [kg], b_c [N·s/m]): fixed, or the fuzzy system's, re-evaluated only when ẋ_d changes.

    The cache update is written after the branch (so numba's reference counting
    stays out of this per-period path, see :func:`arfic.plant.dynamics.derivatives`).
    """
    fuzzy_mode = params[I_MODE] == IMP_FUZZY
    m_c, b_c = params[I_MC], params[I_BC]
    valid, vd = state[S_FZ_VALID], state[S_FZ_VD]
    if fuzzy_mode:
        m_c, b_c = state[S_MC], state[S_BC]
        if valid == 0.0 or xd != vd:
            m_c, b_c = _fuzzy_gains(params, state, fuzzy, xd)
            valid, vd = 1.0, xd
        state[S_MC], state[S_BC], state[S_FZ_VD], state[S_FZ_VALID] = m_c, b_c, vd, valid
    return m_c, b_c


@njit(cache=True, inline="always")
def _arfic_step(params, state, fuzzy, meas, ref, diag):
    """Impedance layer (Eq 9, NOTES #13–#15) feeding the ARC law."""
    fl_dot = load_rate_update(params, state, meas[M_FL])
    xd, xd1, xd2 = ref[R_V], ref[R_A], ref[R_J]
    m_c, b_c = _impedance_gains(params, state, fuzzy, xd)
    if meas[M_T] >= params[I_TEN]:
        e_f, e_f_dot = force_deviation(meas[M_FL], fl_dot, params[I_FLN], params[I_BAND])
        w = state[S_W]
        xs, xs1, xs2 = impedance_outputs(w, e_f, e_f_dot, m_c, b_c, xd, xd1, xd2)
        state[S_W] = impedance_advance(w, e_f, m_c, b_c, params[P_DT])
    else:
        xs, xs1, xs2 = xd, xd1, xd2
    diag[D_MC], diag[D_BC] = m_c, b_c
    return arc_core(params, state, meas, xs, xs1, xs2, fl_dot, diag)


class ARFIC(CompiledController):
    """Adaptive robust fuzzy impedance control: fuzzy-tuned impedance layer + ARC.

    Parameters
    ----------
    model : PlantParams
        Nominal model (the controller's knowledge of the plant, SI).
    params : ARCParams
        Gains of the ARC velocity loop (Tables 4–5).
    impedance : ImpedanceParams
        Impedance layer: F_Ln [N], deadzone band, t_enable [s], Table 6 scaling,
        and ``mode`` ("fuzzy" here by default).
    fuzzy_system : object with ``pack()``, optional
        The Mamdani system (2 inputs V_c, F_c; 2 outputs M, B on [0, 1]);
        default :func:`arfic.fuzzy.paper_impedance_system`.
    dt : float
        Control period, s.
    u_max : float
        Valve-voltage limit, V.
    u_safe : float
        Output after a fault, V.
    """

    kind = K_ARFIC

    def __init__(self, *, model: PlantParams = PlantParams(), params: ARCParams = ARCParams(),
                 impedance: ImpedanceParams = ImpedanceParams(), fuzzy_system: MamdaniSystem | None = None,
                 dt: float = 1e-3, u_max: float = 10.0, u_safe: float = 0.0) -> None:
        if fuzzy_system is None:
            from arfic.fuzzy import paper_impedance_system

            fuzzy_system = paper_impedance_system()
        packed = np.ascontiguousarray(fuzzy_system.pack(), dtype=np.float64)
        if int(packed[H_NIN]) != 2 or int(packed[H_NOUT]) != 2:
            raise ConfigError("fuzzy_system", fuzzy_system, "",
                              "a Mamdani system with 2 inputs (V_c, F_c) and 2 outputs (M, B)")
        self.model, self.arc_params, self.impedance = model, params, impedance
        p = common_params(N_ARFIC_PARAMS, dt, u_max, u_safe)
        pack_arc(p, model, params)
        p[N_ARC_PARAMS:N_ARFIC_PARAMS] = impedance.values()
        s = np.zeros(S_FZ_WORK + int(packed[H_WORK]))
        init_arc_state(s, params.initial_theta(model))
        super().__init__(p, s, packed)


class FixedImpedanceARC(ARFIC):
    """ARFIC with constant m_c, b_c (``impedance.m_c``, ``impedance.b_c``): isolates what fuzzy tuning adds.

    Same parameters as :class:`ARFIC`; ``impedance.mode`` is forced to "fixed".
    """

    def __init__(self, *, model: PlantParams = PlantParams(), params: ARCParams = ARCParams(),
                 impedance: ImpedanceParams = ImpedanceParams(mode="fixed"), fuzzy_system: MamdaniSystem | None = None,
                 dt: float = 1e-3, u_max: float = 10.0, u_safe: float = 0.0) -> None:
        super().__init__(model=model, params=params, impedance=dataclasses.replace(impedance, mode="fixed"),
                         fuzzy_system=fuzzy_system, dt=dt, u_max=u_max, u_safe=u_safe)
