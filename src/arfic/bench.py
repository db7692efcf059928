"""``arfic bench``: arfic against what a user would pick instead, side by side in one run.

Every figure is a median over repeats, and every comparison is a ratio of
figures measured in the same run on the same machine (shared machines are
noisy: compare ratios across machines, not absolute times).

1. **Closed loop** (``closed_loop``): the Fig 9 ARFIC scenario (0.02 m/s, load
   command −1 → −0.7 → −1 V, F_Ln calibrated) on arfic's compiled fast path,
   against the same plant model and controller written the way a user would
   with scipy: a Python loop over the 1 ms control periods calling
   ``controller.step`` and then ``solve_ivp(lambda t, x: rhs(t, x, u, act),
   (t_k, t_k + dt), x, method="LSODA")`` with default tolerances.  Both are
   scored by the maximum velocity error against the same loop integrated with
   Radau at rtol 1e-10 (atol 1e-12 m, 1e-12 m/s, 1e-3 Pa).  The scipy loops
   are slow (about a millisecond per period), so "full" runs them over the
   whole 20 s but "tiny" over a short horizon (``reference_horizon_s``) whose
   wall time is extrapolated linearly to the duration (time only, never the
   error); the errors of all three are taken over that common horizon.
2. **Controller step from Python** (``controller_step_us``): PI, ARC and
   ARFIC ``step`` called with the measurements and references recorded in the
   Fig 9 closed loop (slowly varying, realistic), each call timed with
   ``time.perf_counter_ns`` after a warm-up; p50/p99/p99.9 in µs.
3. **Fuzzy evaluation** (``fuzzy``): the paper's system (Tables 1–2, the
   membership functions of [D17] exactly as
   :func:`arfic.fuzzy.paper_impedance_system` builds them) in arfic, in
   scikit-fuzzy (``skfuzzy.control.ControlSystemSimulation`` on 1001-point
   universes, cache off) and in simpful (1000 subdivisions, its default);
   single-point latency from Python and the maximum error on a grid of inputs
   against an exact centroid computed here (independently of arfic's kernel)
   from the piecewise-linear aggregate's breakpoints.
4. **Sweeps** (``sweep``): Monte Carlo sweeps of the Fig 9 scenario on all
   cores against ``--jobs 1``, first-result latencies, a cold numba cache, Dask
   (:mod:`arfic.sweep.bench`).
5. **Soak** (``soak``): the hour-long acceptance runs of ``scenarios/soak_1h_arc.toml`` and
   ``scenarios/soak_1h_arfic.toml`` (:mod:`arfic.experiments.soak`): no estimate touches a
   projection bound, the RMS error of the last five minutes is at most 1.2× that of the first
   five after settling, |u| < u_max, no fault, no stroke end ("tiny": 70 s of each).

``size="tiny"`` only checks that everything runs (seconds, not minutes).
"""

from __future__ import annotations

import gc
import math
import os
import platform
import statistics
import time
import warnings
from typing import Any, Callable

import numpy as np

from arfic.experiments.paper import shortened_fig09 as _fig09
from arfic.fuzzy.reference import membership, rule_activations

#: Per size: closed-loop duration and repeats, scipy horizon, controller calls,
#: fuzzy grid, fuzzy latency calls (the sweep's sizes: :data:`arfic.sweep.bench.SIZES`).
SIZES: dict[str, dict[str, Any]] = {
    "full": dict(duration=20.0, repeats=7, horizon=20.0, scipy_repeats=3, ctrl_passes=5, ctrl_repeats=3,
                 fuzzy_grid=61, fuzzy_sk_grid=21, fuzzy_sp_grid=11, fuzzy_calls=2000, fuzzy_sk_calls=100,
                 fuzzy_repeats=3),
    "tiny": dict(duration=1.0, repeats=3, horizon=0.03, scipy_repeats=1, ctrl_passes=1, ctrl_repeats=1,
                 fuzzy_grid=5, fuzzy_sk_grid=3, fuzzy_sp_grid=2, fuzzy_calls=200, fuzzy_sk_calls=5, fuzzy_repeats=1),
}

TARGETS = {
    "realtime_factor": 1000.0,
    "speedup_vs_solve_ivp": 50.0,
    "arfic_step_p50_us": 10.0,
    "arfic_step_p99_us": 30.0,
    "fuzzy_speedup_vs_skfuzzy": 1000.0,
    "fuzzy_max_error": 1e-12,
    "fuzzy_njit_us": 2.0,
    "fuzzy_python_us": 20.0,
    "fuzzy_batch_10k_ms": 10.0,
}


def _median(xs) -> float:
    return float(statistics.median(xs))


