"""The sampled closed loop of a scenario as a map, its steady points and its linearisation.

One control period of a scenario's closed loop (sensors → controller → plant
over T with the valve held, exactly the simulator's compiled functions) is a
map ``z_{k+1} = Φ(z_k)`` of the *reduced* state ``z``:

* plant ``v, P1, P2`` (and ``P_L`` for the load cylinder); the position x_p is
  held as a parameter (it drifts along steady motion and enters only the
  chamber volumes), so each operating point is a fixed point of Φ;
* sensors (realistic profile) ``d = x_p − x_prev`` (the last position
  increment) and the two states of the velocity estimator's biquad, with
  noise and quantisation switched off;
* controller: the dynamic entries of its state (ARC: ∫z1 and the paper's
  Ḟ_L filter, or the robust law's observers and the position of its last ∫z1 step; ARFIC adds the impedance state
  w; PI its integral); the estimates θ̂ are frozen (slow adaptation, the
  linearised controller);
* the rig ([D25]): the servo valve's spool ``u_v, u̇_v`` (second order) and the commands the DAQ's
  delay holds (``u_held_1`` the command of one period ago, …), the period integrated by the
  simulator's own :func:`~arfic.plant.dynamics.period_advance`.

:func:`steady_point` finds the fixed point at a velocity command and a load
input by Newton's method (scipy ``root``), :func:`jacobian` differentiates Φ
there by central differences and :func:`discrete_stability` gives the spectral
radius of that Jacobian, whose modes are the closed loop at the control rate.
:func:`noise_response` propagates the sensor profile's noise through the same
linearisation (a discrete Lyapunov equation): the stationary spread of the
velocity and of the valve voltage, and the mean drift the noise gives the
estimates θ̂ (which the map holds frozen).
:func:`closed_loop_ss` gives the same loop as a python-control discrete
``StateSpace`` (poles = eigenvalues of the Jacobian; Bode from the velocity
command).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
from dataclasses import dataclass, replace

import numpy as np

from arfic.core.cache import njit, variant
from arfic.control.arc import ARC_P, ARC_S
from arfic.control.arfic import ARFIC_S
from arfic.control.pi import PI_S
from arfic.core.layout import CTRL_P, N_DIAG, N_MEAS
from arfic.core.errors import ConfigError
from arfic.plant.iosys import operating_point
from arfic.plant.dynamics import X_UV, X_UVD, plant_kernels
from arfic.plant.loads import LOAD_CYLINDER, LOAD_FORCE, PrescribedForce, ThrottlingCylinder
from arfic.plant.rig import N_RIG, ServoValve
from arfic.plant.sensors import N_NOISE, N_SENSOR_STATE, SENSOR_P, SENSOR_S
from arfic.control.shell import controller_step, kernel_tag, step_for
from arfic.plant.dynamics import rk4_advance
from arfic.simulation.simulate import load_parts
from arfic.core.schedule import Schedule

#: Controller state entries that are dynamics (the rest are estimates, flags and caches): (index, name, size).
_ARC_DYN = ((ARC_S.integ, "int_z1", 1e-4), (ARC_S.FL_prev, "F_L_prev", 1e4), (ARC_S.FL_dot, "F_L_dot", 1e3))
#: The robust ARC law's observers; ``obs_dx`` is x_p minus the observer's previous position.
_ARC_OBS = (
    (ARC_S.obs_P1, "obs_P1", 1e6),
    (ARC_S.obs_P2, "obs_P2", 1e6),
    (ARC_S.obs_F, "obs_F", 1e4),
    (ARC_S.obs_Fd, "obs_Fd", 1e3),
    (ARC_S.obs_Fdd, "obs_Fdd", 1e4),
    (ARC_S.obs_x_prev, "obs_dx", 1e-5),
    (ARC_S.obs_u_prev, "obs_u_prev", 1.0),
)
#: The robust law's motion observer (when ``observer_motion`` > 0); ``obs_Mdx`` is x_p minus its position.
_ARC_MOTION = (
    (ARC_S.obs_Mx, "obs_Mdx", 1e-5),
    (ARC_S.obs_Mv, "obs_Mv", 1e-2),
    (ARC_S.obs_MF, "obs_MF", 1e4),
    (ARC_S.obs_MFd, "obs_MFd", 1e3),
)
#: ∫z1 from the position (``integral_position``): ``int_dx`` is x_p minus the position of its last step,
#: ``int_xs`` the ẋ_s of that step.
_ARC_INT = ((ARC_S.int_x_prev, "int_dx", 1e-5), (ARC_S.int_xs_prev, "int_xs", 1e-2))
#: The velocity gate (``velocity_gate`` > 0): the law's last velocity and model acceleration.
_ARC_GATE = ((ARC_S.gate_v, "gate_v", 1e-2), (ARC_S.gate_a, "gate_a", 1.0))
_DX = ("obs_dx", "obs_Mdx", "int_dx")
_IMP = _ARC_DYN + ((ARFIC_S.w, "w", 1e-3),)
DYNAMIC_STATE = {
    "arc": _ARC_DYN,
    "drc": _ARC_DYN,
    "arfic": _IMP,
    "fixed_impedance": _IMP,
    "pi": ((PI_S.integ, "pi_int", 1.0),),
}


@dataclass
class PeriodMap:
    """One control period of a resolved scenario's closed loop at a constant command and load.

    Parameters
    ----------
    scenario : Scenario
        A resolved scenario (``Scenario.resolve()``); its true plant, sensors,
        controller, control period and substeps are used.
    v_ref : float
        Constant velocity command ẋ_d, m/s.
    load_input : float
        Constant load input: u_L [V] (cylinder) or the prescribed force [N];
        ignored for a spring–damper.
    x_p : float
        Position at which the plant is held, m.
    controller : CompiledController, optional
        Instead of the scenario's controller (e.g. other gains).
    """

    scenario: object
    v_ref: float
    load_input: float
    x_p: float = 0.0
    controller: object = None

    def __post_init__(self) -> None:
        sc = self.scenario
        ctrl = sc.make_controller() if self.controller is None else self.controller
        self.kind = str(ctrl.kind)
        if self.kind not in DYNAMIC_STATE:
            raise ConfigError(
                "controller.kind",
                sc.controller_kind,
                "",
                "a feedback controller (arc, drc, arfic, fixed_impedance, pi) for a closed-loop check",
            )
        self.ctrl = ctrl
        self.params, self.fuzzy = ctrl.params, ctrl.fuzzy
        self.state0 = ctrl.initial_state
        self.dyn = DYNAMIC_STATE[self.kind]
        if self.kind != "pi":
            self.state0[ARC_S.FL_seeded] = 1.0
            if self.params[ARC_P.robust] != 0.0:  # the observers replace the paper's Ḟ_L filter
                self.state0[ARC_S.obs_seeded] = 1.0
                if self.params[ARC_P.obs_F_wT] != 0.0:  # the force filter, else the raw force and the [D6] filter
                    self.dyn = tuple(d for d in self.dyn if d[1] not in ("F_L_prev", "F_L_dot")) + _ARC_OBS
                else:
                    self.dyn += tuple(d for d in _ARC_OBS if d[1] not in ("obs_F", "obs_Fd", "obs_Fdd"))
                if self.params[ARC_P.obs_M_on] != 0.0:
                    self.dyn += _ARC_MOTION
                if self.params[ARC_P.int_pos] != 0.0:
                    self.state0[ARC_S.int_seeded] = 1.0
                    self.dyn += _ARC_INT
                if self.params[ARC_P.v_gate] != 0.0:
                    self.dyn += _ARC_GATE
        load = sc.load
        if isinstance(load, ThrottlingCylinder):
            load = ThrottlingCylinder(Schedule.constant(self.load_input, name="load.u_L"))
        elif isinstance(load, PrescribedForce):
            load = PrescribedForce(Schedule.constant(self.load_input, name="load.force"))
        self.actuator = sc.actuator(load=load)
        if self.actuator.load_states is not None:  # its state vector has the plant's and the valve's only
            raise ConfigError("load.kind", type(load).load_kind, "", "a load without states of its own for the check")
        self.p, self.load, _ = self.actuator.packed
        _, self._sense, _ = load_parts(type(load))
        self._advance = plant_kernels(type(load)).period_advance
        self.valve = self.actuator.valve.on
        self.rig0 = sc.daq.state()
        # the FIFO entries the delay reads: n_d + 1 with a fraction, n_d without (the last is written only)
        self.n_held = sc.daq.whole + (1 if sc.daq.fraction > 0.0 else 0)
        self.cylinder = bool(type(load).chamber)
        self.exo = np.array([self.load_input if int(self.load[0]) in (LOAD_CYLINDER, LOAD_FORCE) else 0.0, 0.0])
        sp = sc.sensors.pack(sc.dt).copy()
        sp[SENSOR_P.q] = sp[SENSOR_P.sigma_x] = sp[SENSOR_P.sigma_p] = 0.0  # no quantisation, no noise
        self.sp = sp
        self.realistic = sp[SENSOR_P.realistic] != 0.0
        self.dt, self.n_sub = sc.dt, int(sc.substeps)
        self.t = float(sc.duration)  # any time after the impedance layer is enabled
        self.ref = np.array([self.v_ref, 0.0, 0.0])
        names = ["v", "P1", "P2"] + (["P_L"] if self.cylinder else []) + (["u_v", "u_v_dot"] if self.valve else [])
        scale = [1e-2, 1e6, 1e6] + ([1e6] if self.cylinder else []) + ([1.0, 1e3] if self.valve else [])
        if self.realistic:
            names += ["dx_p", "vf_s1", "vf_s2"]
            scale += [1e-2 * sc.dt, 1e-2, 1e-2]
        names += [nm for _, nm, _ in self.dyn]
        scale += [size for _, _, size in self.dyn]
        names += [f"u_held_{i + 1}" for i in range(self.n_held)]
        scale += [1.0] * self.n_held
        self.names, self.scale = tuple(names), np.array(scale)
        self._noise = np.zeros(N_NOISE)

    @property
    def n(self) -> int:
        return len(self.names)

    def _unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Plant state, sensor state, controller state and DAQ state of the reduced state ``z``."""
        nx = 4 if self.cylinder else 3
        x = np.array([self.x_p, z[0], z[1], z[2], z[3] if self.cylinder else self.actuator.plant.P_t])
        if self.valve:
            x = np.concatenate((x, z[nx : nx + 2]))
            nx += 2
        sstate = np.zeros(N_SENSOR_STATE)
        i = nx
        if self.realistic:
            sstate[SENSOR_S.x_prev], sstate[SENSOR_S.s1], sstate[SENSOR_S.s2] = self.x_p - z[i], z[i + 1], z[i + 2]
            sstate[SENSOR_S.seeded] = 1.0
            i += 3
        cstate = self.state0.copy()
        for j, (s, nm, _) in enumerate(self.dyn):
            cstate[s] = self.x_p - z[i + j] if nm in _DX else z[i + j]
        rig = self.rig0.copy()
        rig[N_RIG : N_RIG + self.n_held] = z[len(z) - self.n_held :]
        return x, sstate, cstate, rig

    def measure(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(measurement, controller state)`` the controller sees at ``z`` (before its step)."""
        x, sstate, cstate, _ = self._unpack(z)
        meas = np.zeros(N_MEAS)
        self._sense(self.t, x, self.p, self.load, self.exo, self.sp, self._noise, sstate, meas)
        return meas, cstate

    def step(self, z: np.ndarray) -> tuple[np.ndarray, float]:
        """``(Φ(z), u)``: the reduced state after one period and the valve voltage applied [V]."""
        x, sstate, cstate, rig = self._unpack(z)
        meas = np.zeros(N_MEAS)
        self._sense(self.t, x, self.p, self.load, self.exo, self.sp, self._noise, sstate, meas)
        self.ctrl.set_state(cstate)
        u = self.ctrl.step(meas, self.ref)  # the controller's compiled step in its safety shell
        cstate = self.ctrl.get_state()
        self._advance(x, u, self.exo, self.dt, self.n_sub, self.p, self.load, rig)
        return self._pack(x, sstate, cstate, rig), u

    def _pack(self, x: np.ndarray, sstate: np.ndarray, cstate: np.ndarray, rig: np.ndarray | None = None) -> np.ndarray:
        """The reduced state of plant, sensor, controller and DAQ states after a period (:meth:`step`)."""
        out = [x[1], x[2], x[3]] + ([x[4]] if self.cylinder else []) + ([x[X_UV], x[X_UVD]] if self.valve else [])
        if self.realistic:
            out += [x[0] - self.x_p, sstate[SENSOR_S.s1], sstate[SENSOR_S.s2]]
        out += [x[0] - cstate[s] if nm in _DX else cstate[s] for s, nm, _ in self.dyn]
        if self.n_held:
            out += list(rig[N_RIG : N_RIG + self.n_held])
        return np.array(out)

    def _parts(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Plant, sensor and controller states of ``z`` (:meth:`_unpack` without the DAQ's)."""
        return self._unpack(z)[:3]

    def step_many(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(Φ, u)`` of every row of ``Z``: :meth:`step` row by row, in one compiled call.

        :meth:`_unpack` and :meth:`_pack` are affine maps with coefficients ±1; their entries are
        read once by probing them with unit vectors, checked to reproduce both exactly on a test
        state, and the compiled loop (:func:`_period_rows`, with the simulator's sensors, controller
        step and RK4) applies them; the same numbers as :meth:`step`, bit for bit
        (``tests/analysis``).  Where the probe does not reproduce them, :meth:`step` row by row.
        """
        Z = np.ascontiguousarray(Z, dtype=np.float64).reshape(-1, self.n)
        rows = self._rows()
        if rows is None:
            rows = [self.step(z) for z in Z]
            return np.array([r[0] for r in rows]).reshape(len(Z), -1), np.array([r[1] for r in rows])
        kernel, n_out, bound, none = rows
        out, U = np.empty((Z.shape[0], n_out)), np.empty(Z.shape[0])
        plant = (self.t, self.p, self.load, (float(self.exo[0]), float(self.exo[1])), self.sp, self._noise)
        kernel(Z, out, U, *bound, *plant, self.params, self.fuzzy, self.ref, self.dt / self.n_sub, self.n_sub, *none)
        return out, U

    def step_noisy(self, Z: np.ndarray, W: np.ndarray, sp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Φ, u, controller state)`` of every row of ``Z``, row r with the sensor noise draws ``W[r]`` and
        the sensor parameters ``sp``: :meth:`step` with ``sp`` and ``W[r]`` in place of its own, in one
        compiled call (row by row where :meth:`step_many` has none)."""
        Z = np.ascontiguousarray(Z, dtype=np.float64).reshape(-1, self.n)
        W = np.ascontiguousarray(W, dtype=np.float64).reshape(Z.shape[0], N_NOISE)
        rows = self._rows()
        if rows is None:
            sp0, self.sp = self.sp, sp
            got = []
            try:
                for z, w in zip(Z, W):
                    self._noise[:] = w
                    got.append((*self.step(z), self.ctrl.get_state()))
            finally:
                self.sp = sp0
                self._noise[:] = 0.0
            return tuple(np.array([r[k] for r in got]) for k in range(3))  # type: ignore[return-value]
        kernel, n_out, bound, _ = rows
        out, U, C = np.empty((Z.shape[0], n_out)), np.empty(Z.shape[0]), np.empty((Z.shape[0], len(bound[2])))
        plant = (self.t, self.p, self.load, (float(self.exo[0]), float(self.exo[1])), sp, np.zeros(N_NOISE))
        kernel(Z, out, U, *bound, *plant, self.params, self.fuzzy, self.ref, self.dt / self.n_sub, self.n_sub, W, C)
        return out, U, C

    def iterate(self, z: np.ndarray, periods: int) -> np.ndarray:
        """The reduced state after ``periods`` periods of the closed loop from ``z`` (:meth:`step_many` fed
        back, in one compiled call), or after the first period that leaves a non-finite entry; NaN from a
        period outside the plant's domain (a chamber below vacuum)."""
        rows = self._rows()
        y = np.array(z, dtype=np.float64).reshape(1, self.n)
        try:
            if rows is None:
                for _ in range(periods):
                    y = self.step_many(y)[0]
                    if not np.all(np.isfinite(y)):
                        break
                return y[0]
            kernel, n_out, bound, none = rows
            out, U = np.empty((1, n_out)), np.empty(1)
            plant = (self.t, self.p, self.load, (float(self.exo[0]), float(self.exo[1])), self.sp, self._noise)
            _steps_kernel(type(self.ctrl).kernel, type(self.actuator.load))(
                y,
                periods,
                out,
                U,
                *bound,
                *plant,
                self.params,
                self.fuzzy,
                self.ref,
                self.dt / self.n_sub,
                self.n_sub,
                *none,
            )
        except ZeroDivisionError:
            return np.full(self.n, np.nan)
        return y[0]

    def _rows(self):
        """``(kernel, outputs, first arguments)`` of :meth:`step_many`'s compiled call (the affine maps and
        the bases for the ``state0`` of now: a caller may hold other estimates there, drift_path), or None."""
        maps = None if self.valve or self.n_held else self._maps()  # the compiled rows: no rig dynamics
        if maps is None:
            return None
        key = self.state0.tobytes()
        if self.__dict__.get("_rows_key") != key:
            zmap, zcoef, omap, ocoef = maps
            x0, s0, c0 = (np.ascontiguousarray(a, dtype=np.float64) for a in self._parts(np.zeros(self.n)))
            ooff = self._pack(np.zeros_like(x0), np.zeros_like(s0), np.zeros_like(c0))
            kernel = _period_kernel(type(self.ctrl).kernel, type(self.actuator.load))
            bound = (x0, s0, c0, zmap, zcoef, ooff, omap, ocoef)
            none = (np.empty((0, N_NOISE)), np.empty((0, len(c0))))  # no noise rows, no state rows
            self.__dict__.update(_rows_key=key, _rows_bound=(kernel, len(ooff), bound, none))
        return self.__dict__["_rows_bound"]

    def _maps(self):
        """The affine entries of :meth:`_unpack` and :meth:`_pack` (see :meth:`step_many`), or None."""
        if "_maps_cache" in self.__dict__:
            return self.__dict__["_maps_cache"]
        x0, s0, c0 = self._parts(np.zeros(self.n))
        key = (type(self.ctrl), self.names, len(x0), len(s0), len(c0))  # the layout of z and of the states
        got = _MAPS.get(key)
        if got is None or not _reproduces(self, got):
            try:
                got = _probe(self)
            except (ValueError, IndexError):  # not affine with ±1 entries
                got = None
            if got is not None:
                _MAPS[key] = got
        self.__dict__["_maps_cache"] = got
        return got

    def guess(self) -> np.ndarray:
        """A start for :func:`steady_point`: the plant's steady motion at v_ref, the filters settled."""
        sc = self.scenario
        # the plant's steady motion is the ideal valve's: at rest the spool holds u_v = u
        x, u0 = _steady_motion(self.v_ref, self.load_input, replace(self.actuator, valve=ServoValve()), self.x_p)
        z = [x[1], x[2], x[3]] + ([x[4]] if self.cylinder else []) + ([u0, 0.0] if self.valve else [])
        if self.realistic:
            b1, b2, a1, a2 = (self.sp[SENSOR_P.b1], self.sp[SENSOR_P.b2], self.sp[SENSOR_P.a1], self.sp[SENSOR_P.a2])
            v = x[1]
            z += [v * sc.dt, (b1 - a1 + b2 - a2) * v, (b2 - a2) * v]
        FL = self._sense(
            self.t, x, self.p, self.load, self.exo, self.sp, self._noise, np.zeros(N_SENSOR_STATE), np.zeros(N_MEAS)
        )
        start = {
            "int_z1": 0.0,
            "F_L_prev": FL,
            "F_L_dot": 0.0,
            "w": 0.0,
            "pi_int": u0,
            "obs_P1": x[2],
            "obs_P2": x[3],
            "obs_F": FL,
            "obs_Fd": 0.0,
            "obs_Fdd": 0.0,
            "obs_dx": x[1] * sc.dt,
            "obs_u_prev": u0,
            "obs_Mdx": x[1] * sc.dt,
            "obs_Mv": x[1],
            "obs_MF": FL,
            "obs_MFd": 0.0,
            "int_dx": x[1] * sc.dt,
            "int_xs": self.v_ref,
            "gate_v": x[1],
            "gate_a": 0.0,
        }
        z += [start[nm] for _, nm, _ in self.dyn]
        z += [u0] * self.n_held
        return np.array(z)


def _probe(pm: PeriodMap):
    """``(zmap, zcoef, omap, ocoef)``: :meth:`PeriodMap._unpack` as its value at z = 0 plus ``coef · z[j]``
    into (array, index), and :meth:`PeriodMap._pack` as its value at zero plus ``coef · source``; None
    when these entries do not reproduce both exactly on a test state."""
    n = pm.n
    x0, s0, c0 = (np.array(a, dtype=np.float64) for a in pm._parts(np.zeros(n)))
    bases = (x0, s0, c0)
    zmap, zcoef = [], []
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1.0
        hits = [(a, i) for a, arr in enumerate(pm._parts(e)) for i in np.flatnonzero(arr != bases[a])]
        if len(hits) != 1:
            return None
        a, i = hits[0]
        zmap.append((j, a, i))
        zcoef.append(float(pm._parts(e)[a][i] - bases[a][i]))
    zeros = [np.zeros_like(b) for b in bases]
    ooff = pm._pack(*zeros)
    omap, ocoef = [], []
    for a, b in enumerate(bases):
        for i in range(b.shape[0]):
            src = [z.copy() for z in zeros]
            src[a][i] = 1.0
            d = pm._pack(*src) - ooff
            for k in np.flatnonzero(d):
                omap.append((k, a, i))
                ocoef.append(float(d[k]))
    if any(c not in (1.0, -1.0) for c in zcoef + ocoef):
        return None
    maps = (
        np.array(zmap, dtype=np.int64).reshape(-1, 3),
        np.array(zcoef),
        np.array(omap, dtype=np.int64).reshape(-1, 3),
        np.array(ocoef),
    )
    return maps if _reproduces(pm, maps) else None


#: The maps of :func:`_probe` by controller class, reduced-state names and state sizes (each PeriodMap of
#: a check or a tuning has one of a few layouts); :func:`_reproduces` checks them on every new PeriodMap.
_MAPS: dict = {}


def _reproduces(pm: PeriodMap, maps) -> bool:
    """Whether ``maps`` applied as :func:`_period_rows` applies them give ``pm``'s _unpack and _pack exactly
    on a test state (every entry non-zero, of its typical size, no two alike)."""
    zmap, zcoef, omap, ocoef = maps
    bases = [np.array(b, dtype=np.float64) for b in pm._parts(np.zeros(pm.n))]
    z = pm.scale * np.linspace(0.7, 1.3, pm.n)
    got = [b.copy() for b in bases]
    for (j, a, i), c in zip(zmap, zcoef):
        got[a][i] = bases[a][i] + c * z[j]
    if not all(g.shape == w.shape and np.array_equal(g, w) for g, w in zip(got, pm._parts(z))):
        return False
    out = pm._pack(*(np.zeros_like(b) for b in bases))
    for (k, a, i), c in zip(omap, ocoef):
        if k >= len(out):
            return False
        out[k] = out[k] + c * got[a][i]
    return bool(np.array_equal(out, pm._pack(*got)))


# the template's controller step, sensors and RK4: each compiled copy has its kind's (:func:`_period_kernel`)
STEP, _sense = controller_step, None


@njit(cache=True, nogil=True)
def _period_rows(
    Z,
    out,
    U,
    x0,
    s0,
    c0,
    zmap,
    zcoef,
    ooff,
    omap,
    ocoef,
    t,
    p,
    load,
    exo,
    sp,
    noise,
    params,
    fuzzy,
    ref,
    h,
    n_sub,
    W,
    C,
):
    """:meth:`PeriodMap.step` of every row of ``Z``: the reduced state unpacked, the sensors, the
    controller's step in its shell and RK4 over the period (the simulator's functions), packed again.
    With rows in ``W``, row r's sensor noise is ``W[r]`` (written into ``noise``); with rows in ``C``,
    ``C[r]`` is the controller's state after row r's step."""
    x, s, c = np.empty_like(x0), np.empty_like(s0), np.empty_like(c0)
    meas, diag = np.zeros(N_MEAS), np.full(N_DIAG, np.nan)
    for r in range(Z.shape[0]):
        if W.shape[0] > 0:
            noise[:] = W[r]
        x[:] = x0
        s[:] = s0
        c[:] = c0
        for k in range(zmap.shape[0]):
            a, i = zmap[k, 1], zmap[k, 2]
            v = zcoef[k] * Z[r, zmap[k, 0]]
            if a == 0:
                x[i] = x0[i] + v
            elif a == 1:
                s[i] = s0[i] + v
            else:
                c[i] = c0[i] + v
        meas[:] = 0.0
        _sense(t, x, p, load, exo, sp, noise, s, meas)
        U[r] = STEP(params, c, fuzzy, meas, ref, diag)
        if C.shape[0] > 0:
            C[r, :] = c
        rk4_advance(x, U[r], exo, h, n_sub, p, load)
        out[r, :] = ooff
        for k in range(omap.shape[0]):
            a, i = omap[k, 1], omap[k, 2]
            v = x[i] if a == 0 else (s[i] if a == 1 else c[i])
            out[r, omap[k, 0]] = out[r, omap[k, 0]] + ocoef[k] * v


@functools.lru_cache(maxsize=None)
def _period_kernel(kernel, load_cls: type):
    """:func:`_period_rows` compiled for one controller kernel and load model (as the simulator's loop)."""
    _, sense_v, rk4 = load_parts(load_cls)
    tag = f"{kernel_tag(kernel)}--{load_cls.__module__}.{load_cls.__qualname__}"
    return variant(_period_rows, tag, {"STEP": step_for(kernel), "_sense": sense_v, "rk4_advance": rk4})


ROWS = _period_rows  # the template's period map: each compiled copy has its kind's (:func:`_steps_kernel`)


@njit(cache=True, nogil=True)
def _period_steps(
    Z,
    periods,
    out,
    U,
    x0,
    s0,
    c0,
    zmap,
    zcoef,
    ooff,
    omap,
    ocoef,
    t,
    p,
    load,
    exo,
    sp,
    noise,
    params,
    fuzzy,
    ref,
    h,
    n_sub,
    W,
    C,
):
    """:func:`_period_rows` on the one row of ``Z`` ``periods`` times, each result fed back into ``Z``,
    stopping after the first period that leaves a non-finite entry (:meth:`PeriodMap.iterate`)."""
    for _ in range(periods):
        ROWS(
            Z,
            out,
            U,
            x0,
            s0,
            c0,
            zmap,
            zcoef,
            ooff,
            omap,
            ocoef,
            t,
            p,
            load,
            exo,
            sp,
            noise,
            params,
            fuzzy,
            ref,
            h,
            n_sub,
            W,
            C,
        )
        Z[0, :] = out[0, :]
        for i in range(out.shape[1]):
            if not np.isfinite(out[0, i]):
                return


@functools.lru_cache(maxsize=None)
def _steps_kernel(kernel, load_cls: type):
    """:func:`_period_steps` compiled for one controller kernel and load model."""
    tag = f"{kernel_tag(kernel)}--{load_cls.__module__}.{load_cls.__qualname__}"
    return variant(_period_steps, tag, {"ROWS": _period_kernel(kernel, load_cls)})


_STEADY_MOTION: dict = {}
#: MINPACK's forward-difference step for a function exact to the machine precision (fdjac1: √max(epsfcn, ε),
#: scipy's default epsfcn = ε).
_FD_STEP = math.sqrt(sys.float_info.epsilon)


def _steady_motion(v_ref: float, load_input: float, actuator, x_p: float) -> tuple[np.ndarray, float]:
    """``(x, u)`` of the plant's steady motion (:func:`~arfic.plant.iosys.operating_point`), computed once per
    plant, load and point in a process: a tuning's candidates differ in their gains, not in the plant."""
    key = (
        float(v_ref),
        float(load_input),
        float(x_p),
        # the plant without its initial pressures (not read here): a calibration that starts the run at the
        # nominal force sets P_L_init from each candidate's F_Ln
        repr(
            [
                (f.name, getattr(actuator.plant, f.name))
                for f in dataclasses.fields(actuator.plant)
                if not f.name.endswith("_init")
            ]
        ),
        type(actuator.load),
        actuator.packed[1].tobytes(),
    )
    if key not in _STEADY_MOTION:
        if len(_STEADY_MOTION) >= 256:
            _STEADY_MOTION.clear()
        op = operating_point(v_ref, load_input, actuator, x_p=x_p)
        _STEADY_MOTION[key] = (op.x.copy(), float(op.u[0]))
    x, u = _STEADY_MOTION[key]
    return x.copy(), u


def _last_call(fn):
    """``fn`` of one array, its last result kept for a call with the same argument again (a copy each time)."""
    last: list = [None, None]

    def call(y):
        key = np.asarray(y, dtype=np.float64).tobytes()
        if last[0] != key:
            last[0], last[1] = key, fn(y)
        return last[1].copy()

    return call


def steady_point(pm: PeriodMap, z0: np.ndarray | None = None) -> np.ndarray:
    """The fixed point z* = Φ(z*) (steady motion under the controller), by scipy's ``root``.

    Raises
    ------
    ConfigError
        If Newton's method finds no steady point (e.g. the valve saturates).
    """
    from scipy.optimize import root

    s = pm.scale
    z0 = pm.guess() if z0 is None else z0

    def phi(z):
        try:
            return pm.step_many(z)[0][0]
        except ZeroDivisionError:  # an iterate outside the plant's domain (a chamber below vacuum)
            return np.full(pm.n, np.nan)

    def jac(y):
        # the Jacobian hybrd takes by forward differences (MINPACK's fdjac1: the same steps, points and
        # quotients), its n + 1 periods in one compiled call: hybrj then follows hybrd's iterates exactly ([D34])
        h = _FD_STEP * np.abs(y)
        h[h == 0.0] = _FD_STEP
        Y = np.tile(y, (pm.n + 1, 1))
        Y[1:][np.diag_indices(pm.n)] = y + h
        Z = Y * s
        try:
            P = pm.step_many(Z)[0]
        except ZeroDivisionError:
            P = np.array([phi(z) for z in Z])
        F = (P - Z) / s
        return ((F[1:] - F[0]) / h[:, None]).T

    def solve(start):
        options = {"xtol": 1e-13, "maxfev": 200 * (pm.n + 1)}  # hybrd's default budget
        fun = _last_call(lambda y: (phi(y * s) - y * s) / s)  # scipy's shape check, then hybrj: at the start twice
        sol = root(fun, start / s, jac=_last_call(jac), method="hybr", options=options)
        z = sol.x * s
        return sol, z, np.abs(phi(z) - z) / s

    sol, z, r = solve(z0)
    if not (np.all(np.isfinite(r)) and r.max() < 1e-6):
        # Newton lost its way from the plant's steady motion: run the closed loop itself for a few
        # seconds at the operating point (a stable loop converges to its steady point) and restart there
        y = pm.iterate(z0, int(round(3.0 / pm.dt)))
        if np.all(np.isfinite(y)):
            sol, z, r = solve(y)
    if not (np.all(np.isfinite(r)) and r.max() < 1e-6):
        raise ConfigError(
            "operating point",
            f"v = {pm.v_ref} m/s, load {pm.load_input}",
            "",
            f"a steady point of the closed loop (none found: {' '.join(sol.message.split())})",
        )
    return z


def jacobian(pm: PeriodMap, z: np.ndarray, rel: float = 1e-5) -> np.ndarray:
    """∂Φ/∂z at ``z`` by central differences, steps ``rel`` times each variable's typical size."""
    h = rel * pm.scale
    Z = np.empty((2 * pm.n, pm.n))
    for i in range(pm.n):
        dz = np.zeros(pm.n)
        dz[i] = h[i]
        Z[2 * i], Z[2 * i + 1] = z + dz, z - dz
    phi = pm.step_many(Z)[0]  # the 2n perturbed periods in one compiled call
    J = np.empty((pm.n, pm.n))
    for i in range(pm.n):
        J[:, i] = (phi[2 * i] - phi[2 * i + 1]) / (2.0 * h[i])
    return J


@dataclass(frozen=True)
class Stability:
    """The discretised closed loop at one operating point."""

    v_ref: float
    load_input: float
    u: float
    spectral_radius: float
    eigenvalues: np.ndarray
    saturated: bool
    x_p: float = 0.0  #: position at which the plant is held, m

    @property
    def margin(self) -> float:
        """1 − ρ: how far the slowest-decaying mode is inside the unit circle."""
        return 1.0 - self.spectral_radius

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0 and not self.saturated


def discrete_stability(pm: PeriodMap) -> tuple[Stability, np.ndarray]:
    """Spectral radius of the linearised sampled closed loop at ``pm``'s steady point; also returns z*."""
    z = steady_point(pm)
    u = pm.step(z)[1]
    try:
        J = jacobian(pm, z)
    except ZeroDivisionError:  # the steady point sits at the plant domain's edge (a chamber at vacuum)
        raise ConfigError(
            "operating point",
            f"v = {pm.v_ref} m/s, load {pm.load_input}",
            "",
            "a steady point where the loop can be linearised (the one found has a chamber at vacuum: "
            "periods perturbed about it leave the domain, so the loop cannot be linearised there)",
        ) from None
    eig = np.linalg.eigvals(J)
    umax = float(pm.params[CTRL_P.u_max])
    return Stability(
        pm.v_ref, pm.load_input, float(u), float(np.max(np.abs(eig))), eig, abs(u) >= umax * (1 - 1e-12), pm.x_p
    ), z


@dataclass(frozen=True)
class NoiseResponse:
    """The sensor noise through the linearised sampled loop at one operating point (stationary)."""

    v_ref: float
    load_input: float
    v_std: float  #: std of the true velocity about the steady point, m/s
    u_std: float  #: std of the valve voltage, V
    chatter: float  #: std of the per-period change of u, V
    theta_rate: tuple  #: mean drift of θ̂1, θ̂2, θ̂3 the noise gives the adaptation, units of θ per s
    time_to_bound: float  #: how long that drift takes θ̂(0) to a projection bound, s (inf: no drift)


_THETA = (ARC_S.theta1, ARC_S.theta2, ARC_S.theta3)


def _times_to_bounds(th: np.ndarray, rate: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Seconds each estimate takes at ``rate`` to reach the projection bound it moves toward (inf: none)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(rate < 0, (th - lo) / -rate, np.where(rate > 0, (hi - th) / rate, np.inf))


def noise_response(pm: PeriodMap, z: np.ndarray, A: np.ndarray | None = None) -> NoiseResponse:
    """How the scenario's sensor noise moves the loop at the steady point ``z`` of ``pm``.

    The noise inputs are the profile's standard-normal draws (position noise and quantisation
    as one white noise of variance σ_x² + q²/12; the pressures' σ_p); their effect on Φ is
    differentiated like the state's, and the stationary covariance X of the reduced state
    solves X = A X Aᵀ + B Bᵀ (scipy's ``solve_discrete_lyapunov``).  The adaptation's
    per-period step is a smooth function of (z, noise); its mean under that covariance, to
    second order, is ½ tr(H S), evaluated exactly for a quadratic by second differences along
    the principal axes of S = diag(X, I).  With θ̂ moving (the simulator), a drift toward a
    bound that this frozen linearisation does not see is what makes high gains fail.
    """
    from scipy.linalg import solve_discrete_lyapunov

    sc = pm.scenario
    full = sc.sensors.pack(sc.dt)
    spn = pm.sp.copy()
    spn[SENSOR_P.sigma_x] = np.sqrt(full[SENSOR_P.sigma_x] ** 2 + full[SENSOR_P.q] ** 2 / 12.0)
    spn[SENSOR_P.sigma_p] = full[SENSOR_P.sigma_p]
    adaptive = pm.kind != "pi"

    def g(dz: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Φ, u, θ̂)`` of the period from ``z + dz[r]`` with the noise draws ``w[r]``, every row r."""
        f, u, c = pm.step_noisy(z + dz, w, spn)
        return f, u, (c[:, list(_THETA)] if adaptive else np.zeros((len(u), 3)))

    n, m = pm.n, N_NOISE
    A = jacobian(pm, z) if A is None else A
    # linear maps of the state and the noise to the next state and to u: ±h along each, one batch
    D2 = np.zeros((2 * (n + m), n + m))
    for i in range(n + m):
        D2[2 * i, i] = (1e-5 * pm.scale[i]) if i < n else 1e-3
        D2[2 * i + 1] = -D2[2 * i]
    f, u, _ = g(D2[:, :n], D2[:, n:])
    M = np.zeros((n + 1, n + m))
    for i in range(n + m):
        h = D2[2 * i, i]
        M[:n, i], M[n, i] = (f[2 * i] - f[2 * i + 1]) / (2 * h), (u[2 * i] - u[2 * i + 1]) / (2 * h)
    B, Cu, Du = M[:n, n:], M[n, :n], M[n, n:]
    D = pm.scale  # solved in the states' typical sizes: pascals and metres in one matrix are ill-conditioned
    Bs = B / D[:, None]
    X = solve_discrete_lyapunov(A / D[:, None] * D[None, :], Bs @ Bs.T) * D[:, None] * D[None, :]
    var_u = Cu @ X @ Cu + Du @ Du
    cov_u1 = Cu @ A @ X @ Cu + Cu @ B @ Du  # cov(u_{k+1}, u_k)
    S = np.zeros((n + m, n + m))
    S[:n, :n], S[n:, n:] = X, np.eye(m)
    rate = np.zeros(3)
    t_bound = np.inf
    if adaptive:
        lam, vec = np.linalg.eigh(S)
        axes = [v_ * np.sqrt(l_) for l_, v_ in zip(lam, vec.T) if l_ > 0.0]
        D2 = np.array([np.zeros(n + m)] + [e for d in axes for e in (d, -d)]).reshape(-1, n + m)
        th = g(D2[:, :n], D2[:, n:])[2]  # at z, then ± each axis
        for k in range(len(axes)):
            rate += 0.5 * (th[1 + 2 * k] + th[2 + 2 * k] - 2.0 * th[0])
        rate /= pm.dt
        ap = pm.ctrl.arc_params
        lo, hi = np.asarray(ap.theta_min, float), np.asarray(ap.theta_max, float)
        th = pm.ctrl.initial_state[list(_THETA)]
        t_bound = float(np.min(_times_to_bounds(th, rate, lo, hi)))
    return NoiseResponse(
        pm.v_ref,
        pm.load_input,
        float(np.sqrt(max(X[0, 0], 0.0))),
        float(np.sqrt(max(var_u, 0.0))),
        float(np.sqrt(max(2.0 * (var_u - cov_u1), 0.0))),
        tuple(float(r) for r in rate),
        t_bound,
    )


@dataclass(frozen=True)
class DriftPath:
    """Where the noise-driven drift of θ̂ takes the loop at one operating point (:func:`drift_path`)."""

    v_ref: float
    load_input: float
    seconds: float  #: time along the path to its end, s
    end: str  #: "bound" (θ̂ reached a projection bound), "horizon", "unstable", "no steady point", "no drift"
    theta_end: tuple  #: θ̂ at the end

    @property
    def holds(self) -> bool:
        """The loop stays stable all the way (to a bound, where the projection stops the drift, or the horizon)."""
        return self.end in ("bound", "horizon", "no drift")


def drift_path(pm: PeriodMap, steps: int = 8, horizon: float = 3600.0) -> DriftPath:
    """Follow the mean drift of θ̂ that the sensor noise gives the adaptation, from θ̂(0) to a bound.

    At each of up to ``steps`` points the steady point, the loop's stability and the drift rate
    (:func:`noise_response`) are evaluated with θ̂ held there; θ̂ then moves along that rate by
    an equal share of the time the rate needs to reach the nearest bound, for at most
    ``horizon`` seconds in all (an hour: the soak runs').  The drift speeds up where θ̂ raises
    the loop's noise gain, and a loop that is stable at θ̂(0) can lose its stability along the
    way: what makes high gains fail with real sensors (docs/analysis.md).
    """
    idx = list(_THETA)
    ap = pm.ctrl.arc_params
    lo, hi = np.asarray(ap.theta_min, float), np.asarray(ap.theta_max, float)
    saved = pm.state0.copy()
    th = saved[idx].copy()
    t, end = 0.0, "bound"
    try:
        for k in range(steps + 1):
            pm.state0[idx] = th
            try:
                z = steady_point(pm)
            except ConfigError:
                end = "no steady point"
                break
            A = jacobian(pm, z)
            if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
                end = "unstable"
                break
            if k == steps:
                break
            if t >= horizon:
                end = "horizon"
                break
            rate = np.asarray(noise_response(pm, z, A).theta_rate)
            tb = _times_to_bounds(th, rate, lo, hi)
            i = int(np.argmin(tb))
            if not np.isfinite(tb[i]):
                end = "no drift" if k == 0 else end
                break
            h = min(tb[i] / (steps - k), horizon - t)
            th = np.clip(th + rate * h, lo, hi)
            t += h
    finally:
        pm.state0[:] = saved
    return DriftPath(
        pm.v_ref, pm.load_input, float(t) if end != "no drift" else np.inf, end, tuple(float(v) for v in th)
    )


def closed_loop_ss(pm: PeriodMap, z: np.ndarray | None = None):
    """The linearised sampled closed loop as a python-control ``StateSpace`` (dt = T).

    Input: the velocity command ẋ_d [m/s] (deviation); outputs: every reduced
    state (names of ``pm.names``).  Its poles are the eigenvalues of
    :func:`jacobian`; ``control.bode_plot`` gives the command response.
    """
    from arfic.core.errors import need

    control = need("control", "analysis")

    z = steady_point(pm) if z is None else z
    A = jacobian(pm, z)
    v0 = pm.v_ref
    h = 1e-6 * max(abs(v0), 1e-2)
    pm.ref[0] = v0 + h
    fp = pm.step(z)[0]
    pm.ref[0] = v0 - h
    fm = pm.step(z)[0]
    pm.ref[0] = v0
    B = ((fp - fm) / (2 * h)).reshape(-1, 1)
    return control.ss(
        A,
        B,
        np.eye(pm.n),
        np.zeros((pm.n, 1)),
        pm.dt,
        inputs=["xd_dot"],
        outputs=list(pm.names),
        states=list(pm.names),
        name="closed_loop",
    )
