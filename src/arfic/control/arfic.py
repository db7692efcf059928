"""Adaptive robust fuzzy impedance control (ARFIC, paper Secs. 3–5) and its fixed-impedance variant.

The impedance layer (:mod:`arfic.control.impedance`) turns the force deviation
into the regulated command ẋ_s, ẍ_s, x⃛_s; the ARC law of :mod:`arfic.control.arc`
tracks it.  Both run in one compiled step (:func:`_arfic_step`).
In fuzzy mode m_c, b_c are re-evaluated whenever ẋ_d changes (F_Ln is constant);
the fuzzy system's inputs, outputs and scratch live in the state array, so the
step allocates nothing.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from arfic.core.cache import njit

from arfic.control.arc import (
    ARC_P,
    ARC_S,
    ARCParams,
    arc_core,
    arc_values,
    init_arc_state,
    observe,
    remember_output,
)
from arfic.control.base import DIAG, MEAS, REF, CompiledController, register_controller
from arfic.control.impedance import (
    IMP_FUZZY,
    IMPEDANCE_SLOTS,
    ImpedanceParams,
    force_deviation,
    impedance_advance,
    impedance_outputs,
    limit_command,
)
from arfic.core.declare import slots
from arfic.core.errors import ConfigError
from arfic.fuzzy.engine import MamdaniSystem
from arfic.fuzzy.kernel import H_NIN, H_NOUT, H_WORK, eval_packed_work
from arfic.fuzzy.scaling import denormalise, normalise
from arfic.control.plausibility import Plausibility
from arfic.plant.params import PlantParams

#: Parameter slots of ARFIC: ARC's, then the impedance layer's.
ARFIC_P = slots("ARFIC_P", __name__, ARC_P, IMPEDANCE_SLOTS)
#: State slots of ARFIC: ARC's, then w = ė_x [m/s], the cached fuzzy evaluation (valid flag, the ẋ_d
#: it was made for, m_c, b_c) and the fuzzy system's inputs and outputs; its scratch follows.
ARFIC_S = slots("ARFIC_S", __name__, ARC_S, "w fz_valid fz_vd m_c b_c fz_in_0 fz_in_1 fz_out_0 fz_out_1")
S_FZ_WORK = len(ARFIC_S)
_FZ_IN, _FZ_OUT = ARFIC_S.fz_in_0, ARFIC_S.fz_out_0


@njit(cache=True, forceinline=False)  # out of line (rarely run); numba would take the inlined caller's flag
def _fuzzy_gains(params, state, fuzzy, xd):
    """The fuzzy system at (V_c(ẋ_d), F_c(F_Ln)) (Eq 10): (m_c [kg], b_c [N·s/m]); I/O and scratch in ``state``."""
    state[_FZ_IN] = normalise(xd, params[ARFIC_P.v_min], params[ARFIC_P.v_max])
    state[_FZ_IN + 1] = normalise(params[ARFIC_P.F_Ln], params[ARFIC_P.f_min], params[ARFIC_P.f_max])
    eval_packed_work(fuzzy, state[_FZ_IN : _FZ_IN + 2], state[_FZ_OUT : _FZ_OUT + 2], state[S_FZ_WORK:])
    return (
        denormalise(state[_FZ_OUT], params[ARFIC_P.m_min], params[ARFIC_P.m_max]),
        denormalise(state[_FZ_OUT + 1], params[ARFIC_P.b_min], params[ARFIC_P.b_max]),
    )


@njit(cache=True, inline="always")
def _impedance_gains(params, state, fuzzy, xd):
    """(m_c [kg], b_c [N·s/m]): fixed, or the fuzzy system's, re-evaluated only when ẋ_d changes.

    The cache update is written after the branch (so numba's reference counting
    stays out of this per-period path, see :func:`arfic.plant.dynamics.derivatives`).
    """
    fuzzy_mode = params[ARFIC_P.mode] == IMP_FUZZY
    m_c, b_c = params[ARFIC_P.m_c], params[ARFIC_P.b_c]
    valid, vd = state[ARFIC_S.fz_valid], state[ARFIC_S.fz_vd]
    if fuzzy_mode:
        m_c, b_c = state[ARFIC_S.m_c], state[ARFIC_S.b_c]
        if valid == 0.0 or xd != vd:
            m_c, b_c = _fuzzy_gains(params, state, fuzzy, xd)
            valid, vd = 1.0, xd
        state[ARFIC_S.m_c], state[ARFIC_S.b_c], state[ARFIC_S.fz_vd], state[ARFIC_S.fz_valid] = m_c, b_c, vd, valid
    return m_c, b_c


@njit(cache=True, forceinline=True)
def _arfic_step(params, state, fuzzy, meas, ref, diag):
    """Impedance layer (Eq 9, [D13]–[D15]) feeding the ARC law."""
    obs, fl_dot, f_meas, f_meas_dot = observe(params, state, meas)
    xd, xd1, xd2 = ref[REF.xd_dot], ref[REF.xd_ddot], ref[REF.xd_dddot]
    m_c, b_c = _impedance_gains(params, state, fuzzy, xd)
    if meas[MEAS.t] >= params[ARFIC_P.t_enable]:
        T, v_lim, a_lim = params[ARFIC_P.dt], params[ARFIC_P.v_lim], params[ARFIC_P.a_lim]
        e_f, e_f_dot = force_deviation(f_meas, f_meas_dot, params[ARFIC_P.F_Ln], params[ARFIC_P.band])
        if params[ARFIC_P.excess_only] != 0.0 and e_f < 0.0:  # one-sided band: a deficit is ignored
            e_f, e_f_dot = 0.0, 0.0
        w = state[ARFIC_S.w]
        xs, xs1, xs2 = impedance_outputs(w, e_f, e_f_dot, m_c, b_c, xd, xd1, xd2)
        xs, xs1, xs2, w_next = limit_command(
            xs, xs1, xs2, w, impedance_advance(w, e_f, m_c, b_c, T), xd, xd1, v_lim, a_lim, T
        )
        state[ARFIC_S.w] = w_next
    else:
        xs, xs1, xs2 = xd, xd1, xd2
    diag[DIAG.m_c], diag[DIAG.b_c] = m_c, b_c
    u = arc_core(params, state, obs, xs, xs1, xs2, fl_dot, diag)
    remember_output(params, state, u)
    return u


@register_controller("arfic")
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

    kernel, layout = _arfic_step, ARFIC_P

    def __init__(
        self,
        *,
        model: PlantParams = PlantParams(),
        params: ARCParams = ARCParams(),
        impedance: ImpedanceParams = ImpedanceParams(),
        fuzzy_system: MamdaniSystem | None = None,
        dt: float = 1e-3,
        u_max: float = 10.0,
        u_safe: float = 0.0,
        plausibility: Plausibility = Plausibility(),
    ) -> None:
        if fuzzy_system is None:
            from arfic.fuzzy.paper import default_system

            fuzzy_system = default_system()
        packed = np.ascontiguousarray(fuzzy_system.pack(), dtype=np.float64)
        if int(packed[H_NIN]) != 2 or int(packed[H_NOUT]) != 2:
            raise ConfigError(
                "fuzzy_system", fuzzy_system, "", "a Mamdani system with 2 inputs (V_c, F_c) and 2 outputs (M, B)"
            )
        self.arc_params, self.impedance = params, impedance
        s = np.zeros(S_FZ_WORK + int(packed[H_WORK]))
        init_arc_state(s, params.initial_theta(model))
        super().__init__(
            lambda: {**arc_values(model, params, dt), **impedance.values()},
            s,
            packed,
            model=model,
            dt=dt,
            u_max=u_max,
            u_safe=u_safe,
            plausibility=plausibility,
        )


@register_controller("fixed_impedance")
class FixedImpedanceARC(ARFIC):
    """ARFIC with constant m_c, b_c (``impedance.m_c``, ``impedance.b_c``): isolates what fuzzy tuning adds.

    Same parameters as :class:`ARFIC`; ``impedance.mode`` is forced to "fixed".
    """

    def __init__(
        self,
        *,
        model: PlantParams = PlantParams(),
        params: ARCParams = ARCParams(),
        impedance: ImpedanceParams = ImpedanceParams(mode="fixed"),
        fuzzy_system: MamdaniSystem | None = None,
        dt: float = 1e-3,
        u_max: float = 10.0,
        u_safe: float = 0.0,
        plausibility: Plausibility = Plausibility(),
    ) -> None:
        super().__init__(
            model=model,
            params=params,
            impedance=dataclasses.replace(impedance, mode="fixed"),
            fuzzy_system=fuzzy_system,
            dt=dt,
            u_max=u_max,
            u_safe=u_safe,
            plausibility=plausibility,
        )