def _timed(f: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = f()
    return time.perf_counter() - t0, out


# --------------------------------------------------------------------------- machine
def machine_info() -> dict[str, Any]:
    """Cores, CPU model, Python and library versions."""
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    versions = {}
    from importlib.metadata import PackageNotFoundError, version

    for mod, dist in (("arfic", "arfic"), ("numpy", "numpy"), ("scipy", "scipy"), ("numba", "numba"),
                      ("skfuzzy", "scikit-fuzzy"), ("simpful", "simpful"), ("networkx", "networkx")):
        try:
            versions[mod] = version(dist)
        except PackageNotFoundError:
            versions[mod] = None
    return {"cores": cores, "cpu_count": os.cpu_count(), "cpu_model": cpu or "unknown",
            "platform": platform.platform(), "python": platform.python_version(), "versions": versions}


# --------------------------------------------------------------------------- closed loop
def _scipy_loop(sc, controller, horizon: float, method: str, **kw) -> tuple[float, np.ndarray]:
    """The closed loop as a user would write it with solve_ivp: returns (wall s, v at each t_k)."""
    from scipy.integrate import solve_ivp

    from arfic.plant.dynamics import rhs
    from arfic.simulation.references import reference_eval

    act = sc.actuator()
    _ = act.packed
    dt = sc.dt
    n = int(round(horizon / dt))
    A3 = sc.true_plant.A3
    ref = sc.reference.pack()
    v = np.empty(n)
    t0 = time.perf_counter()
    controller.reset()
    x = np.array(act.initial_state(), dtype=float)
    r = np.zeros(3)
    for k in range(n):
        t = k * dt
        reference_eval(ref, t, r)
        v[k] = x[1]
        u = controller.step(np.array([t, x[0], x[1], x[2], x[3], A3 * x[4]]), r)
        sol = solve_ivp(lambda tt, xx: rhs(tt, xx, u, act), (t, t + dt), x, method=method, **kw)
        if not sol.success:
            raise RuntimeError(f"solve_ivp ({method}) failed at t = {t:.6g} s: {sol.message}")
        x = sol.y[:, -1]
    return time.perf_counter() - t0, v


def bench_closed_loop(cfg: dict, progress: Callable[[str], None]) -> tuple[dict[str, Any], Any, Any]:
    from arfic.simulation.scenario import parse_scenario
    from arfic.simulation.simulate import simulate

    base = _fig09(cfg["duration"])
    progress("closed loop: calibrating F_Ln (ARC run, not timed)")
    sc = parse_scenario(base, name="fig09_arfic").resolve()
    act = sc.actuator()

    ctrl_build_s, ctrl = _timed(sc.make_controller)

    def run_arfic():  # simulate() resets the controller
        return simulate(ctrl, sc.reference, actuator=act, duration=sc.duration, dt=sc.dt,
                        substeps=sc.substeps, sensors=sc.sensors, seed=sc.seed)

    progress("closed loop: arfic fast path")
    res = run_arfic()  # warm-up: compilation / cache load
    walls: list[float] = []

    def time_arfic(k: int) -> None:
        for _ in range(k):
            walls.append(_timed(run_arfic)[0])

    time_arfic(cfg["repeats"])
    if not res.completed:
        raise RuntimeError(f"the Fig 9 run ended early: {res.message}")
    # the compiled loop alone (no packing, allocation or copying of the signals): splits the wrapper cost
    from arfic.control.base import N_DIAG, N_MEAS
    from arfic.plant.sensors import N_SENSOR_STATE
    from arfic.simulation.simulate import compiled_loop, prepare_run

    n_all = int(round(sc.duration / sc.dt))
    args = prepare_run(sc.reference, act, sc.sensors, n_all, sc.dt, sc.seed)

    loop = compiled_loop(type(ctrl).kernel, type(act.load))

    def run_core():
        ctrl.reset()
        p_, load_, R_, E_, sp_, noise_, rec_ = args
        loop(act.initial_state(), p_, load_, R_, E_, sp_, noise_, ctrl.params,
             ctrl.state, ctrl.fuzzy, 0, n_all, int(sc.substeps), sc.dt, rec_,
             np.zeros(N_MEAS), np.zeros(N_DIAG), np.zeros(N_SENSOR_STATE))

    run_core()
    core_walls = [_timed(run_core)[0] for _ in range(cfg["repeats"])]
    horizon = min(cfg["horizon"], sc.duration)
    n_h = int(round(horizon / sc.dt))

    progress("closed loop: warming up the scipy loops (imports, first calls; not timed)")
    atol = np.array([1e-12, 1e-12, 1e-3, 1e-3, 1e-3])
    _scipy_loop(sc, sc.make_controller(), 5 * sc.dt, "LSODA")
    _scipy_loop(sc, sc.make_controller(), 5 * sc.dt, "Radau", rtol=1e-10, atol=atol)
    progress(f"closed loop: solve_ivp LSODA loop over {horizon:g} s, {cfg['scipy_repeats']} repeats")
    lsoda_walls, v_lsoda = [], None
    for _ in range(cfg["scipy_repeats"]):
        # arfic repeats interleaved with the scipy ones, so that both medians see the same machine load
        w, v_lsoda = _scipy_loop(sc, sc.make_controller(), horizon, "LSODA")
        lsoda_walls.append(w)
        time_arfic(cfg["repeats"])
    progress(f"closed loop: Radau rtol 1e-10 reference over {horizon:g} s")
    radau_wall, v_ref = _scipy_loop(sc, sc.make_controller(), horizon, "Radau", rtol=1e-10, atol=atol)

    wall = _median(walls)
    v_arfic = res["v"][:n_h]
    err_arfic = float(np.max(np.abs(v_arfic - v_ref)))
    err_lsoda = float(np.max(np.abs(v_lsoda - v_ref)))
    lsoda_wall_h = _median(lsoda_walls)
    lsoda_wall_full = lsoda_wall_h * sc.duration / horizon
    return {
        "scenario": "fig09_arfic",
        "duration_s": sc.duration,
        "substeps": sc.substeps,
        "dt_s": sc.dt,
        "repeats": len(walls),
        "wall_s": wall,
        "wall_s_all": walls,
        "controller_construction_s": ctrl_build_s,
        "compiled_loop_wall_s": _median(core_walls),
        "compiled_loop_us_per_period": _median(core_walls) / n_all * 1e6,
        "realtime_factor": sc.duration / wall,
        "us_per_period": wall / (sc.duration / sc.dt) * 1e6,
        "solve_ivp_method": "LSODA (default rtol 1e-3, atol 1e-6)",
        "solve_ivp_horizon_s": horizon,
        "solve_ivp_wall_s_horizon": lsoda_wall_h,
        "solve_ivp_wall_s_all": lsoda_walls,
        "solve_ivp_wall_s_extrapolated": lsoda_wall_full,
        "solve_ivp_us_per_period": lsoda_wall_h / n_h * 1e6,
        "solve_ivp_realtime_factor": horizon / lsoda_wall_h,
        "speedup_vs_solve_ivp": lsoda_wall_full / wall,
        "reference": "Radau rtol 1e-10, atol [1e-12 m, 1e-12 m/s, 1e-3 Pa x3], same loop",
        "reference_horizon_s": horizon,
        "reference_wall_s": radau_wall,
        "error_horizon_s": horizon,
        "max_velocity_error": err_arfic,
        "solve_ivp_max_velocity_error": err_lsoda,
        "max_velocity_error_at_s": float(np.argmax(np.abs(v_arfic - v_ref)) * sc.dt),
        "solve_ivp_max_velocity_error_at_s": float(np.argmax(np.abs(v_lsoda - v_ref)) * sc.dt),
        "extrapolated": horizon < sc.duration,
        "note": (f"arfic, solve_ivp and Radau all timed and compared over the full {sc.duration:g} s"
                 if horizon >= sc.duration else
                 f"arfic timed over the full {sc.duration:g} s; solve_ivp timed over {horizon:g} s and its "
                 f"time extrapolated x{sc.duration / horizon:g}; all errors over the first {horizon:g} s "
                 "against Radau"),
    }, res, sc


# --------------------------------------------------------------------------- controller step
def _step_controllers(sc):
    from arfic.control import ARC, PIVelocity

    args = {k: v for k, v in sc.controller_args.items() if k in ("model", "u_max", "u_safe")}
    return {"pid": PIVelocity(dt=sc.dt, **args), "arc": ARC(dt=sc.dt, **args), "arfic": sc.make_controller()}


def bench_controller_step(cfg: dict, res, sc, progress: Callable[[str], None]) -> dict[str, Any]:
    from arfic.control.base import N_MEAS, N_REF

    n = len(res.t)
    meas = np.empty((n, N_MEAS))
    meas[:, 0] = res.t
    for i, name in enumerate(("x_p", "v", "P1", "P2", "F_L")):
        meas[:, 1 + i] = res["meas_" + name]
    ref = np.stack([res["xd_dot"], res["xd_ddot"], res["xd_dddot"]], axis=1)
    rows_m = [np.ascontiguousarray(meas[k]) for k in range(n)]
    rows_r = [np.ascontiguousarray(ref[k]) for k in range(n)]
    assert rows_m[0].shape == (N_MEAS,) and rows_r[0].shape == (N_REF,)
    out: dict[str, Any] = {}
    ctrls = _step_controllers(sc)
    pc = time.perf_counter_ns
    for name, c in ctrls.items():
        progress(f"controller step: {name}")
        step = c.step
        c.reset()
        for k in range(min(n, 2000)):  # warm-up
            step(rows_m[k], rows_r[k])
        stats = {"p50": [], "p99": [], "p999": [], "mean": [], "max": []}
        for _ in range(cfg["ctrl_repeats"]):
            ns = np.empty(n * cfg["ctrl_passes"], dtype=np.int64)
            j = 0
            for _p in range(cfg["ctrl_passes"]):
                c.reset()
                for k in range(n):
                    m, r = rows_m[k], rows_r[k]
                    t0 = pc()
                    step(m, r)
                    ns[j] = pc() - t0
                    j += 1
            us = ns / 1000.0
            stats["p50"].append(float(np.percentile(us, 50)))
            stats["p99"].append(float(np.percentile(us, 99)))
            stats["p999"].append(float(np.percentile(us, 99.9)))
            stats["mean"].append(float(us.mean()))
            stats["max"].append(float(us.max()))
        out[name] = {k: _median(v) for k, v in stats.items()}
        out[name]["calls"] = int(n * cfg["ctrl_passes"] * cfg["ctrl_repeats"])
    # overhead of the timer itself and of an empty Python call, for scale
    ns = np.empty(20000, dtype=np.int64)
    for i in range(ns.size):
        t0 = pc()
        ns[i] = pc() - t0
    out["timer_overhead_p50_us"] = float(np.percentile(ns, 50) / 1000.0)
    # the same ARFIC kernel called directly (no argument checks), to split the wrapper cost
    from arfic.control.shell import step_for

    c = ctrls["arfic"]
    c.reset()
    kern, P, S, F, D = step_for(type(c).kernel), c.params, c.state, c.fuzzy, c.diag
    ns = np.empty(n, dtype=np.int64)
    for k in range(n):
        m, r = rows_m[k], rows_r[k]
        t0 = pc()
        kern(P, S, F, m, r, D)
        ns[k] = pc() - t0
    out["arfic_kernel_direct_p50_us"] = float(np.percentile(ns / 1000.0, 50))
    return out


# --------------------------------------------------------------------------- fuzzy
def exact_centroid(system, xs) -> list[float]:
    """Exact centroids of a min/max Mamdani system with trapezoidal terms (min implication).

    The aggregate is the upper envelope of the clipped trapezoids: piecewise
    linear with corners only at the pieces' end points and at intersections of
    two pieces' lines.  Between consecutive corners it is linear, so ∫μ and
    ∫xμ are exact there.  Shares no code with arfic's kernel.
    """
    if system.implication != "min":
        raise NotImplementedError("exact_centroid: min implication only")
    res = []
    for k, (out, act) in enumerate(zip(system.outputs, rule_activations(system, xs))):
        lo, hi = out.universe
        shapes = [mf.vertices for mf in out.terms.values()]
        pts = [lo, hi]
        lines = []  # (slope, intercept)
        for h, (a, b, c, d) in zip(act, shapes):
            if h <= 0:
                continue
            xl = a + h * (b - a)
            xr = d - h * (d - c)
            pts += [a, b, c, d, xl, xr]
            if b > a:
                s = 1.0 / (b - a)
                lines.append((s, -a * s))
            if d > c:
                s = -1.0 / (d - c)
                lines.append((s, -d * s))
            lines.append((0.0, h))
        for i in range(len(lines)):
            for j in range(i + 1, len(lines)):
                (s1, c1), (s2, c2) = lines[i], lines[j]
                if s1 != s2:
                    pts.append((c2 - c1) / (s1 - s2))
        p = np.unique(np.clip(np.array(pts, dtype=float), lo, hi))

        def f(x):
            y = np.zeros_like(x)
            for h, abcd in zip(act, shapes):
                if h > 0:
                    y = np.maximum(y, np.minimum(h, membership(x, abcd)))
            return y

        a, b = p[:-1], p[1:]
        # one-sided limits: evaluate just inside each cell (vertical edges at the universe ends)
        ya, yb = f(a), f(b)
        w = b - a
        area = np.sum(0.5 * w * (ya + yb))
        moment = np.sum(w * (ya * (2 * a + b) + yb * (a + 2 * b)) / 6.0)
        res.append(float(moment / area) if area > 0 else out.fallback_value)
    return res


def build_skfuzzy_functional(system, n_points: int = 1001):
    """The same system with scikit-fuzzy's functional API (interp_membership, fmin/fmax, defuzz).

    Used when ``skfuzzy.control`` cannot be imported (it needs networkx, which
    scikit-fuzzy 0.5 does not declare).
    """
    import skfuzzy as fuzz

    def mf(u, abcd):
        a, b, c, d = abcd
        return fuzz.trimf(u, [a, b, d]) if b == c else fuzz.trapmf(u, [a, b, c, d])

    ins = []
    for v in system.inputs:
        u = np.linspace(v.universe[0], v.universe[1], n_points)
        ins.append((u, {t: mf(u, m.vertices) for t, m in v.terms.items()}))
    outs = []
    for v in system.outputs:
        u = np.linspace(v.universe[0], v.universe[1], n_points)
        outs.append((u, {t: mf(u, m.vertices) for t, m in v.terms.items()}))

    def evaluate(*xs):
        mus = [{t: fuzz.interp_membership(u, y, x) for t, y in terms.items()} for (u, terms), x in zip(ins, xs)]
        res = []
        for k, (u, terms) in enumerate(outs):
            agg = np.zeros_like(u)
            for r in system.rules:
                t_out = r.then[k]
                if t_out is None:
                    continue
                fire = min(mus[i][t] for i, t in enumerate(r.if_) if t is not None) * r.weight
                agg = np.fmax(agg, np.fmin(fire, terms[t_out]))
            res.append(float(fuzz.defuzz(u, agg, "centroid")))
        return tuple(res)

    return evaluate


def build_skfuzzy(system, n_points: int = 1001):
    """The same system in scikit-fuzzy (``skfuzzy.control``), universes of ``n_points`` samples."""
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    def var(cls, v):
        u = np.linspace(v.universe[0], v.universe[1], n_points)
        obj = cls(u, v.name) if cls is ctrl.Antecedent else cls(u, v.name, defuzzify_method="centroid")
        for t, mf in v.terms.items():
            a, b, c, d = mf.vertices
            obj[t] = fuzz.trimf(u, [a, b, d]) if b == c else fuzz.trapmf(u, [a, b, c, d])
        return obj

    ins = [var(ctrl.Antecedent, v) for v in system.inputs]
    outs = [var(ctrl.Consequent, v) for v in system.outputs]
    rules = []
    for r in system.rules:
        ante = None
        for i, t in enumerate(r.if_):
            if t is None:
                continue
            term = ins[i][t]
            ante = term if ante is None else (ante & term)
        cons = [outs[k][t] for k, t in enumerate(r.then) if t is not None]
        rules.append(ctrl.Rule(ante, cons))
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules), cache=False)
    names_in = [v.name for v in system.inputs]
    names_out = [v.name for v in system.outputs]

    def evaluate(*xs):
        for n, x in zip(names_in, xs):
            sim.input[n] = x
        sim.compute()
        return tuple(float(sim.output[n]) for n in names_out)

    return evaluate


