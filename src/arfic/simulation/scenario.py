"""Scenarios: a whole experiment as one TOML file, validated before any work starts.

A scenario file (every key optional; units in brackets).  An empty file is ARFIC holding the
constant ẋ_d = 0.02 m/s of the paper's Figs 9-10 against a constant load command u_L = −2 V, with
F_Ln calibrated ([D12]), ideal sensors, the paper's plant (``tests/simulation/test_defaults.py``)::

    name = "fig09_arfic"
    duration = 20.0            # [s], a whole number of control periods
    control_rate = 1000.0      # [Hz]
    substeps = 2               # RK4 steps per control period
    seed = 0                   # sensor-noise seed

    [plant]                    # the nominal plant: any PlantParams field (SI)
    P_s = 2.1e7
    [plant_scale]              # the true plant = nominal × these factors
    m = 1.3

    [reference]                # desired velocity ẋ_d [m/s]
    kind = "constant"          # constant | sine | steps | trapezoid | table
    value = 0.02               # constant: value [m/s]
                               # sine: offset, amplitude [m/s], frequency [Hz], phase [rad] (Fig 5's)
                               # steps/table: times [s], values [m/s]
                               # (table: interpolation = "linear"|"previous");
                               # trapezoid: peak [m/s], start, ramp, hold [s]
    [load]
    kind = "cylinder"          # cylinder | spring_damper | force | none
    u_L = -2.0                 # cylinder: a number [V] or {times, values, interpolation}
                               # spring_damper: stiffness [N/m], damping [N*s/m], contact_position [m]
                               # force: force = a number [N] or {times, values, interpolation}
    [disturbance]              # lumped force f(t) of Eq 1 [N]: value, or times/values/interpolation

    [controller]
    kind = "arfic"             # open_loop | pi | arc | drc | arfic | fixed_impedance
    u_max = 10.0               # [V]
    u_safe = 0.0               # output after a fault [V]
    [controller.model]         # the controller's model: overrides of [plant] (not of the true plant)
    [controller.params]        # ARCParams (arc, drc, arfic, fixed_impedance) or PIParams (pi)
    [controller.impedance]     # ImpedanceParams (arfic, fixed_impedance); F_Ln = "calibrate" or [N]
    [controller.schedule]      # open_loop: times [s], values [V], interpolation

    [calibration]              # the nominal load force "measured in advance" ([D12])
    duration = 8.0             # [s] an ARC run at the reference velocity and the first load command
    window = 1.0               # [s] F_Ln = mean measured F_L over the last `window`
    start_at_nominal_force = false   # start the load chamber at F_Ln/A3 (steady state)

    [valve]                    # ServoValve ([D25]): kind = "ideal" | "second_order"; frequency [Hz],
                               # damping, saturation [V]
    [end_stops]                # EndStops: kind = "event" (the run ends) | "contact"; stiffness [N/m], damping [N*s/m]
    [daq]                      # DAQ: delay [control periods], whole or fractional (0: none)

    [sensors]                  # SensorParams: profile = "ideal" | "realistic", …
    [[faults]]                 # a fault injected into a measured channel (at most 16; not in the calibration run):
    channel = "v"              # x_p | v | P1 | P2 | F_L
    kind = "spike"             # spike (value replaces) | stuck | offset (value added) | dropout (NaN) | noise (σ)
    time = 5.0                 # [s]; duration = 0.0 [s] (0 = one control period); value [SI unit of the channel]
    [metrics]
    settle_time = 1.0          # [s] metrics leave out t < settle_time
    band = 0.1                 # regular force band, fraction of F_Ln
    force_reference = "auto"   # "auto" (the controller's F_Ln, else calibrated), "calibrate", "none" or [N]

:func:`load_scenario` parses and validates; :meth:`Scenario.run` simulates;
:meth:`Scenario.resolved` gives the scenario with every default filled in
(and the calibrated F_Ln as a number), which reproduces the run exactly.
"""

from __future__ import annotations

