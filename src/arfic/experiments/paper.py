"""Reproduce the paper's experiments (Sec. 6) from the scenario files in ``scenarios/paper``.

The experiments are the shipped TOML files; this module only loops over them and varies what
the paper could not: the sensors and the true plant.

* A file whose controller is ``arc`` (``fig05_arc_sine``) is the ARC-alone experiment of
  Figs 5–8.  It runs on every sensor profile × plant.
* A file whose controller is ``arfic`` (``fig09_arfic`` … ``fig12_arfic``) is a comparison of
  Figs 9–12: it runs as written, and again with ``controller.kind = "arc"`` (same model and
  gains, no impedance layer).  The ARC run starts from the same calibrated steady state and its
  force deviation is measured against the *same* calibrated F_Ln as the ARFIC run's.

Variations (:data:`SENSOR_PROFILES` × :data:`PLANTS`):

* sensors ``ideal`` (true states) and ``realistic`` (quantised, noisy position; velocity
  estimated from position; noisy pressures — :class:`arfic.plant.sensors.SensorParams`);
* plant ``nominal`` (the controller's model is the true plant) and ``perturbed``: the true plant
  is the nominal one scaled by :data:`PERTURBED_SCALE` — 30 % heavier, 30 % more viscous
  damping and Coulomb friction, 30 % softer oil (β_e × 0.7) — every change in the direction
  that makes the plant slower and harder to drive, while the controller keeps the nominal model
  (θ̂ starts at the nominal 1/m and β_e, so adaptation has something to do).

F_Ln is calibrated per variant (sensors and true plant), as "measured in advance" on that rig.

:func:`reproduce` writes into ``out``: ``figNN.png``/``.svg`` (Figs 2, 3, 5–12, the fuzzy
surfaces, and for Figs 9–12 also ``figNN_ideal`` and ``figNN_perturbed``), ``metrics.csv``,
``metrics.md`` and a self-contained ``report.html`` with the verdict on each claim of Sec. 6.
"""

from __future__ import annotations

import copy
import math
import re
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from arfic.simulation.result import SimulationResult
from arfic.report.files import format_cell
from arfic.simulation.scenario import Scenario, parse_scenario

SENSOR_PROFILES = ("ideal", "realistic")
PERTURBED_SCALE: dict[str, float] = {"m": 1.3, "b": 1.3, "F_fc0": 1.3, "beta_e": 0.7}
PLANTS: dict[str, dict[str, float]] = {"nominal": {}, "perturbed": PERTURBED_SCALE}

#: Durations of ``quick=True`` (tests): the run, the calibration and its averaging window, s.
QUICK_DURATION = 2.0
QUICK_CALIBRATION = (1.0, 0.5)
QUICK_SETTLE = 0.2

#: Columns of metrics.csv / metrics.md, in order (SI units).
COLUMNS = [
    "experiment", "figure", "controller", "sensors", "plant", "event",
    "rms_velocity_error", "max_velocity_error", "rms_velocity_error_vs_xd", "max_velocity_error_vs_xd",
    "force_reference", "force_min", "force_max", "peak_force_deviation", "force_dev_peak_signed",
    "force_out_of_band_s",
    "u_min", "u_max", "saturated_s",
    "theta1_min", "theta1_max", "theta2_min", "theta2_max", "theta3_min", "theta3_max", "theta_in_bounds",
    "xs_correction_max", "xs_shift_peak", "xs_roughness", "xs_dev_in_band_max", "x_p_max", "stroke_margin",
]
UNITS = {
    "rms_velocity_error": "m/s", "max_velocity_error": "m/s", "rms_velocity_error_vs_xd": "m/s",
    "max_velocity_error_vs_xd": "m/s", "force_reference": "N", "force_min": "N", "force_max": "N",
    "peak_force_deviation": "N", "force_dev_peak_signed": "N", "force_out_of_band_s": "s", "u_min": "V", "u_max": "V", "saturated_s": "s",
    "theta1_min": "1/kg", "theta1_max": "1/kg", "theta2_min": "N/kg", "theta2_max": "N/kg",
    "theta3_min": "Pa", "theta3_max": "Pa", "xs_correction_max": "m/s", "xs_shift_peak": "m/s", "xs_roughness": "m/s",
    "xs_dev_in_band_max": "m/s", "x_p_max": "m", "stroke_margin": "m",
}