def build_simpful(system, subdivisions: int = 1000):
    """The same system in simpful (Mamdani, centroid on ``subdivisions`` points)."""
    import contextlib
    import io

    import simpful as sf

    with contextlib.redirect_stdout(io.StringIO()):
        FS = sf.FuzzySystem(show_banner=False, verbose=False)
        for v in (*system.inputs, *system.outputs):
            sets = []
            for t, mf in v.terms.items():
                a, b, c, d = mf.vertices
                fn = sf.Triangular_MF(a, b, d) if b == c else sf.Trapezoidal_MF(a, b, c, d)
                sets.append(sf.FuzzySet(function=fn, term=t))
            FS.add_linguistic_variable(v.name, sf.LinguisticVariable(sets, concept=v.name,
                                                                     universe_of_discourse=list(v.universe)))
        rules = []
        for r in system.rules:
            cond = " AND ".join(f"({system.inputs[i].name} IS {t})" for i, t in enumerate(r.if_) if t is not None)
            for k, t in enumerate(r.then):
                if t is not None:
                    rules.append(f"IF {cond} THEN ({system.outputs[k].name} IS {t})")
        FS.add_rules(rules, verbose=False)
    names_in = [v.name for v in system.inputs]
    names_out = [v.name for v in system.outputs]

    def evaluate(*xs):
        for n, x in zip(names_in, xs):
            FS.set_variable(n, x, verbose=False)
        out = FS.Mamdani_inference(names_out, subdivisions=subdivisions, ignore_warnings=True)
        return tuple(float(out[n]) for n in names_out)

    return evaluate