import collections.abc
import contextlib
import math
import dataclasses
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from arfic.control import ARCParams, ImpedanceParams, make_controller
from arfic.control.arc import ARC
from arfic.control.base import CompiledController
from arfic.core.errors import ConfigError, ConfigNote
from arfic.plant.dynamics import Actuator
from arfic.plant.loads import PrescribedForce, ThrottlingCylinder
from arfic.plant.params import UNITS as PLANT_UNITS
from arfic.plant.params import PlantParams
from arfic.plant.rig import DAQ, EndStops, ServoValve
from arfic.plant.sensors import MAX_FAULTS, Fault, SensorParams
from arfic.core.registry import CONTROLLERS
from arfic.core.schedule import Schedule
from arfic.simulation.config import build, to_plain
from arfic.simulation.metrics import MetricsAccumulator, compute_metrics
from arfic.simulation.parsing import (
    _check_keys,
    _has_impedance,
    _kind,
    _load,
    _number,
    _reference,
    _schedule,
    _table,
    controller_keys,
)
from arfic.simulation.references import Sine
from arfic.simulation.result import SimulationResult
from arfic.simulation.simulate import (
    COLUMNS,
    MAX_PERIODS,
    compile_loop,
    compile_parts,
    compiled_loop,
    is_cached,
    quiet_compiles,
    simulate,
    simulate_chunks,
    step_limit,
    step_refusal,
    whole_periods,
)

#: Largest trend of the calibrated force over its window, as a fraction of its mean: half the ±10 %
#: regular band of the impedance rule.  Fig 9's calibration (8 s, 1 s window) drifts by 3e-6
#: (ideal sensors) to 6e-4 (realistic, perturbed plant); every shipped scenario by at most 1.6e-3.
CALIBRATION_DRIFT = 0.05

TOP_KEYS = {
    "name",
    "description",
    "duration",
    "control_rate",
    "substeps",
    "seed",
    "plant",
    "plant_scale",
    "reference",
    "load",
    "disturbance",
    "controller",
    "calibration",
    "sensors",
    "metrics",
    "faults",
    "valve",
    "end_stops",
    "daq",
}


@dataclass(frozen=True)
class Calibration:
    """How the nominal load force F_Ln is "measured in advance" ([D12]).

    Attributes
    ----------
    duration : float
        Length of the calibration run, s: ARC at the scenario's reference, the
        load held at its first command.
    window : float
        F_Ln is the mean measured load force over the last ``window`` s.
    start_at_nominal_force : bool
        Start the experiment with the load chamber at F_Ln/A3 (steady state),
        as a rig that has been running at the nominal load.
    """

    duration: float = 8.0
    window: float = 1.0
    start_at_nominal_force: bool = False

    def __post_init__(self) -> None:
        _number("calibration.duration", self.duration, "s", positive=True)
        _number("calibration.window", self.window, "s", positive=True)
        if self.window > self.duration:
            raise ConfigError(
                "calibration.window", self.window, "s", f"at most calibration.duration = {self.duration} s"
            )


def _trend(t: np.ndarray, y: np.ndarray) -> float:
    """Slope of the least-squares line through ``(t, y)`` [unit of y / s], in plain floats (no LAPACK)."""
    tm, ym = math.fsum(t) / len(t), math.fsum(y) / len(y)
    dt = t - tm
    return math.fsum(dt * (y - ym)) / math.fsum(dt * dt)


@dataclass(frozen=True)
class MetricsSpec:
    """Evaluation window and force band of the metrics (see :func:`compute_metrics`)."""

    settle_time: float = 1.0
    band: float = 0.10
    force_reference: str | float = "auto"

    def __post_init__(self) -> None:
        _number("metrics.settle_time", self.settle_time, "s", nonneg=True)
        if not (0 <= _number("metrics.band", self.band, "") < 1):
            raise ConfigError("metrics.band", self.band, "", "a fraction in [0, 1)")
        fr = self.force_reference
        if isinstance(fr, str):
            if fr not in ("auto", "calibrate", "none"):
                raise ConfigError("metrics.force_reference", fr, "N", "'auto', 'calibrate', 'none' or a number")
        else:
            _number("metrics.force_reference", fr, "N")


#: Calibrated F_Ln [N] (or the ConfigError) by everything the calibration run reads (:meth:`calibrate_nominal_force`).
_CALIBRATIONS: dict = {}
_SHARED: list = [None]  # the folder of share_calibrations()


def share_calibrations(folder: str | Path | None) -> None:
    """This process's calibrations also go to and come from ``folder``, which the processes of one
    machine share (a sweep's workers): a calibration input is then run once per machine, by the first
    process that needs it, while the others wait for its file (an exclusive lock per input).  None: off.
    Where locks or the folder are unavailable, each process calibrates for itself."""
    _SHARED[0] = None if folder is None else Path(folder)