def default_scenario_dir() -> Path:
    """The shipped paper scenarios (package data; ``scenarios/paper`` in the repository links here)."""
    return Path(__file__).resolve().parent / "scenarios"


@dataclass
class Experiment:
    """One shipped scenario file."""

    name: str
    figure: int
    kind: str  # "arc" (Figs 5–8) or "comparison" (Figs 9–12)
    data: dict
    path: Path


@dataclass
class Run:
    """One simulated variant of an experiment."""

    experiment: str
    figure: int
    controller: str
    sensors: str
    plant: str
    scenario: Scenario  # resolved
    result: SimulationResult
    metrics: dict = field(default_factory=dict)

    @property
    def key(self) -> tuple[str, str, str, str]:
        return (self.experiment, self.controller, self.sensors, self.plant)


def load_experiments(directory: str | Path | None = None) -> list[Experiment]:
    """Every ``figNN_*.toml`` in ``directory`` (default :func:`default_scenario_dir`), validated."""
    d = Path(directory) if directory is not None else default_scenario_dir()
    out = []
    for p in sorted(d.glob("*.toml")):
        data = tomllib.loads(p.read_text(encoding="utf-8"))
        sc = parse_scenario(data, name=p.stem)  # validates
        m = re.match(r"fig(\d+)", sc.name)
        if not m:
            raise ValueError(f"{p}: scenario name {sc.name!r} must start with figNN")
        kind = {"arc": "arc", "arfic": "comparison"}.get(sc.controller_kind)
        if kind is None:
            raise ValueError(f"{p}: controller.kind must be 'arc' (Figs 5-8) or 'arfic' (Figs 9-12)")
        out.append(Experiment(sc.name, int(m.group(1)), kind, data, p))
    if not out:
        raise FileNotFoundError(f"no scenario files in {d}")
    return out


# Variants ----------------------------------------------------------------------------------
def _quick(data: dict) -> dict:
    """Shorter durations (tests): the run, the load schedule's times and the calibration."""
    d = copy.deepcopy(data)
    old = float(d.get("duration", 20.0))
    d["duration"] = min(old, QUICK_DURATION)
    f = d["duration"] / old
    u_L = d.get("load", {}).get("u_L")
    if isinstance(u_L, dict) and "times" in u_L:
        u_L["times"] = [t * f for t in u_L["times"]]
    cal = d.setdefault("calibration", {})
    cal["duration"], cal["window"] = QUICK_CALIBRATION
    d.setdefault("metrics", {})["settle_time"] = min(d.get("metrics", {}).get("settle_time", 1.0), QUICK_SETTLE)
    return d


def variant(data: dict, *, sensors: str, plant: str, quick: bool = False) -> dict:
    """The scenario ``data`` with the sensor profile and the true plant of a variant."""
    d = _quick(data) if quick else copy.deepcopy(data)
    d["sensors"] = {**d.get("sensors", {}), "profile": sensors}
    scale = {**d.get("plant_scale", {})}
    for k, v in PLANTS[plant].items():
        scale[k] = scale.get(k, 1.0) * v
    if scale:
        d["plant_scale"] = scale
    return d


def arc_counterpart(data: dict, resolved_arfic: Scenario) -> dict:
    """The ARC run of a comparison: same gains and model, no impedance layer, same start state
    and force reference (the ARFIC run's calibrated F_Ln)."""
    d = copy.deepcopy(data)
    ctrl = {k: v for k, v in d.get("controller", {}).items() if k != "impedance"}
    ctrl["kind"] = "arc"
    d["controller"] = ctrl
    F_Ln = float(resolved_arfic.controller_args["impedance"].F_Ln)
    d.setdefault("calibration", {})["start_at_nominal_force"] = False
    if resolved_arfic.true_plant.P_L_init is not None:
        d.setdefault("plant", {})["P_L_init"] = float(resolved_arfic.true_plant.P_L_init)
    d.setdefault("metrics", {})["force_reference"] = F_Ln
    return d