def _latency_us(evaluate, points, repeats: int) -> float:
    """Median over repeats of the per-call median latency [µs], distinct points per call."""
    pc = time.perf_counter_ns
    meds = []
    for _ in range(repeats):
        ns = np.empty(len(points), dtype=np.int64)
        for i, (a, b) in enumerate(points):
            t0 = pc()
            evaluate(a, b)
            ns[i] = pc() - t0
        meds.append(float(np.median(ns)) / 1000.0)
    return _median(meds)


def _max_error(evaluate, grid, exact) -> float:
    worst = 0.0
    for p, want in zip(grid, exact):
        got = evaluate(*p)
        worst = max(worst, max(abs(g - w) for g, w in zip(got, want)))
    return worst


def _njit_eval_loop(blob, x, out):
    """Evaluate every row of ``x`` with the kernel from compiled code (no Python between calls)."""
    from numba import njit

    from arfic.fuzzy import eval_packed_work

    global _NJIT_LOOP
    if _NJIT_LOOP is None:
        @njit
        def loop(blob, x, out):
            xi = np.empty(2)
            oi = np.empty(2)
            work = np.empty(int(blob[7]))  # the scratch the ARFIC controller keeps in its state
            for k in range(x.shape[0]):
                xi[0], xi[1] = x[k, 0], x[k, 1]
                eval_packed_work(blob, xi, oi, work)
                out[0, 0] += oi[0]
        _NJIT_LOOP = loop
    out[0, 0] = 0.0
    _NJIT_LOOP(blob, x, out)