def _shared_calibration(key: tuple, run):
    """``run()`` (F_Ln or the ConfigError) once per ``key`` among the processes of :func:`share_calibrations`."""
    folder = _SHARED[0]
    if folder is None:
        return run()
    import hashlib
    import json

    from arfic.io.files import atomic_write_text

    name = hashlib.sha256(repr(key).encode()).hexdigest()[:40]
    path = folder / f"{name}.json"
    try:
        import fcntl

        folder.mkdir(parents=True, exist_ok=True)
        with open(folder / f"{name}.lock", "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
            if path.exists():
                got = json.loads(path.read_text(encoding="utf-8"))
                if "F_Ln" in got:
                    return float.fromhex(got["F_Ln"])
                return ConfigError(got["field"], got["value"], got["unit"], got["allowed"])
            got = run()
            if isinstance(got, ConfigError):
                value = got.value if isinstance(got.value, (str, int, float, bool)) or got.value is None else None
                if value is None and got.value is not None:
                    return got  # a value JSON cannot hold exactly: this process's own
                text = {"field": got.field, "value": value, "unit": got.unit, "allowed": got.allowed}
            else:
                text = {"F_Ln": float(got).hex()}
            atomic_write_text(path, json.dumps(text), durable=False)  # a cache of this sweep's processes
            return got
    except (ImportError, OSError, ValueError, KeyError):
        return run()


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see the module docstring for the file format)."""

    name: str
    duration: float
    dt: float
    substeps: int
    seed: int
    plant: PlantParams
    true_plant: PlantParams
    plant_scale: dict[str, float]
    reference: Any
    load: Any
    disturbance: Schedule
    controller_kind: str
    controller_args: dict[str, Any]
    F_Ln_calibrate: bool
    calibration: Calibration
    sensors: SensorParams
    metrics: MetricsSpec
    description: str = ""
    source: dict = field(default_factory=dict, compare=False)
    valve: ServoValve = field(default_factory=ServoValve)
    end_stops: EndStops = field(default_factory=EndStops)
    daq: DAQ = field(default_factory=DAQ)

    # Building -------------------------------------------------------------------
    def actuator(self, plant: PlantParams | None = None, load=None) -> Actuator:
        return Actuator(
            plant=self.true_plant if plant is None else plant,
            load=self.load if load is None else load,
            disturbance=self.disturbance,
            valve=self.valve,
            end_stops=self.end_stops,
        )

    def calibrate_nominal_force(self, check: bool = True) -> float:
        """F_Ln [N]: mean measured F_L at the reference velocity with the first load command.

        The sensors are the scenario's without its ``[[faults]]`` (their times are the experiment's).
        With ``check`` (all but the sweep's 20-period warm-up), a window in which the valve was
        saturated for more than half the samples (F_Ln would be the drive's stall force) or the
        force not steady (:data:`CALIBRATION_DRIFT`) is a ConfigError on ``calibration``.
        """
        load = self.load
        if isinstance(load, ThrottlingCylinder):
            load = ThrottlingCylinder(Schedule.constant(load.u_L.values[0], name="load.u_L"))
        elif isinstance(load, PrescribedForce):
            load = PrescribedForce(Schedule.constant(load.force.values[0], name="load.force"))
        args = {k: v for k, v in self.controller_args.items() if k in ("model", "u_max", "u_safe")}
        params = self.controller_args.get("params")
        ctrl = ARC(params=params if isinstance(params, ARCParams) else ARCParams(), dt=self.dt, **args)
        sensors = dataclasses.replace(self.sensors, faults=()) if self.sensors.faults else self.sensors
        act = self.actuator(load=load)
        # everything the run and the checks below read: scenarios that differ only after the calibration
        # (a sweep's impedance or metrics points, a tuning's seeds) share one calibration per process
        key = (
            ctrl.params.tobytes(),
            ctrl.initial_state.tobytes(),
            self.reference.pack().tobytes(),
            *(a.tobytes() for a in act.packed),
            act.initial_state().tobytes(),
            repr(sensors),
            self.seed if sensors.profile != "ideal" else None,  # ideal sensors draw no noise: any seed
            self.dt,
            self.substeps,
            self.calibration.duration,
            self.calibration.window,
            check,
            self.daq.delay,
        )
        if key not in _CALIBRATIONS:
            if len(_CALIBRATIONS) >= 1024:
                _CALIBRATIONS.clear()

            def run():
                try:
                    return self._calibrate(ctrl, act, sensors, check)
                except ConfigError as e:
                    return e

            _CALIBRATIONS[key] = _shared_calibration(key, run)
        got = _CALIBRATIONS[key]
        if isinstance(got, ConfigError):
            raise ConfigError(got.field, got.value, got.unit, got.allowed)
        return got

    def _calibrate(self, ctrl, act, sensors, check: bool) -> float:
        """:meth:`calibrate_nominal_force`'s run of ``ctrl`` on ``act`` and its checks."""
        try:
            res = simulate(
                ctrl,
                self.reference,
                actuator=act,
                duration=self.calibration.duration,
                dt=self.dt,
                substeps=self.substeps,
                sensors=sensors,
                seed=self.seed,
                daq=self.daq,
            )
        except ConfigError as e:
            raise ConfigError(f"calibration.{e.field}", e.value, e.unit, e.allowed) from None
        if not res.completed:
            raise ConfigError(
                "calibration",
                "ARC run at the reference, first load command",
                "",
                "a calibration of the nominal load force F_Ln that completes, but it ended early: "
                f"{res.message}; check the plant, load and reference, or give F_Ln in newtons",
            )
        n = max(1, int(round(self.calibration.window / self.dt)))
        F, w = res["meas_F_L"][-n:], self.calibration.window
        F_Ln = math.fsum(F) / len(F)  # a correctly rounded sum: the same bytes on every CPU ([D22])
        if not check:
            return F_Ln
        give = (
            "give F_Ln in newtons (controller.impedance.F_Ln, metrics.force_reference), "
            "or a reference velocity and load at which the force settles"
        )
        u_max = float(self.controller_args.get("u_max", 10.0))
        saturated = float(np.mean(np.abs(res["u"][-n:]) >= 0.99 * u_max))
        if saturated > 0.5:
            raise ConfigError(
                "calibration",
                f"F_Ln = {F_Ln:.6g} N",
                "",
                (
                    f"a calibration run in which the valve is not saturated: |u| was within 1 % of u_max = "
                    f"{u_max:g} V for {saturated:.0%} of the last {w:g} s, so the force is what the drive can push "
                    f"at its limit, not the load's at the reference; {give}"
                ),
            )
        drift = _trend(res["t"][-n:], F) * w if n > 2 else 0.0  # N: least-squares trend
        if abs(drift) > CALIBRATION_DRIFT * abs(F_Ln):
            raise ConfigError(
                "calibration",
                f"F_Ln = {F_Ln:.6g} N",
                "",
                (
                    f"a steady force over the last {w:g} s: it moved by {drift:+.3g} N ({drift / abs(F_Ln):+.0%} of "
                    f"its mean; at most {CALIBRATION_DRIFT:.0%}); lengthen calibration.duration, or {give}"
                ),
            )
        return F_Ln

    def resolve(self, check: bool = True) -> "Scenario":
        """The scenario with F_Ln calibrated where asked, the start state and force reference set.

        ``check``: refuse a calibration that measures no nominal force (:meth:`calibrate_nominal_force`)
        where the file asks for it (F_Ln, start_at_nominal_force or force_reference = "calibrate"); the
        implicit "auto" reference of the metrics is not checked (a sine reference has no steady force).

        ``metrics.force_reference = "auto"`` is the impedance controller's F_Ln,
        else the calibrated force for a load cylinder, else none.
        """
        fr = self.metrics.force_reference
        auto_cal = (
            fr == "auto" and not _has_impedance(self.controller_kind) and isinstance(self.load, ThrottlingCylinder)
        )
        asked = self.F_Ln_calibrate or self.calibration.start_at_nominal_force or fr == "calibrate"
        F = None
        if asked or auto_cal:
            with compiled_aside(self):
                F = self.calibrate_nominal_force(check and asked)
        args = dict(self.controller_args)
        if self.F_Ln_calibrate:
            args["impedance"] = dataclasses.replace(args["impedance"], F_Ln=F)
        true_plant, plant = self.true_plant, self.plant
        if self.calibration.start_at_nominal_force and isinstance(self.load, ThrottlingCylinder):
            true_plant = true_plant.replace(P_L_init=F / true_plant.A3)
            plant = plant.replace(P_L_init=F / plant.A3)
        if fr == "auto":
            fr = args["impedance"].F_Ln if _has_impedance(self.controller_kind) else F
        elif fr == "calibrate":
            fr = F
        return dataclasses.replace(
            self,
            controller_args=args,
            F_Ln_calibrate=False,
            true_plant=true_plant,
            plant=plant,
            metrics=dataclasses.replace(self.metrics, force_reference="none" if fr is None else fr),
            calibration=dataclasses.replace(self.calibration, start_at_nominal_force=False)
            if self.calibration.start_at_nominal_force
            else self.calibration,
        )

    def make_controller(self) -> CompiledController:
        if self.F_Ln_calibrate:
            raise RuntimeError("resolve() the scenario first: F_Ln is still to be calibrated")
        return make_controller(self.controller_kind, dt=self.dt, **self.controller_args)

    def run(self, sink=None, *, resolved: "Scenario | None" = None) -> tuple[SimulationResult, dict]:
        """Resolve, simulate and evaluate: ``(result, metrics)``.

        With ``sink`` the run is streamed (:func:`~arfic.simulation.simulate.simulate_chunks`:
        ``sink(k0, rec)`` per chunk, the result without signals) and the metrics
        are accumulated from every period on the way.  ``resolved`` reuses a
        :meth:`resolve` already done.
        """
        sc = self.resolve() if resolved is None else resolved
        fr = sc.metrics.force_reference
        spec = dict(
            settle_time=sc.metrics.settle_time,
            band=sc.metrics.band,
            force_reference=None if fr == "none" else float(fr),
            u_limit=float(sc.controller_args.get("u_max", 10.0)),
        )
        kw = dict(
            actuator=sc.actuator(),
            duration=sc.duration,
            dt=sc.dt,
            substeps=sc.substeps,
            sensors=sc.sensors,
            seed=sc.seed,
            metadata=sc.resolved(),
            daq=sc.daq,
        )
        if sink is None:
            res = simulate(sc.make_controller(), sc.reference, **kw)
            metrics = compute_metrics(res, **spec)
        else:
            acc = MetricsAccumulator(sc.dt, **spec)

            def both(k0, rec):
                acc.add(dict(zip(COLUMNS, rec)))
                sink(k0, rec)

            res = simulate_chunks(sc.make_controller(), sc.reference, both, **kw)
            metrics = acc.result(res.event, res.event_time)
        metrics = {"scenario": sc.name, "controller": sc.controller_kind, "sensors": sc.sensors.profile, **metrics}
        return res, metrics

    # Writing --------------------------------------------------------------------
    def resolved(self) -> dict:
        """The scenario as plain data with every default filled in."""
        ctrl: dict[str, Any] = {"kind": self.controller_kind}
        for k, v in self.controller_args.items():
            if k == "model":
                plant = to_plain(self.plant)
                diff = {f: val for f, val in to_plain(v).items() if plant.get(f) != val}
                ctrl["model"] = diff
            elif k == "schedule":
                ctrl["schedule"] = v.to_dict()
            else:
                ctrl[k] = to_plain(v)
        if self.F_Ln_calibrate:
            ctrl["impedance"]["F_Ln"] = "calibrate"
        out = {
            "name": self.name,
            "description": self.description,
            "duration": self.duration,
            "control_rate": 1.0 / self.dt,
            "substeps": self.substeps,
            "seed": self.seed,
            "plant": to_plain(self.plant),
            "plant_scale": dict(self.plant_scale),
            "reference": self.reference.to_dict(),
            "load": self.load.to_dict(),
            "disturbance": self.disturbance.to_dict(),
            "controller": ctrl,
            "calibration": to_plain(self.calibration),
            "sensors": self.sensors.to_dict(),
            **({"faults": self.sensors.faults_to_list()} if self.sensors.faults else {}),
            "metrics": to_plain(self.metrics),
            "valve": to_plain(self.valve),
            "end_stops": to_plain(self.end_stops),
            "daq": to_plain(self.daq),
        }
        if isinstance(self.load, PrescribedForce) and self.source.get("load", {}).get("kind") == "none":
            out["load"] = {"kind": "none"}
        return out


#: Tables built by :func:`_built`, by class, place and contents (bounded: cleared when full).
_BUILT: dict = {}
#: Controller arguments (kind, dt, arguments) a controller was built from without error in this process.
_VALID_CONTROLLERS: set = set()


def _frozen_key(v: Any) -> Any:
    """``v`` (plain TOML data) as a hashable key that tells 1, 1.0 and True apart; TypeError if it cannot."""
    t = type(v)
    if t in (float, int, str, bool) or v is None:
        return (t, v)
    if t is dict or isinstance(v, collections.abc.Mapping):
        return ("{}", tuple((k, _frozen_key(x)) for k, x in v.items()))
    if t is list or t is tuple:
        return (t.__name__, tuple(_frozen_key(x) for x in v))
    hash(v)
    return (t, v)


def _built(cls: type, data: Any, path: str, units: Mapping[str, str] | None = None, **fixed: Any) -> Any:
    """:func:`~arfic.simulation.config.build`, once per process for each frozen table's contents: a sweep's
    points share every table but those they vary, so a worker validates each once ([D33])."""
    if not getattr(getattr(cls, "__dataclass_params__", None), "frozen", False):
        return build(cls, data, path, units, **fixed)
    try:
        key = (cls, path, _frozen_key(data), _frozen_key(units), _frozen_key(fixed))
    except TypeError:  # something that is not plain data: built every time
        return build(cls, data, path, units, **fixed)
    got = _BUILT.get(key)
    if got is None:
        if len(_BUILT) >= 512:
            _BUILT.clear()
        got = _BUILT[key] = build(cls, data, path, units, **fixed)
    return got


def parse_scenario(data: Mapping[str, Any], name: str = "scenario") -> Scenario:
    """Validate a scenario given as a mapping (a parsed TOML file)."""
    _check_keys("", data, TOP_KEYS)
    duration = _number("duration", data.get("duration", 20.0), "s", positive=True)
    rate = _number("control_rate", data.get("control_rate", 1000.0), "Hz", positive=True)
    substeps = data.get("substeps", 2)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or not 1 <= substeps <= 1000:
        raise ConfigError("substeps", substeps, "", "an integer in [1, 1000]")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("seed", seed, "", "an integer >= 0")
    dt = 1.0 / rate
    if duration * rate > MAX_PERIODS:  # first: a whole number of 1e308 s periods overflows
        raise ConfigError(
            "duration",
            duration,
            "s",
            f"at most {MAX_PERIODS:.0e} control periods (duration × control_rate; here {duration * rate:.3g})",
        )
    whole_periods("duration", duration, dt, " = 1/control_rate")

    plant = _built(PlantParams, data.get("plant"), "plant", PLANT_UNITS)
    scale_tbl = data.get("plant_scale", {})
    _check_keys(
        "plant_scale", scale_tbl, {f.name for f in dataclasses.fields(PlantParams) if f.type in ("float", float)}
    )
    scale = {k: _number(f"plant_scale.{k}", v, "", positive=True) for k, v in scale_tbl.items()}
    try:
        true_plant = plant.scaled(**scale)
    except ConfigError as e:
        raise ConfigError(
            f"plant_scale.{e.field.split('.')[-1]}",
            scale.get(e.field.split(".")[-1], e.value),
            "",
            f"a factor that keeps the plant valid ({e})",
        ) from None

    reference = _reference(data.get("reference", {}))
    if isinstance(reference, Sine) and not reference.frequency < 0.5 * rate:  # sampled, it would alias
        raise ConfigError(
            "reference.frequency",
            reference.frequency,
            "Hz",
            f"below the Nyquist frequency {0.5 * rate:g} Hz of the control rate",
        )
    load = _load(data.get("load", {}))
    dist_tbl = data.get("disturbance")
    if dist_tbl is None or dist_tbl == {}:
        disturbance = Schedule.constant(0.0, name="disturbance")
    elif isinstance(dist_tbl, Mapping) and "value" in dist_tbl:
        _check_keys("disturbance", dist_tbl, {"value"})
        disturbance = _schedule("disturbance", dist_tbl["value"], "N")
    else:
        disturbance = _schedule("disturbance", dist_tbl, "N")

    ctrl = dict(_table("controller", data.get("controller", {})))
    kind = _kind("controller.kind", ctrl.pop("kind", "arfic"))
    if kind not in CONTROLLERS:
        raise ConfigError("controller.kind", kind, "", f"one of {sorted(CONTROLLERS)}")
    keys = controller_keys(kind)
    # One file runs under any compatible kind: a [controller] key of another kind that does not apply
    # to this one is ignored with a note (an ARFIC file as ARC drops [controller.impedance]);
    # ARCParams are shared by arc, drc, arfic and fixed_impedance, not by pi or open_loop.
    any_kind = set().union(*(controller_keys(k) for k in CONTROLLERS))
    _check_keys("controller", ctrl, any_kind)
    for key in sorted(set(ctrl) - set(keys)):
        warnings.warn(
            f"{name}: controller.{key} does not apply to controller.kind = '{kind}': ignored", ConfigNote, stacklevel=2
        )
        del ctrl[key]
    args: dict[str, Any] = {}
    F_cal = False
    for key, hint in keys.items():
        if key in ("u_max", "u_safe"):
            if key in ctrl:
                args[key] = _number(f"controller.{key}", ctrl[key], "V", positive=key == "u_max")
        elif key == "model":
            args["model"] = _built(
                PlantParams,
                {**to_plain(plant), **_table("controller.model", ctrl.get("model", {}))},
                "controller.model",
            )
        elif hint is Schedule:
            args[key] = _schedule(f"controller.{key}", ctrl.get(key, 0.0), "V")
        elif hint is ImpedanceParams:
            imp = dict(_table("controller.impedance", ctrl.get("impedance", {})))
            F_cal = imp.get("F_Ln", "calibrate") == "calibrate"
            if F_cal:
                imp.pop("F_Ln", None)
            args["impedance"] = _built(ImpedanceParams, imp, "controller.impedance")
        elif dataclasses.is_dataclass(hint):
            args[key] = _built(hint, ctrl.get(key), f"controller.{key}")
        elif key in ctrl:
            args[key] = ctrl[key]
    faults = data.get("faults", [])
    if not isinstance(faults, list) or not all(isinstance(f, Mapping) for f in faults):
        raise ConfigError("faults", faults, "", "a list of [[faults]] tables (channel, kind, time, duration, value)")
    if len(faults) > MAX_FAULTS:
        raise ConfigError("faults", len(faults), "", f"at most {MAX_FAULTS} [[faults]] tables")
    fault_objs = tuple(_built(Fault, f, f"faults[{i}]") for i, f in enumerate(faults))
    sensors = _built(SensorParams, data.get("sensors"), "sensors", faults=fault_objs)
    sensors.pack(dt)  # validates the velocity filter against the control rate
    params = args.get("params")
    if isinstance(params, ARCParams) and "sensor_noise" not in _table("controller.params", ctrl.get("params", {})):
        # the robust law's observers are designed for the declared sensors (ARCParams.sensor_noise)
        args["params"] = dataclasses.replace(params, sensor_noise=sensors.noise_sigmas())
    cal = _built(Calibration, data.get("calibration"), "calibration")
    if F_cal:
        whole_periods("calibration.duration", cal.duration, dt, " = 1/control_rate")
    metrics = _built(MetricsSpec, data.get("metrics"), "metrics", {"settle_time": "s", "force_reference": "N"})
    valve = _built(ServoValve, data.get("valve"), "valve")
    end_stops = _built(EndStops, data.get("end_stops"), "end_stops")
    daq = _built(DAQ, data.get("daq"), "daq")
    if metrics.settle_time >= duration:
        raise ConfigError("metrics.settle_time", metrics.settle_time, "s", f"shorter than duration = {duration} s")
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise ConfigError(key, data[key], "", "a string")
    sc = Scenario(
        name=str(data.get("name", name)),
        description=str(data.get("description", "")),
        duration=duration,
        dt=dt,
        substeps=substeps,
        seed=seed,
        plant=plant,
        true_plant=true_plant,
        plant_scale=scale,
        reference=reference,
        load=load,
        disturbance=disturbance,
        controller_kind=kind,
        controller_args=args,
        F_Ln_calibrate=F_cal,
        calibration=cal,
        sensors=sensors,
        metrics=metrics,
        source=dict(data),
        valve=valve,
        end_stops=end_stops,
        daq=daq,
    )
    _check_forces(sc)
    _check_step(sc, data, rate)
    try:
        key = (kind, dt, _frozen_key(args))
    except TypeError:  # an argument that is not hashable: validated every time
        key = None
    if key is None or key not in _VALID_CONTROLLERS:
        try:
            make_controller(kind, dt=dt, **args)  # validates the combination
        except ConfigError as e:
            if e.field.startswith("controller."):
                raise
            raise ConfigError(f"controller.{e.field}", e.value, e.unit, e.allowed) from None  # a keyword: u_safe
        if key is not None:
            if len(_VALID_CONTROLLERS) >= 512:
                _VALID_CONTROLLERS.clear()
            _VALID_CONTROLLERS.add(key)
    return sc


def _check_forces(sc: Scenario) -> None:
    """Refuse an external force [N] (a prescribed load force, the disturbance) beyond the largest the
    load-force measurement accepts as plausible, 3·P_s·max(A1, A3) (:mod:`arfic.control.plausibility`); or a contact
    position [m] more than a stroke beyond either end (the compiled loop met 1e308 N as 0/0)."""
    p = sc.true_plant
    F_max = 3.0 * p.P_s * max(p.A1, p.A3)
    why = f"within ±3·P_s·max(A1, A3) = ±{F_max:.4g} N, the plausible range of a measured load force"
    for path, sched in (("load.force", getattr(sc.load, "force", None)), ("disturbance", sc.disturbance)):
        if sched is None:
            continue
        for i, f in enumerate(sched.values):
            if abs(f) > F_max:
                where = path if len(sched.values) == 1 else f"{path}.values[{i}]"
                raise ConfigError(where, f, "N", why)
    x_c = getattr(sc.load, "contact_position", None)
    if x_c is not None and not p.x_min - p.stroke <= x_c <= p.x_max + p.stroke:
        raise ConfigError(
            "load.contact_position",
            x_c,
            "m",
            f"within [{p.x_min - p.stroke:g}, {p.x_max + p.stroke:g}] m (at most a stroke beyond either end)",
        )


def _check_step(sc: Scenario, data: Mapping[str, Any], rate: float) -> None:
    """Refuse a control rate [Hz] and substeps whose RK4 step the plant's fastest linear mode makes
    unstable (:func:`~arfic.simulation.simulate.step_limit`), naming the setting the file gives."""
    need, mode, limit = step_limit(sc.actuator(), sc.dt)
    if sc.substeps >= need:
        return
    h = sc.dt / sc.substeps
    if "substeps" in data or "control_rate" not in data:
        raise ConfigError(
            "substeps", sc.substeps, "", step_refusal(need, mode, limit, h, f" at control_rate = {rate:g} Hz")
        )
    raise ConfigError(
        "control_rate",
        rate,
        "Hz",
        f"at least {abs(mode.rate) / (limit * sc.substeps):.4g} Hz "
        f"at substeps = {sc.substeps}, or substeps {step_refusal(need, mode, limit, h)}",
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read (bounded: :func:`arfic.io.bounded.read_toml`) and validate a scenario TOML file."""
    from arfic.io.bounded import read_toml

    return parse_scenario(read_toml(path), name=Path(path).stem)


def _compile_loop_of(data: dict) -> None:
    """(In a helper process) compile or load the loop of the scenario ``data``, F_Ln given."""
    quiet_compiles()
    sc = parse_scenario(data, name="compile")
    compile_loop(sc.make_controller(), sc.actuator(), sc.sensors, sc.dt, sc.substeps)


@contextlib.contextmanager
def compiled_aside(sc: Scenario, force: bool = False):
    """While the body runs (the F_Ln calibration, an ARC loop), compile ``sc``'s own loop in a helper process.

    Only when that loop differs from ARC's and is not in numba's disk cache (``force``: even
    then): a cold first run then compiles its two loops on two cores at once, about halving the
    wait.  The helper is joined on exit; whatever becomes of it, this process then loads the
    loop from the cache or compiles it itself.  Yields the helper process, or None.
    """
    proc = None
    try:
        cls = CONTROLLERS[sc.controller_kind]
        aside = cls.kernel is not ARC.kernel and (force or not is_cached(compiled_loop(cls.kernel, type(sc.load))))
        if aside and (os.cpu_count() or 1) > 1:
            data = sc.resolved()
            imp = data["controller"].get("impedance")
            if isinstance(imp, dict):
                imp["F_Ln"] = float(sc.plant.P_s * sc.plant.A3 * 0.1)  # any force: only the types matter
            import multiprocessing  # only on a cold cache: not part of every start-up
            import sys
            import threading

            from arfic.core.cache import numba_threads_started

            # fork: the helper starts with all of arfic imported, about 0.6 s sooner than a spawned one;
            # not with other threads running or numba's threading layer started (neither survives a fork)
            fork = (
                "fork" in multiprocessing.get_all_start_methods()
                and threading.active_count() == 1
                and not numba_threads_started()
            )
            if fork:
                sys.stdout.flush()  # else the child would write this process's buffered output again
                sys.stderr.flush()
                # numba's typing and lowering registries loaded here, once for both processes, rather than by
                # each one's first compile after the fork (7 of 7 alternating cold Fig 9 runs were faster so,
                # median 11.9 -> 10.5 s; the two processes page-faulted less as they compiled side by side)
                from numba.core.registry import cpu_target

                cpu_target.typing_context.refresh()
                cpu_target.target_context.refresh()
            ctx = multiprocessing.get_context("fork" if fork else "spawn")
            proc = ctx.Process(target=_compile_loop_of, args=(data,), daemon=True)
            proc.start()
    except Exception:  # noqa: BLE001 - only a head start: the run compiles its loop itself if this fails
        proc = None
    try:
        if proc is not None:
            # meanwhile this process compiles first what the helper's loop shares with ARC's (ARC's step
            # holds the observers and the ARC core; the plant's RK4): the helper then loads them from
            # the cache instead of compiling them a second time
            compile_parts(ARC(dt=sc.dt), sc.actuator(), sc.dt, sc.substeps)
        yield proc
    finally:
        if proc is not None:
            proc.join()