def _run(sc: Scenario) -> tuple[Scenario, SimulationResult, dict]:
    rs = sc.resolve()
    res, m = rs.run()  # a resolved scenario does not calibrate again
    return rs, res, m


def extra_metrics(rs: Scenario, res: SimulationResult, base: dict) -> dict:
    """Metrics the paper's claims need beyond :func:`compute_metrics` (SI units)."""
    t = res.t
    settle = rs.metrics.settle_time
    w = t >= settle - 1e-12
    if not np.any(w):
        w = np.ones_like(t, dtype=bool)
    out: dict[str, Any] = {}
    params = rs.controller_args.get("params")
    u_max = float(rs.controller_args.get("u_max", 10.0))
    out["saturated_s"] = float(np.count_nonzero(np.abs(res["u"]) >= u_max * (1 - 1e-9)) * res.dt)
    ok = True
    for i in range(3):
        th = res[f"theta{i + 1}"]
        lo, hi = float(np.nanmin(th)), float(np.nanmax(th))
        out[f"theta{i + 1}_min"], out[f"theta{i + 1}_max"] = lo, hi
        if params is not None:
            ok &= bool(params.theta_min[i] <= lo and hi <= params.theta_max[i])
    out["theta_in_bounds"] = ok
    xd, xs = res["xd_dot"], res["xs_dot"]
    corr = xd - xs
    out["xs_correction_max"] = float(np.max(np.abs(corr)))
    i_pk = int(np.argmax(np.abs(corr)))
    out["xs_shift_peak"] = float(-corr[i_pk]) + 0.0  # signed ẋ_s − ẋ_d of largest magnitude
    # Roughness: RMS of the correction ẋ_d − ẋ_s about its own 50 ms centred moving average
    # (0 for a smooth command; ẋ_d itself is left out, so a sine reference does not count).
    n = max(1, int(round(0.05 / res.dt)))
    if len(corr) > 2 * n:
        k = np.ones(2 * n + 1) / (2 * n + 1)
        sm = np.convolve(corr, k, mode="same")
        inner = slice(n, len(corr) - n)
        out["xs_roughness"] = float(np.sqrt(np.mean((corr[inner] - sm[inner]) ** 2)))
    else:
        out["xs_roughness"] = float("nan")
    # Impedance inside the band: |ẋ_d − ẋ_s| where the measured force has been inside the band
    # for the preceding 0.5 s (the impedance state has then died out, if it acts only beyond).
    fr = base.get("force_reference")
    if fr is not None and math.isfinite(fr):
        band = rs.metrics.band * abs(fr)
        inside = np.abs(res["meas_F_L"] - fr) <= band
        m = max(1, int(round(0.5 / res.dt)))
        c = np.concatenate([[0], np.cumsum(~inside)])
        held = np.zeros_like(inside)
        idx = np.arange(len(inside))
        ok_idx = idx >= m - 1
        held[ok_idx] = (c[idx[ok_idx] + 1] - c[idx[ok_idx] + 1 - m]) == 0
        out["xs_dev_in_band_max"] = float(np.max(np.abs(corr[held]))) if np.any(held) else float("nan")
        dev = res["F_L"][w] - fr
        out["force_dev_peak_signed"] = float(dev[int(np.argmax(np.abs(dev)))])
    else:
        out["xs_dev_in_band_max"] = float("nan")
        out["force_dev_peak_signed"] = float("nan")
    out["x_p_max"] = float(np.max(res["x_p"]))
    out["stroke_margin"] = float(rs.true_plant.x_max - out["x_p_max"])
    return out


def plan(experiments: Iterable[Experiment]) -> list[tuple[Experiment, str, str]]:
    """(experiment, sensors, plant) for every variant."""
    return [(e, s, p) for e in experiments for p in PLANTS for s in SENSOR_PROFILES]