_NJIT_LOOP = None


def bench_fuzzy(cfg: dict, progress: Callable[[str], None]) -> dict[str, Any]:
    from arfic.fuzzy import eval_packed_batch, paper_impedance_system

    system = paper_impedance_system()
    def grid_of(n):
        g = np.linspace(0.0, 1.0, n)
        pts = [(float(a), float(b)) for a in g for b in g]
        return pts, [exact_centroid(system, p) for p in pts]

    progress(f"fuzzy: exact centroids on {cfg['fuzzy_grid']}x{cfg['fuzzy_grid']}, {cfg['fuzzy_sk_grid']}x"
             f"{cfg['fuzzy_sk_grid']} and {cfg['fuzzy_sp_grid']}x{cfg['fuzzy_sp_grid']} grids")
    grid, exact = grid_of(cfg["fuzzy_grid"])
    grid_sk, exact_sk = grid_of(cfg["fuzzy_sk_grid"])
    grid_sp, exact_sp = grid_of(cfg["fuzzy_sp_grid"])
    rng = np.random.default_rng(1)
    pts = [(float(a), float(b)) for a, b in rng.random((cfg["fuzzy_calls"], 2))]

    out: dict[str, Any] = {"grid_points": len(grid), "skfuzzy_grid_points": len(grid_sk),
                           "simpful_grid_points": len(grid_sp), "skfuzzy_universe_points": 1001,
                           "simpful_subdivisions": 1000,
                           "error_unit": "output units (universe [0, 1]); max over both outputs"}
    ev = system.evaluate
    ev(0.3, 0.4)
    progress("fuzzy: arfic")
    out["arfic_us"] = _latency_us(ev, pts, cfg["fuzzy_repeats"])
    out["arfic_max_error"] = _max_error(ev, grid, exact)
    # throughput of the compiled kernel on a batch (per point, no Python in between)
    x = np.ascontiguousarray(np.array(pts))
    yb = np.empty((len(pts), 2))
    fl = np.empty(len(pts), dtype=np.int64)
    blob = system.pack()
    eval_packed_batch(blob, x, yb, fl)
    walls = [_timed(lambda: eval_packed_batch(blob, x, yb, fl))[0] for _ in range(5)]
    out["arfic_kernel_batch_us_per_point"] = _median(walls) / len(pts) * 1e6
    # one evaluation inside compiled code (as in the 1 kHz loop), and a 10 000-point batch from Python
    _njit_eval_loop(blob, x[:2], yb[:1])
    walls = [_timed(lambda: _njit_eval_loop(blob, x, yb))[0] for _ in range(5)]
    out["arfic_njit_us"] = _median(walls) / len(pts) * 1e6
    v10, f10 = rng.random(10_000), rng.random(10_000)
    system.evaluate(v10, f10)
    out["arfic_batch_10k_ms"] = _median([_timed(lambda: system.evaluate(v10, f10))[0] for _ in range(5)]) * 1e3

    progress("fuzzy: scikit-fuzzy")
    try:
        sk = build_skfuzzy(system)
        out["skfuzzy_api"] = "skfuzzy.control.ControlSystemSimulation (cache=False)"
    except ImportError as e:  # skfuzzy.control needs networkx
        sk = build_skfuzzy_functional(system)
        out["skfuzzy_api"] = f"skfuzzy functional API (skfuzzy.control unavailable: {e})"
    with warnings.catch_warnings():  # skfuzzy 0.5 on numpy 2: a DeprecationWarning per call
        warnings.simplefilter("ignore", DeprecationWarning)
        sk(0.3, 0.4)
        out["skfuzzy_us"] = _latency_us(sk, pts[:cfg["fuzzy_sk_calls"]], cfg["fuzzy_repeats"])
        out["skfuzzy_max_error"] = _max_error(sk, grid_sk, exact_sk)
        out["arfic_max_error_on_skfuzzy_grid"] = _max_error(ev, grid_sk, exact_sk)
    out["speedup_vs_skfuzzy"] = out["skfuzzy_us"] / out["arfic_us"]

    try:
        sp = build_simpful(system)
        sp(0.3, 0.4)
        progress("fuzzy: simpful")
        out["simpful_us"] = _latency_us(sp, pts[:cfg["fuzzy_sk_calls"]], cfg["fuzzy_repeats"])
        out["simpful_max_error"] = _max_error(sp, grid_sp, exact_sp)
        out["speedup_vs_simpful"] = out["simpful_us"] / out["arfic_us"]
    except ImportError:  # pragma: no cover - optional
        out["simpful_us"] = None
    return out


