"""Closed-loop simulation at a fixed control rate.

Each control period T: the sensors sample the true state, the controller
computes a valve voltage from the measurement and the reference, and the plant
advances by ``substeps`` classical RK4 steps of T/substeps with that voltage
held (zero-order hold, as on a 1 kHz rig).

Built-in controllers (:class:`~arfic.control.base.CompiledController`) run
in one compiled loop (:func:`_run_compiled`); any other object with
``reset()`` and ``step(measurement, reference)`` runs in a Python loop that
calls the very same compiled sampling, recording and integration functions.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import sys

import numpy as np
from arfic.core.cache import njit, variant

from arfic.control.base import DIAG, MEAS, N_DIAG, N_MEAS, N_REF, CompiledController, Controller, diagnostics_of
from arfic.control.shell import controller_step, kernel_tag, step_for
from arfic.core.declare import slots
from arfic.core.errors import ConfigError
from arfic.plant.dynamics import (
    LOAD_CHAMBER,
    N_EXO,
    N_STATE,
    Actuator,
    Mode,
    exogenous,
    fastest_mode,
    load_force,
    period_advance,
    plant_kernels,
    valve_mode,
)
from arfic.plant.params import PLANT
from arfic.plant.rig import DAQ, RIG, VALVE_STATE
from arfic.plant.sensors import N_SENSOR_STATE, SensorParams, sense
from arfic.simulation.references import Reference, Sine, reference_eval
from arfic.simulation.result import SimulationResult, record_signals

#: Recorded columns of a built-in controller, one row per control period (sampled at its start), from
#: the declarations (:func:`~arfic.simulation.result.record_signals`); a controller kind that declares
#: diagnostics of its own has them after these (:func:`record_columns`).
COLUMNS: tuple[str, ...] = tuple(s.name for s in record_signals())
#: Row of each column in the column-major record.
REC = slots("REC", __name__, COLUMNS)
_C_STATE, _C_MEAS, _C_REF, _C_DIAG = REC.x_p, REC.meas_x_p, REC.xd_dot, REC.xs_dot
N_COLUMNS = len(COLUMNS)


def record_columns(controller, actuator: Actuator | None = None) -> tuple[str, ...]:
    """The record's columns for ``controller``: :data:`COLUMNS`, then the diagnostics its kind adds, then
    the ``actuator``'s servo-valve states (with spool dynamics) and its load's own states."""
    if actuator is None:
        return tuple(s.name for s in record_signals(diagnostics_of(controller)))
    return tuple(s.name for s in record_signals(diagnostics_of(controller), actuator.load_states, actuator.valve.on))


EVENTS = {0: "completed", 1: "stroke_end", 2: "diverged"}

#: Longest run in control periods (the record takes about 0.3 kB per period).
MAX_PERIODS = 10_000_000

#: Periods per chunk of a streamed run (:func:`simulate_chunks`): about 0.3 kB each in memory.
CHUNK_PERIODS = 32_768


@njit(cache=True, nogil=True)
def _open_loop_inputs(ref, load, dist, k0, n, dt, R, E):
    """Reference ``R[k] = [ẋ_d, ẍ_d, x⃛_d]`` and exogenous inputs ``E[k]`` at the start of period ``k0 + k``.

    They depend on time only, so both loops sample them up front, once per period.
    """
    for k in range(n):
        t = (k0 + k) * dt
        reference_eval(ref, t, R[k])
        exogenous(t, load, dist, E[k])


@njit(cache=True, inline="always")
def _sense(t, x, p, load, exo, sp, noise_row, sstate, meas):
    """Sensors at the start of a period; returns the true F_L [N]."""
    FL = load_force(x, exo, p, load)
    sense(t, x, FL, p[PLANT.A3], LOAD_CHAMBER, sp, noise_row, sstate, meas)
    return FL


@njit(cache=True, inline="always")
def _record(rec, k, x, FL, u, meas, diag):
    """Store period ``k`` in the column-major record (t, reference, u_L are filled up front)."""
    for i in range(N_STATE):
        rec[_C_STATE + i, k] = x[i]
    rec[REC.F_L, k] = FL
    rec[REC.u, k] = u
    for i in range(N_MEAS - 1):
        rec[_C_MEAS + i, k] = meas[MEAS.x_p + i]
    for i in range(N_DIAG):  # DIAG: a count known when compiling, so the copy is unrolled
        rec[_C_DIAG + i, k] = diag[i]
    for i in range(N_DIAG, len(diag)):  # the diagnostics the controller kind adds after DIAG
        rec[_C_DIAG + i, k] = diag[i]
    # the state array's last entries the record has rows for: the valve's states (with spool dynamics, [D25])
    # and a load's own (none for the paper's loads, nor in a record without those rows)
    n_own = rec.shape[0] - _C_DIAG - len(diag)
    for i in range(n_own):
        rec[_C_DIAG + len(diag) + i, k] = x[len(x) - n_own + i]


# The controller step of the template loop; each compiled loop has its kind's (:func:`compiled_loop`).
STEP = controller_step


@njit(cache=True, nogil=True)  # threads can share one warm process (and a worker's watchdog runs)
def _run_compiled(
    x, p, load, R, E, sp, noise, cparams, cstate, fuzzy, k0, n_steps, n_sub, dt, rec, meas, diag, sstate, rig
):
    """The fast path: periods ``k0 … k0 + n_steps - 1`` of the closed loop in compiled code.

    ``x``, the controller state, ``meas``, ``diag``, the sensor state ``sstate`` and the DAQ's
    ``rig`` (delay FIFO, first stop contact: :meth:`~arfic.plant.rig.DAQ.state`) carry over to the
    next chunk.  Returns (rows, event).  A template:
    :func:`compiled_loop` compiles it once per controller kernel and load kind.
    """
    for k in range(n_steps):
        t = (k0 + k) * dt
        exo = (E[k, 0], E[k, 1])  # N_EXO scalars, not a view of E: no reference counting
        FL = _sense(t, x, p, load, exo, sp, noise[k], sstate, meas)
        u = STEP(cparams, cstate, fuzzy, meas, R[k], diag)
        _record(rec, k, x, FL, u, meas, diag)
        ev = period_advance(x, u, exo, dt, n_sub, p, load, rig)
        if ev == 3:  # on a contact stop ([D25]): the run goes on, the first contact is kept
            if rig[RIG.contact] < 0.0:
                rig[RIG.contact] = k0 + k
            ev = 0
        if ev != 0:
            return k + 1, ev
    return n_steps, 0


@functools.lru_cache(maxsize=None)
def load_parts(load_cls: type):
    """``(open_loop_inputs, sense, rk4_advance)`` compiled for load model ``load_cls``."""
    tag = f"{load_cls.__module__}.{load_cls.__qualname__}"
    pk = plant_kernels(load_cls)
    sense_v = variant(
        _sense, tag, {"load_force": pk.load_force, "LOAD_CHAMBER": load_cls.chamber}, inline="never", forceinline=True
    )  # shared by the loops, as rk4_advance
    return (variant(_open_loop_inputs, tag, {"exogenous": pk.exogenous}), sense_v, pk.rk4_advance)


@functools.lru_cache(maxsize=None)
def compiled_loop(kernel, load_cls: type):
    """The closed loop compiled for one controller ``kernel`` and one load model: built on first
    use, cached on disk and rebuilt exactly when a source it contains changes (:mod:`arfic.core.cache`)."""
    _, sense_v, _ = load_parts(load_cls)
    tag = f"{kernel_tag(kernel)}--{load_cls.__module__}.{load_cls.__qualname__}"
    period = plant_kernels(load_cls).period_advance
    return variant(_run_compiled, tag, {"STEP": step_for(kernel), "_sense": sense_v, "period_advance": period})


def prepare_run(
    reference: Reference,
    actuator: Actuator,
    sensors: SensorParams,
    n: int,
    dt: float,
    seed: int,
    n_diag: int = len(DIAG),
) -> tuple[np.ndarray, ...]:
    """The arrays of one run of ``n`` periods: ``(p, load, R, E, sp, noise, rec)``.

    ``R`` and ``E`` are the reference and exogenous inputs sampled at every
    period start; ``rec`` is the column-major record with the time, reference
    and u_L columns already filled.  Used by the benchmark; :func:`simulate`
    fills the same arrays chunk by chunk (:class:`_Inputs`).
    """
    inp = _Inputs(reference, actuator, sensors, n, dt, seed, n_diag)
    R, E, noise, rec = inp.fill(0, n)
    return inp.p, inp.load, R, E, inp.sp, noise, rec


class _Inputs:
    """Inputs and record buffers of a run, filled one chunk of periods at a time.

    The noise comes from one generator drawn chunk after chunk, the reference
    and exogenous inputs from the period index: the numbers are those of one
    draw for the whole run, whatever the chunk size.
    """

    def __init__(
        self,
        reference: Reference,
        actuator: Actuator,
        sensors: SensorParams,
        chunk: int,
        dt: float,
        seed: int,
        n_diag: int = len(DIAG),
    ) -> None:
        self.p, self.load, self.dist = actuator.packed
        self.load_cls = type(actuator.load)
        self.ref = reference.pack()
        self.sp = sensors.pack(dt)
        self.dt = dt
        self.draw = sensors.noise_stream(seed)
        self.chunk = chunk
        self.R = np.empty((chunk, N_REF))
        self.E = np.empty((chunk, N_EXO))
        # every entry of rows < the chunk length is written; the diagnostics are the controller kind's,
        # then the valve's states (with spool dynamics) and the load's own: the state array's last entries
        lq = actuator.load_states
        own = (len(VALVE_STATE) if actuator.valve.on else 0) + (0 if lq is None else len(lq))
        self.rec = np.empty((_C_DIAG + n_diag + own, chunk))

    def fill(self, k0: int, m: int) -> tuple[np.ndarray, ...]:
        """``(R, E, noise, rec)`` for periods ``k0 … k0 + m - 1`` (views of the buffers)."""
        R, E, rec = self.R[:m], self.E[:m], self.rec[:, :m]
        load_parts(self.load_cls)[0](self.ref, self.load, self.dist, k0, m, self.dt, R, E)
        noise = self.draw(m)
        rec[0] = np.arange(k0, k0 + m) * self.dt
        rec[_C_REF : _C_REF + N_REF] = R.T
        rec[REC.u_L] = E[:, 0] if self.load_cls.chamber else np.nan
        return R, E, noise, rec


def compile_parts(controller: CompiledController, actuator: Actuator, dt: float, substeps: int) -> None:
    """Compile (or load) two parts of the loop :func:`simulate` runs ``controller`` in, ahead of the loop:
    the controller's step in its shell, then the plant's RK4 step, each by a call that changes nothing.

    With the argument types the loop passes, so the loop then finds both compiled.
    """
    step_for(type(controller).kernel)(
        controller.params,
        controller.state.copy(),
        controller.fuzzy,
        np.zeros(N_MEAS),
        np.zeros((1, N_REF))[0],
        np.zeros(len(controller.diag)),
    )
    _, _, rk4 = load_parts(type(actuator.load))
    p, load, _ = actuator.packed
    rk4(actuator.initial_state(), 0.0, (0.0, 0.0), dt / substeps, 0, p, load)  # 0 RK4 steps


def compile_loop(
    controller: CompiledController, actuator: Actuator, sensors: SensorParams, dt: float, substeps: int
) -> None:
    """Compile (or load) the loop :func:`simulate` runs ``controller`` in, without running a period.

    One call of no period with the argument types of :func:`simulate_chunks`, so that it compiles
    nothing else (the open-loop inputs are not sampled).
    """
    inp = _Inputs(Sine(), actuator, sensors, 1, dt, 0, len(controller.diag))
    loop = compiled_loop(type(controller).kernel, inp.load_cls)
    loop(
        actuator.initial_state(),
        inp.p,
        inp.load,
        inp.R,
        inp.E,
        inp.sp,
        inp.draw(1),
        controller.params,
        controller.state,
        controller.fuzzy,
        0,
        0,
        int(substeps),
        dt,
        inp.rec,
        np.zeros(N_MEAS),
        np.zeros(len(controller.diag)),
        np.zeros(N_SENSOR_STATE),
        DAQ().state(),
    )


@functools.lru_cache(maxsize=1024)  # 40 bisection steps in Python; a point asks 3 times for 2 or 3 modes
def rk4_limit(rate: complex) -> float:
    """RK4's stability limit of h·|λ| along the direction of the eigenvalue ``rate`` λ (Re λ ≤ 0).

    The largest r with |R(r·λ/|λ|)| ≤ 1, R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 the amplification of
    one step: 2.785 on the real axis, 2√2 = 2.828 on the imaginary axis, 2.616 at its narrowest
    (123° from the positive real axis: a damping ratio of 0.54).  Along each such direction the
    stable set is [0, limit] and the limit is below 3.
    """
    d = rate / abs(rate)
    lo, hi = 0.0, 3.0
    for _ in range(40):  # bisection to 3e-12
        r = 0.5 * (lo + hi)
        z = r * d
        if abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24) > 1.0:
            hi = r
        else:
            lo = r
    return lo


def step_limit(actuator: Actuator, dt: float) -> tuple[float, Mode, float]:
    """``(need, mode, limit)``: RK4 substeps per control period ``dt`` [s] keep h·|λ| ≤ ``limit``
    (:func:`rk4_limit`) for the plant's fastest linear mode (:func:`~arfic.plant.dynamics.fastest_mode`, the
    contact stops' and the servo valve's, :func:`~arfic.plant.dynamics.valve_mode`, and those a load with
    states of its own gives, ``state_modes(plant)``, included),
    h = dt/substeps [s], when substeps ≥ ``need`` = dt·|λ|/limit (not rounded; inf if |λ| overflows)."""
    worst = (0.0, fastest_mode(actuator.plant, actuator.load, actuator.end_stops), math.inf)
    own = getattr(actuator.load, "state_modes", None)  # a load's own states' modes (rate [1/s], what)
    extra = [Mode(*m) for m in own(actuator.plant)] if own is not None else []
    for mode in (worst[1], valve_mode(actuator.valve), *extra):  # and the servo valve's spool ([D25])
        if mode is None or not abs(mode.rate) > 0.0:  # an enormous mass: nothing moves
            continue
        limit = rk4_limit(mode.rate) if math.isfinite(abs(mode.rate)) else 2.785
        if dt * abs(mode.rate) / limit > worst[0]:
            worst = (dt * abs(mode.rate) / limit, mode, limit)
    return worst


def step_refusal(need: float, mode: Mode, limit: float, h: float, at: str = "") -> str:
    """The fewest substeps ``need`` allows (``at`` a control rate) and why RK4 steps of ``h`` [s]
    cannot integrate ``mode``, for a :class:`ConfigError`."""
    fewest = f"at least {math.ceil(need)}" if need <= 1000 else "more than the 1000 allowed"
    return (
        f"{fewest}{at}: RK4's step h = {h:.4g} s gives h·|λ| = {h * abs(mode.rate):.3g} for {mode.what}, "
        f"|λ| = {abs(mode.rate):.4g} rad/s: above RK4's stability limit {limit:.3f} for this mode"
    )


#: Relative tolerance of "a whole number of control periods": |duration − n·dt| <= PERIOD_RTOL·duration.
#: Decimal durations and rates are off by float rounding only (20.0 s at 1 kHz is 20000.000000000004
#: periods, 0.3 s is 299.99999999999994: ~1e-16 relative), a real fraction of a period far more.
PERIOD_RTOL = 1e-9


def whole_periods(field: str, duration: float, dt: float, period: str = "") -> int:
    """The number of control periods of ``dt`` [s] in ``duration`` [s], refusing a duration that is not a
    whole number of them (it would be rounded silently) with the two nearest durations that are;
    ``period`` says where dt comes from (" = 1/control_rate")."""
    x = duration / dt
    if not x <= MAX_PERIODS:  # also NaN; and round() of 1e308 / 1e-3 = inf would raise OverflowError
        raise ConfigError(field, duration, "s", f"at most {MAX_PERIODS:.0e} control periods of {dt:.12g} s{period}")
    n = round(x)
    if n < 1:
        raise ConfigError(field, duration, "s", f"at least one control period ({dt:.12g} s{period})")
    if abs(duration - n * dt) > PERIOD_RTOL * duration:
        near = " or ".join(f"{k * dt:.12g} s" for k in (math.floor(x), math.ceil(x)) if k >= 1)
        raise ConfigError(
            field, duration, "s", f"a whole number of control periods of {dt:.12g} s{period}, e.g. {near}"
        )
    return int(n)


def _check_run(duration: float, dt: float, substeps: int, actuator: Actuator) -> int:
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError("dt", dt, "s", "a finite control period > 0")
    if not (math.isfinite(duration) and duration > 0):
        raise ConfigError("duration", duration, "s", "a finite number > 0")
    if not (isinstance(substeps, (int, np.integer)) and 1 <= substeps <= 1000):
        raise ConfigError("substeps", substeps, "", "an integer in [1, 1000]")
    need, mode, limit = step_limit(actuator, dt)
    if substeps < need:
        raise ConfigError(
            "substeps", int(substeps), "", step_refusal(need, mode, limit, dt / substeps, f" at dt = {dt:.4g} s")
        )
    n = whole_periods("duration", duration, dt)
    if n > MAX_PERIODS:
        raise ConfigError("duration", duration, "s", f"at most {MAX_PERIODS:.0e} control periods of {dt} s")
    return n


def simulate(
    controller: Controller,
    reference: Reference | None = None,
    *,
    actuator: Actuator | None = None,
    duration: float = 20.0,
    dt: float = 1e-3,
    substeps: int = 2,
    sensors: SensorParams | None = None,
    seed: int = 0,
    compiled: bool | None = None,
    metadata: dict | None = None,
    daq: DAQ | None = None,
) -> SimulationResult:
    """Simulate the closed loop.

    Parameters
    ----------
    controller : Controller
        Any object with ``reset()`` and ``step(measurement, reference) -> u [V]``
        (layouts in :mod:`arfic.control.base`).  It is reset before the run.
    reference : Reference, optional
        Desired velocity ẋ_d(t); the paper's sine (Fig 5) if omitted.
    actuator : Actuator, optional
        The true plant, its load and disturbance; paper defaults if omitted.
    duration : float
        Simulated time, s: a whole number of control periods (:func:`whole_periods`).
    dt : float
        Control period, s (1e-3 for the paper's 1 kHz).
    substeps : int
        RK4 steps per control period.  Two keep the velocity within 3e-7 m/s of
        Radau (rtol 1e-10) on smooth valve schedules and 1.3e-6 m/s after 4 V valve
        reversals; a start far out of balance needs three or four ([D19]).  Too few for the
        plant's fastest linear mode (RK4 unstable: :func:`step_limit`) is a ConfigError.
    sensors : SensorParams, optional
        Sensor profile; ideal if omitted.
    seed : int
        Seed of the sensor noise.
    compiled : bool, optional
        Force (True) or forbid (False) the compiled loop; by default built-in
        controllers use it and other controllers the Python loop.
    metadata : dict, optional
        Stored in the result (e.g. the resolved scenario).
    daq : DAQ, optional
        The delay between the controller's output and the valve ([D25]); none if omitted.

    Returns
    -------
    SimulationResult
        Named signals, one sample per control period; ``event`` says whether
        the run completed or ended early at a stroke end or by divergence
        (``contact_time``: when the piston first met a contact stop);
        ``parameters`` holds every argument of the run as plain data.
    """
    kept: list[np.ndarray] = []
    res = simulate_chunks(
        controller,
        reference,
        lambda k0, rec: kept.append(rec),
        actuator=actuator,
        duration=duration,
        dt=dt,
        substeps=substeps,
        sensors=sensors,
        seed=seed,
        compiled=compiled,
        metadata=metadata,
        chunk_periods=None,
        daq=daq,
    )
    rec = kept[0]
    res.signals = {name: rec[i] for i, name in enumerate(record_columns(controller, actuator))}
    return res


def simulate_chunks(
    controller: Controller,
    reference: Reference | None,
    sink,
    *,
    actuator: Actuator | None = None,
    duration: float = 20.0,
    dt: float = 1e-3,
    substeps: int = 2,
    sensors: SensorParams | None = None,
    seed: int = 0,
    compiled: bool | None = None,
    metadata: dict | None = None,
    chunk_periods: int | None = CHUNK_PERIODS,
    daq: DAQ | None = None,
) -> SimulationResult:
    """:func:`simulate`, handing the record to ``sink`` chunk by chunk: memory stays one chunk.

    ``sink(k0, rec)`` receives periods ``k0 … k0 + rec.shape[1] - 1`` as a
    column-major ``(len(COLUMNS), rows)`` view that is reused for the next
    chunk (copy what you keep).  The numbers are those of :func:`simulate`
    bit for bit, whatever ``chunk_periods`` (``None``: one chunk).  Returns the
    result without signals (``periods`` says how many were simulated).
    """
    actuator = Actuator() if actuator is None else actuator
    n = _check_run(duration, dt, substeps, actuator)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError("seed", seed, "", "an integer >= 0")
    reference = Sine() if reference is None else reference
    sensors = SensorParams() if sensors is None else sensors
    if not isinstance(controller, Controller):
        raise TypeError("controller must have reset() and step(measurement, reference) methods")
    c_dt = getattr(controller, "dt", dt)
    if not math.isclose(c_dt, dt, rel_tol=1e-12):
        raise ConfigError("controller.dt", c_dt, "s", f"equal to the simulation's control period {dt} s")

    if isinstance(controller, CompiledController):
        controller.check_plant(actuator.plant)  # its plausible x_p range covers the stroke
    use_compiled = isinstance(controller, CompiledController) if compiled is None else compiled
    if use_compiled and not isinstance(controller, CompiledController):
        raise TypeError("compiled=True needs a built-in (CompiledController) controller")
    chunk = n if chunk_periods is None else max(1, min(int(chunk_periods), n))
    n_diag = len(record_signals(diagnostics_of(controller))) - _C_DIAG
    signals = record_signals(diagnostics_of(controller), actuator.load_states, actuator.valve.on)
    inp = _Inputs(reference, actuator, sensors, chunk, dt, seed, n_diag)
    p, load, sp = inp.p, inp.load, inp.sp
    x = actuator.initial_state()
    controller.reset()
    # diag starts NaN: the slots the kernel never writes stay "not applicable" (as in the Python path)
    meas, diag, sstate = np.zeros(N_MEAS), np.full(n_diag, np.nan), np.zeros(N_SENSOR_STATE)
    daq = DAQ() if daq is None else daq
    rig = daq.state()
    loop = compiled_loop(type(controller).kernel, inp.load_cls) if use_compiled else None
    _say_if_compiling(loop if use_compiled else load_parts(inp.load_cls)[0])
    rows, ev, k0 = 0, 0, 0
    while k0 < n and ev == 0:
        m = min(chunk, n - k0)
        R, E, noise, _ = inp.fill(k0, m)
        # the whole (contiguous) record buffer, of which rows < m are written: a view rec[:, :m] of the
        # last, shorter chunk would be a non-contiguous array, for which numba compiles the loop again
        rec = inp.rec
        if use_compiled:
            got, ev = loop(
                x,
                p,
                load,
                R,
                E,
                sp,
                noise,
                controller.params,
                controller.state,
                controller.fuzzy,
                k0,
                m,
                int(substeps),
                dt,
                rec,
                meas,
                diag,
                sstate,
                rig,
            )
            controller.diag[:] = rec[_C_DIAG : _C_DIAG + n_diag, got - 1]
        else:
            got, ev = _run_python(
                controller,
                inp.load_cls,
                x,
                p,
                load,
                R,
                E,
                sp,
                noise,
                k0,
                m,
                int(substeps),
                dt,
                rec,
                meas,
                sstate,
                n_diag,
                rig,
            )
        sink(k0, rec[:, :got])
        rows, k0 = rows + got, k0 + m
    event = EVENTS[int(ev)]
    t_end = rows * dt
    message = ""
    if event == "stroke_end":
        side = "rod-end" if x[0] >= p[PLANT.x_max] else "cap-end"
        message = (
            f"the piston reached the {side} stop (x_p = {x[0]:.4g} m, allowed "
            f"({p[PLANT.x_min]:.4g}, {p[PLANT.x_max]:.4g}) m) during the period ending at t = {t_end:.6g} s"
        )
    elif event == "diverged":
        message = f"the plant state became non-finite during the period ending at t = {t_end:.6g} s"
    contact_time = None
    if rig[RIG.contact] >= 0.0:
        contact_time = float(rig[RIG.contact]) * dt
        note = f"the piston met an end stop in the period starting at t = {contact_time:.6g} s"
        message = f"{message}; {note}" if message else note
    params = _parameters(controller, reference, actuator, sensors, duration, dt, substeps, seed, daq)
    return SimulationResult(
        signals={},
        dt=dt,
        event=event,
        event_time=t_end if ev else None,
        message=message,
        seed=seed,
        metadata=dict(metadata or {}),
        parameters=params,
        periods=rows,
        units={s.name: s.stored_unit for s in signals},
        contact_time=contact_time,
    )


_COMPILE_NOTED = False


def _index_path(dispatcher) -> str | None:
    return getattr(getattr(getattr(dispatcher, "_cache", None), "_cache_file", None), "_index_path", None)


_CACHED: set = set()  # dispatchers found compiled or cached: they stay so (asked before every run)


def is_cached(dispatcher) -> bool:
    """Whether ``dispatcher`` is compiled in this process or on disk (its first call compiles nothing)."""
    if dispatcher in _CACHED:
        return True
    index = _index_path(dispatcher)
    got = bool(dispatcher.signatures) or index is None or os.path.exists(index)
    if got:
        _CACHED.add(dispatcher)
    return got


def quiet_compiles() -> None:
    """No compile note from this process (a helper process compiling for another one)."""
    global _COMPILE_NOTED
    _COMPILE_NOTED = True


def _say_if_compiling(dispatcher) -> None:
    """One line on stderr when the compiled loop is not in numba's cache: the first call compiles."""
    global _COMPILE_NOTED
    if _COMPILE_NOTED or is_cached(dispatcher):
        return
    index = _index_path(dispatcher)
    _COMPILE_NOTED = True
    sys.stderr.write(
        "arfic: compiling the simulation loop for this version of arfic and numba "
        f"(once per kind of controller and load: 5-30 s; cached in {os.path.dirname(index)})\n"
    )
    sys.stderr.flush()


def _parameters(controller, reference, actuator, sensors, duration, dt, substeps, seed, daq) -> dict:
    """The arguments of a run as plain data (``SimulationResult.parameters``)."""
    from arfic.simulation.config import to_plain

    ctrl: dict = {"type": type(controller).__name__}
    for name, value in vars(controller).items():
        if not name.startswith("_") and (dataclasses.is_dataclass(value) or hasattr(value, "to_dict")):
            ctrl[name] = value.to_dict() if hasattr(value, "to_dict") else to_plain(value)
    return {
        "controller": ctrl,
        "reference": reference.to_dict(),
        "plant": to_plain(actuator.plant),
        "load": actuator.load.to_dict(),
        "disturbance": actuator.disturbance.to_dict(),
        "valve": to_plain(actuator.valve),
        "end_stops": to_plain(actuator.end_stops),
        "daq": to_plain(daq),
        "sensors": sensors.to_dict(),
        "duration": float(duration),
        "dt": float(dt),
        "substeps": int(substeps),
        "seed": int(seed),
    }


def _run_python(controller, load_cls, x, p, load, R, E, sp, noise, k0, n, n_sub, dt, rec, meas, sstate, n_diag, rig):
    """The same loop as :func:`_run_compiled`, calling a Python controller."""
    _, _sense, _ = load_parts(load_cls)
    advance = plant_kernels(load_cls).period_advance
    diag_own = getattr(controller, "diag", None)
    own = isinstance(diag_own, np.ndarray) and diag_own.shape == (n_diag,)
    for k in range(n):
        t = (k0 + k) * dt
        FL = _sense(t, x, p, load, E[k], sp, noise[k], sstate, meas)
        u = float(controller.step(meas.copy(), R[k].copy()))
        if not math.isfinite(u):
            raise ValueError(f"controller {type(controller).__name__} returned u = {u} at t = {t:.6g} s")
        if own:
            diag = diag_own
        else:  # a user's controller: it tracks ẋ_d, no estimates
            diag = np.full(n_diag, np.nan)
            diag[DIAG.xs_dot], diag[DIAG.xs_ddot], diag[DIAG.xs_dddot] = R[k]
        _record(rec, k, x, FL, u, meas, diag)
        ev = advance(x, u, E[k], dt, n_sub, p, load, rig)
        if ev == 3:
            if rig[RIG.contact] < 0.0:
                rig[RIG.contact] = k0 + k
            ev = 0
        if ev != 0:
            return k + 1, ev
    return n, 0