def run_variant(exp: Experiment, sensors: str, plant: str, quick: bool = False) -> list[Run]:
    """The runs of one variant: one (ARC experiment) or two (ARFIC and its ARC counterpart)."""
    d = variant(exp.data, sensors=sensors, plant=plant, quick=quick)
    runs = []
    rs, res, m = _run(parse_scenario(d, name=exp.name))
    runs.append(Run(exp.name, exp.figure, rs.controller_kind, sensors, plant, rs, res, m))
    if exp.kind == "comparison":
        d2 = arc_counterpart(d, rs)
        rs2, res2, m2 = _run(parse_scenario(d2, name=exp.name))
        runs.append(Run(exp.name, exp.figure, "arc", sensors, plant, rs2, res2, m2))
    for r in runs:
        r.metrics = {**r.metrics, **extra_metrics(r.scenario, r.result, r.metrics),
                     "experiment": r.experiment, "figure": r.figure, "plant": plant}
    return runs


def run_all(experiments: list[Experiment], quick: bool = False, progress: bool = False) -> list[Run]:
    from tqdm.auto import tqdm

    jobs = plan(experiments)
    runs: list[Run] = []
    with tqdm(total=len(jobs), desc="simulating", unit="variant", disable=not progress) as bar:
        for e, s, p in jobs:
            bar.set_postfix_str(f"{e.name} {s} {p}")
            runs.extend(run_variant(e, s, p, quick=quick))
            bar.update()
    return runs


# Tables -------------------------------------------------------------------------------------
def metrics_rows(runs: list[Run]) -> list[dict]:
    return [{c: r.metrics.get(c) for c in COLUMNS} for r in runs]



def rows_to_csv(rows: list[dict]) -> str:
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([format_cell(r[c]) for c in COLUMNS])
    return buf.getvalue()


MD_COLUMNS = ["experiment", "controller", "sensors", "plant", "rms_velocity_error", "max_velocity_error",
              "force_min", "force_max", "peak_force_deviation", "force_out_of_band_s", "u_min", "u_max",
              "event"]


def _head(c: str) -> str:
    return f"{c} [{UNITS[c]}]" if c in UNITS else c


def rows_to_markdown(rows: list[dict], columns: list[str] = COLUMNS) -> str:
    def cell(v):
        if isinstance(v, float) and math.isfinite(v):
            return f"{v:.4g}"
        return format_cell(v)

    lines = ["| " + " | ".join(_head(c) for c in columns) + " |",
             "|" + "|".join("---" for _ in columns) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(cell(r[c]) for c in columns) + " |")
    return "\n".join(lines) + "\n"


# Entry point --------------------------------------------------------------------------------
def _jobs(jobs: int | None) -> int:
    """Worker processes for drawing: 2 where ``fork`` exists (the runs are shared, not pickled), else 1."""
    import multiprocessing as mp
    import os

    if "fork" not in mp.get_all_start_methods():
        return 1
    n = jobs if jobs is not None else min(2, os.cpu_count() or 1)
    return max(1, int(n))


def _numba_threads_started() -> bool:
    """Whether numba's parallel threading layer runs in this process: a forked child must not use it
    then (the layers are not fork-safe), so the fuzzy surfaces (a parallel kernel) stay here."""
    try:
        from numba.np.ufunc import parallel

        return bool(getattr(parallel, "_is_initialized", True))
    except Exception:  # unknown numba layout: be safe
        return True


WORKER_TIMEOUT = 120.0  # s, per figure; then it is drawn in this process instead

# Specs a forked worker draws: set before the fork, so the child inherits them (closures over the
# runs cannot be pickled, and pickling the time series would cost more than drawing them).
_FORK_SPECS: list = []


def _render_index(i: int, out: str, formats: tuple[str, ...]):
    from arfic.report import figures

    spec = _FORK_SPECS[i]
    paths, png = figures.render(spec, Path(out), formats)
    return spec.stem, (paths, png)