# --------------------------------------------------------------------------- driver
def run_benchmarks(size: str = "full", progress: bool = True, only: str | None = None) -> dict[str, Any]:
    """Run every benchmark (``only="sweep"`` or ``"realtime"``: that one alone); returns the nested figures.

    The real-time acceptance runs (:mod:`arfic.rt.bench`) take about 2 minutes and run at ``size="full"``.
    """
    if size not in SIZES:
        from arfic.errors import ConfigError

        raise ConfigError("size", size, "", f"one of {sorted(SIZES)}")
    cfg = SIZES[size]
    t_start = time.perf_counter()

    def say(msg: str) -> None:
        if progress:
            import click

            click.echo(f"[{time.perf_counter() - t_start:7.1f} s] {msg}", err=True)

    out: dict[str, Any] = {"size": size, "machine": machine_info()}
    gc.collect()
    if only is None:
        cl, res, sc = bench_closed_loop(cfg, say)
        out["closed_loop"] = cl
        out["controller_step_us"] = bench_controller_step(cfg, res, sc, say)
        out["fuzzy"] = bench_fuzzy(cfg, say)
    if only in (None, "sweep"):
        from arfic.sweep.bench import bench_sweeps

        out["sweep"] = bench_sweeps(size, say, out["machine"]["cores"])
    if only in (None, "outputs"):
        from arfic.report.bench import bench_outputs

        out["outputs"] = bench_outputs(size, say)
    if only == "realtime" or (only is None and size == "full"):  # tiny: tests/rt runs its own quick variant
        from arfic.rt.bench import bench_realtime

        out["realtime"] = bench_realtime(size, say)
    if only in (None, "soak"):
        from arfic.experiments.soak import bench_soak

        out["soak"] = bench_soak(size, say)
    if only == "analysis" or (only is None and size == "full"):  # tiny: tests/analysis has quick variants
        from arfic.analysis.acceptance import run_all as bench_analysis

        out["analysis"] = bench_analysis(size, say)
    out["targets"] = targets_met(out)
    out["total_wall_s"] = time.perf_counter() - t_start
    return out


