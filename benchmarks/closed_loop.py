"""``arfic bench`` sections 1-2: the Fig 9 closed loop against solve_ivp, and the controller step from Python."""

from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np

from benchmarks.common import _median, _timed, physics_off
from arfic.experiments.paper import shortened_fig09 as _fig09
from arfic.plant.rig import DAQ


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
        return simulate(
            ctrl,
            sc.reference,
            actuator=act,
            duration=sc.duration,
            dt=sc.dt,
            substeps=sc.substeps,
            sensors=sc.sensors,
            seed=sc.seed,
        )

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
    loop = compiled_loop(type(ctrl).kernel, type(act.load))

    def runner(c, a):
        """One call of the compiled loop over the run, controller ``c`` on actuator ``a``."""
        p_, load_, R_, E_, sp_, noise_, rec_ = prepare_run(sc.reference, a, sc.sensors, n_all, sc.dt, sc.seed)

        def run():
            c.reset()
            loop(a.initial_state(), p_, load_, R_, E_, sp_, noise_, c.params, c.state, c.fuzzy, 0, n_all,
                 int(sc.substeps), sc.dt, rec_, np.zeros(N_MEAS), np.zeros(N_DIAG), np.zeros(N_SENSOR_STATE),
                 DAQ().state())  # fmt: skip

        return run

    run_core = runner(ctrl, act)
    # the same loop with the physics of the last turns switched off (constant-β plant, the paper's ARC law
    # without observers), interleaved with the default one: what the entrained air and the observers cost
    run_off = runner(*reversed(physics_off(sc, act)))

    run_core()
    run_off()
    core_walls, off_walls = [], []
    for _ in range(cfg["repeats"]):
        core_walls.append(_timed(run_core)[0])
        off_walls.append(_timed(run_off)[0])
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
    return (
        {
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
            "compiled_loop_physics_off_us_per_period": _median(off_walls) / n_all * 1e6,
            "physics_cost_ratio": min(core_walls) / min(off_walls),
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
            "note": (
                f"arfic, solve_ivp and Radau all timed and compared over the full {sc.duration:g} s"
                if horizon >= sc.duration
                else f"arfic timed over the full {sc.duration:g} s; solve_ivp timed over {horizon:g} s and its "
                f"time extrapolated x{sc.duration / horizon:g}; all errors over the first {horizon:g} s "
                "against Radau"
            ),
        },
        res,
        sc,
    )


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