def _start(specs: list, out: Path, formats: tuple[str, ...]):
    """Fork one worker drawing ``specs``; returns (executor, futures)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    global _FORK_SPECS
    _FORK_SPECS = list(specs)
    ex = ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("fork"))
    futs = [ex.submit(_render_index, i, str(out), formats) for i in range(len(specs))]
    return ex, futs


def _render_all(specs: list, out: Path, formats: tuple[str, ...], jobs: int, early=None):
    """Yield ``(stem, (paths, png))`` for every spec, in order; with ``jobs > 1`` a forked worker
    draws every other figure while this process draws the rest.  ``early`` = (executor, futures)
    already drawing the first specs."""
    from arfic.report import figures

    n_early = 0
    pending = []
    if early is not None:
        ex0, futs0 = early
        n_early = len(futs0)
        pending.append(ex0)
    rest = specs[n_early:]
    mine, theirs = rest, []
    ex = None
    if jobs > 1 and len(rest) > 1:
        theirs, mine = rest[1::2], rest[0::2]
        try:
            ex, futs = _start(theirs, out, formats)
            pending.append(ex)
        except (OSError, ValueError):
            theirs, mine, ex = [], rest, None
    failed = []

    def collect(fut, spec):
        """A worker's figure, or drawn here if the worker died or hung (never lose a figure to the pool)."""
        try:
            return fut.result(timeout=WORKER_TIMEOUT)
        except Exception:  # BrokenProcessPool, a timeout, or an error inside the worker: redo it here
            failed.append(spec.stem)
            return spec.stem, figures.render(spec, out, formats)

    try:
        if early is not None:
            for f, spec in zip(futs0, specs[:n_early]):
                yield collect(f, spec)
        pairs = list(zip(futs, theirs)) if ex is not None else []
        it_theirs = iter(pairs)
        for k, spec in enumerate(mine):
            yield spec.stem, figures.render(spec, out, formats)
            if k < len(pairs):
                yield collect(*next(it_theirs))
        for f, spec in it_theirs:
            yield collect(f, spec)
    finally:
        for e in pending:
            if failed:  # a hung worker would block shutdown: end the processes this pool started
                for proc in list(getattr(e, "_processes", {}).values()):
                    proc.kill()
            e.shutdown(wait=not failed, cancel_futures=True)


def reproduce(out: Path, quick: bool = False, progress: bool = True, scenario_dir: str | Path | None = None,
              formats: tuple[str, ...] = ("png", "svg"), jobs: int | None = None) -> dict:
    """Run every experiment of ``scenario_dir`` and write figures, metrics and report into ``out``.

    The simulations run in this process (each takes tens of ms once compiled; a pool would only
    compile the simulator twice).  Drawing is the larger cost: with ``jobs = 2`` (default where the
    ``fork`` start method exists) a forked worker draws half of the figures, and the fuzzy figures
    while the simulator compiles.

    Returns a summary: ``{"runs": [...metrics rows], "claims": [...], "files": [...], "wall_s": ...}``.
    """
    from tqdm.auto import tqdm

    from arfic.experiments.claims import evaluate_claims
    from arfic.report import figures
    from arfic.report.files import atomic_write_text
    from arfic.report.html import render_report

    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    experiments = load_experiments(scenario_dir)
    jobs = _jobs(jobs)
    # The fuzzy figures need no simulation: a forked worker draws them while the simulator compiles.
    fuzzy_specs = figures.fuzzy_specs()
    fuzzy_futures = _start(fuzzy_specs, out, formats) if jobs > 1 and not _numba_threads_started() else None
    runs = run_all(experiments, quick=quick, progress=progress)
    rows = metrics_rows(runs)
    files = [atomic_write_text(out / "metrics.csv", rows_to_csv(rows)),
             atomic_write_text(out / "metrics.md", rows_to_markdown(rows))]
    claims = evaluate_claims(runs)
    specs = fuzzy_specs + figures.figure_specs(experiments, runs, fuzzy=False)
    pngs: dict[str, bytes] = {}
    with tqdm(total=len(specs), desc="figures", unit="fig", disable=not progress) as bar:
        for stem, (written, png) in _render_all(specs, out, formats, jobs, early=fuzzy_futures):
            bar.set_postfix_str(stem)
            files.extend(written)
            pngs[stem] = png
            bar.update()
    html = render_report(experiments=experiments, runs=runs, rows=rows, claims=claims, specs=specs, pngs=pngs,
                         quick=quick, perturbed_scale=PERTURBED_SCALE,
                         md_table=rows_to_markdown(rows, MD_COLUMNS), wall_s=time.perf_counter() - t0)
    files.append(atomic_write_text(out / "report.html", html))
    return {"runs": rows, "claims": claims, "files": [str(f) for f in files], "wall_s": time.perf_counter() - t0}