def targets_met(r: dict[str, Any]) -> dict[str, dict[str, Any]]:
    from arfic.sweep.bench import targets as sweep_targets

    from arfic.rt.bench import realtime_targets

    from arfic.experiments.soak import targets as soak_targets
    from arfic.report.bench import outputs_targets

    part = {**(sweep_targets(r["sweep"]) if "sweep" in r else {}),
            **(outputs_targets(r["outputs"]) if "outputs" in r else {}),
            **(realtime_targets(r["realtime"]) if "realtime" in r else {}),
            **(soak_targets(r["soak"]) if "soak" in r else {}),
            **({f"analysis.{k}": t for k, t in r["analysis"]["targets"].items()} if "analysis" in r else {})}
    if "closed_loop" not in r:  # only="sweep" or "realtime"
        return part
    cl, st, fz = r["closed_loop"], r["controller_step_us"]["arfic"], r["fuzzy"]
    T = TARGETS
    return {**part,
        "realtime_factor": {"target": f">= {T['realtime_factor']:g}", "value": cl["realtime_factor"],
                            "met": cl["realtime_factor"] >= T["realtime_factor"]},
        "speedup_vs_solve_ivp": {"target": f">= {T['speedup_vs_solve_ivp']:g}x, error <= solve_ivp's",
                                 "value": cl["speedup_vs_solve_ivp"],
                                 "met": cl["speedup_vs_solve_ivp"] >= T["speedup_vs_solve_ivp"]
                                 and cl["max_velocity_error"] <= cl["solve_ivp_max_velocity_error"]},
        "arfic_step_p50_us": {"target": f"<= {T['arfic_step_p50_us']:g} us", "value": st["p50"],
                              "met": st["p50"] <= T["arfic_step_p50_us"]},
        "arfic_step_p99_us": {"target": f"<= {T['arfic_step_p99_us']:g} us", "value": st["p99"],
                              "met": st["p99"] <= T["arfic_step_p99_us"]},
        "fuzzy_speedup_vs_skfuzzy": {"target": f">= {T['fuzzy_speedup_vs_skfuzzy']:g}x",
                                     "value": fz["speedup_vs_skfuzzy"],
                                     "met": fz["speedup_vs_skfuzzy"] >= T["fuzzy_speedup_vs_skfuzzy"]},
        "fuzzy_max_error": {"target": f"<= {T['fuzzy_max_error']:g}", "value": fz["arfic_max_error"],
                            "met": fz["arfic_max_error"] <= T["fuzzy_max_error"]},
        "fuzzy_njit_us": {"target": f"<= {T['fuzzy_njit_us']:g} us", "value": fz["arfic_njit_us"],
                          "met": fz["arfic_njit_us"] <= T["fuzzy_njit_us"]},
        "fuzzy_python_us": {"target": f"<= {T['fuzzy_python_us']:g} us", "value": fz["arfic_us"],
                            "met": fz["arfic_us"] <= T["fuzzy_python_us"]},
        "fuzzy_batch_10k_ms": {"target": f"<= {T['fuzzy_batch_10k_ms']:g} ms", "value": fz["arfic_batch_10k_ms"],
                               "met": fz["arfic_batch_10k_ms"] <= T["fuzzy_batch_10k_ms"]},
    }


def _g(v: Any, spec: str = ".3g") -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return "nan"
    return format(v, spec)


def format_table(results: dict[str, Any]) -> str:
    """A readable table of the figures, with a target / met column."""
    from arfic.sweep.bench import rows as sweep_rows

    r = results
    tg = r.get("targets") or targets_met(r)
    from arfic.rt.bench import format_rows as realtime_rows

    from arfic.experiments.soak import rows as soak_rows
    from arfic.report.bench import format_rows as outputs_rows

    if "closed_loop" not in r:  # only="sweep", "outputs", "realtime" or "soak"
        if "outputs" in r:
            return _render(r, "the outputs benchmark alone", outputs_rows(r["outputs"], tg))
        if "sweep" in r:
            return _render(r, "the sweep benchmark alone", sweep_rows(r["sweep"], tg, _g))
        if "soak" in r:
            return _render(r, "the soak benchmark alone", soak_rows(r["soak"], tg, _g))
        if "analysis" in r:
            from arfic.analysis.acceptance import format_rows as analysis_rows

            return _render(r, "the issue 14 acceptance runs alone", analysis_rows(r["analysis"]))
        return _render(r, "the real-time benchmark alone", realtime_rows(r["realtime"]))
    m, cl, cs, fz, sw = r["machine"], r["closed_loop"], r["controller_step_us"], r["fuzzy"], r["sweep"]

    def met(key: str) -> tuple[str, str]:
        t = tg[key]
        return t["target"], "yes" if t["met"] else "NO"

    rows: list[tuple[str, str, str, str]] = []

    def add(name: str, value: str, target: str = "", ok: str = "") -> None:
        rows.append((name, value, target, ok))

    add(f"closed loop: Fig 9 ARFIC, {cl['duration_s']:g} s, {cl['substeps']} RK4 substeps",
        f"{_g(cl['wall_s'] * 1e3)} ms")
    add("  real-time factor", _g(cl["realtime_factor"], ".0f"), *met("realtime_factor"))
    add("  per control period (simulate / compiled loop alone)",
        f"{_g(cl['us_per_period'])} / {_g(cl.get('compiled_loop_us_per_period'))} us")
    if cl.get("extrapolated", True):
        add(f"  solve_ivp LSODA loop (timed over {cl['solve_ivp_horizon_s']:g} s, extrapolated)",
            f"{_g(cl['solve_ivp_wall_s_extrapolated'])} s")
    else:
        add(f"  solve_ivp LSODA loop, {cl['duration_s']:g} s", f"{_g(cl['solve_ivp_wall_s_extrapolated'])} s")
    add("  Radau rtol 1e-10 reference loop", f"{_g(cl['reference_wall_s'])} s")
    add("  speed-up vs solve_ivp", f"{_g(cl['speedup_vs_solve_ivp'], '.0f')}x", *met("speedup_vs_solve_ivp"))
    add(f"  max |v error| vs Radau ({cl['error_horizon_s']:g} s): arfic",
        f"{_g(cl['max_velocity_error'])} m/s")
    add("                                  solve_ivp", f"{_g(cl['solve_ivp_max_velocity_error'])} m/s")
    add("controller step from Python (p50 / p99 / p99.9)", "")
    for key, label in (("pid", "PI"), ("arc", "ARC"), ("arfic", "ARFIC")):
        s = cs[key]
        tgt, ok = "", ""
        if key == "arfic":
            tgt = f"{tg['arfic_step_p50_us']['target']} / {tg['arfic_step_p99_us']['target']}"
            ok = "yes" if tg["arfic_step_p50_us"]["met"] and tg["arfic_step_p99_us"]["met"] else (
                f"p50 {'yes' if tg['arfic_step_p50_us']['met'] else 'NO'}, "
                f"p99 {'yes' if tg['arfic_step_p99_us']['met'] else 'NO'}")
        add(f"  {label}", f"{_g(s['p50'])} / {_g(s['p99'])} / {_g(s['p999'])} us", tgt, ok)
    add("fuzzy, one point inside compiled code: arfic", f"{_g(fz['arfic_njit_us'])} us", *met("fuzzy_njit_us"))
    add("fuzzy, 10 000-point batch from Python: arfic", f"{_g(fz['arfic_batch_10k_ms'])} ms",
        *met("fuzzy_batch_10k_ms"))
    add("fuzzy, one point from Python: arfic", f"{_g(fz['arfic_us'])} us", *met("fuzzy_python_us"))
    add("                              scikit-fuzzy (1001 pts)", f"{_g(fz['skfuzzy_us'])} us")
    if fz.get("simpful_us") is not None:
        add("                              simpful (1000 subdiv.)", f"{_g(fz['simpful_us'])} us")
    add("  speed-up vs scikit-fuzzy", f"{_g(fz['speedup_vs_skfuzzy'], '.0f')}x", *met("fuzzy_speedup_vs_skfuzzy"))
    add(f"  max error vs exact centroid: arfic ({fz['grid_points']} pts)", _g(fz["arfic_max_error"]),
        *met("fuzzy_max_error"))
    add(f"                               scikit-fuzzy ({fz['skfuzzy_grid_points']} pts)",
        _g(fz["skfuzzy_max_error"]))
    if fz.get("simpful_max_error") is not None:
        add(f"                               simpful ({fz['simpful_grid_points']} pts)",
            _g(fz["simpful_max_error"]))
    rows.extend(sweep_rows(sw, tg, _g))
    if "outputs" in r:
        rows.extend(outputs_rows(r["outputs"], tg))
    if "realtime" in r:
        rows.extend(realtime_rows(r["realtime"]))
    rows.extend(soak_rows(r["soak"], tg, _g))
    if "analysis" in r:
        from arfic.analysis.acceptance import format_rows as analysis_rows

        rows.extend(analysis_rows(r["analysis"]))
    return _render(r, cl["note"], rows)


def _render(r: dict[str, Any], note: str, rows: list) -> str:
    m = r["machine"]
    w = [max(len(row[i]) for row in rows + [("benchmark", "value", "target", "met")]) for i in range(4)]
    line = "  ".join("-" * n for n in w)
    head = "  ".join(h.ljust(n) for h, n in zip(("benchmark", "value", "target", "met"), w))
    body = "\n".join("  ".join(c.ljust(n) for c, n in zip(row, w)).rstrip() for row in rows)
    v = m["versions"]
    mach = (f"machine: {m['cores']} cores, {m['cpu_model']}; Python {m['python']}; "
            + ", ".join(f"{k} {v[k]}" for k in v if v[k]))
    return "\n".join([mach, f"size: {r.get('size', '?')}; {note}", line, head, line, body, line])
