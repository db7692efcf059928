"""``arfic bench`` section ``loop`` (``--only loop``): the compiled loop against its C port and as lanes ([D31]).

1. The Fig 9 ARFIC loop (entrained-air plant, default law, the fuzzy layer; the scenario's sensors), in one
   process and interleaved: the compiled loop (``compiled_loop``), its C port (:mod:`arfic.export.loop_c`,
   gcc -O2 -ffp-contract=off, the same record bit for bit, checked here too) and the compiled loop with the
   physics off (constant β_e, the paper's law).  µs per period, the fastest of the repeats (the least
   disturbed by the other processes of a shared machine), and the ratios.
2. Lanes (:mod:`arfic.simulation.lanes`): batches of 8, 32 and 128 Fig 9 points (the seeds differ)
   advanced together, against the one-point loop run over the same points one after the other; the gain
   is the one-point loops' time over the batch's, on one core, and every lane's record is checked bit
   for bit.  End to end, :func:`run_lanes` (preparing the batch and unpacking its records) against
   ``simulate()`` per point.
"""

from __future__ import annotations

import os
import shutil
import time
from typing import Any, Callable

import numpy as np

from benchmarks.common import physics_off

LANES = (8, 32, 128)


def _fastest(f: Callable[[], Any], copies: Callable[[], tuple], repeats: int) -> float:
    """The fastest of ``repeats`` calls of ``f(*copies())`` [s], the copies made outside the clock."""
    best = float("inf")
    for _ in range(repeats):
        a = copies()
        t0 = time.perf_counter()
        f(*a)
        best = min(best, time.perf_counter() - t0)
    return best


def bench_loop(cfg: dict, say: Callable[[str], None]) -> dict[str, Any]:

    from arfic.control.base import N_DIAG, N_MEAS
    from arfic.experiments.paper import shortened_fig09
    from arfic.plant.rig import DAQ
    from arfic.plant.sensors import N_SENSOR_STATE
    from arfic.simulation.lanes import Point, lane_record, prepare_lanes, run_lanes
    from arfic.simulation.simulate import simulate
    from arfic.simulation.scenario import parse_scenario
    from arfic.simulation.simulate import compiled_loop, prepare_run

    say("loop: calibrating the Fig 9 scenario (not timed)")
    sc = parse_scenario(shortened_fig09(cfg["duration"]), name="fig09_arfic").resolve()
    act, ctrl = sc.actuator(), sc.make_controller()
    n = int(round(sc.duration / sc.dt))
    kernel, load_cls = type(ctrl).kernel, type(act.load)
    loop = compiled_loop(kernel, load_cls)
    act_off, ctrl_off = physics_off(sc, act)

    def inputs(c, a):
        p, load, R, E, sp, noise, rec = prepare_run(sc.reference, a, sc.sensors, n, sc.dt, sc.seed)
        c.reset()
        s0 = c.state.copy()

        def copies():
            return (a.initial_state(), p, load, R, E, sp, noise, c.params, s0.copy(), c.fuzzy, 0, n,
                    int(sc.substeps), sc.dt, rec.copy(), np.zeros(N_MEAS), np.full(N_DIAG, np.nan),
                    np.zeros(N_SENSOR_STATE), DAQ().state())  # fmt: skip

        return copies

    on, off = inputs(ctrl, act), inputs(ctrl_off, act_off)

    def inputs_of(q):
        return prepare_run(q.reference, q.actuator, q.sensors, n_l, q.dt, q.seed)

    out: dict[str, Any] = {"scenario": "fig09_arfic", "periods": n, "load_average_start": list(os.getloadavg())}
    c_run = None
    if shutil.which("gcc") is not None:
        from arfic.export.loop_c import CLoop

        say("loop: building the C port (gcc -O2 -ffp-contract=off)")
        c_loop = CLoop(kernel, load_cls)
        c_run = c_loop.run
        a, b = on(), on()
        loop(*a), c_run(*b)
        out["c_record_bit_identical"] = bool(np.array_equal(a[14].view(np.int64), b[14].view(np.int64)))
    loop(*off())
    reps = cfg["repeats"] * 3
    say(f"loop: numba / C / physics off, {reps} interleaved repeats of {n} periods")
    t_numba, t_c, t_off = [], [], []
    for _ in range(reps):
        t_numba.append(_fastest(loop, on, 1))
        if c_run is not None:
            t_c.append(_fastest(c_run, on, 1))
        t_off.append(_fastest(loop, off, 1))
    us = 1e6 / n
    out["numba_us_per_period"] = min(t_numba) * us
    out["physics_off_us_per_period"] = min(t_off) * us
    out["numba_over_physics_off"] = min(t_numba) / min(t_off)
    if c_run is not None:
        out["c_us_per_period"] = min(t_c) * us
        out["numba_over_c"] = min(t_numba) / min(t_c)
        out["physics_off_over_c"] = min(t_off) / min(t_c)

    # lanes: Fig 9 points over a shorter horizon (the record of 128 lanes stays small)
    n_l = min(n, cfg["lane_periods"])
    lanes: dict[str, Any] = {"periods": n_l}
    for L in LANES:
        say(f"lanes: {L} Fig 9 points in lockstep against one after the other")
        pts = [
            Point(sc.make_controller(), sc.reference, act, sc.sensors, n_l * sc.dt, sc.dt, sc.substeps, sc.seed + j)
            for j in range(L)
        ]
        lane_loop, args = prepare_lanes(pts)
        mutable = {0, 8, 13, 14, 15, 16, 17, 18, 19}  # X, CS, REC, MEAS, DIAG, SS, RIG, rows, events

        def batch_copies(args=args):
            return tuple(a.copy() if i in mutable else a for i, a in enumerate(args))

        singles = []
        for q in pts:
            q.controller.reset()
            singles.append((inputs_of(q), q.controller.state.copy()))

        def single_copies():
            return (
                [(p, load, R, E, sp, noise, rec.copy(), s0.copy()) for (p, load, R, E, sp, noise, rec), s0 in singles],
            )

        def one_by_one(runs):
            for q, (p, load, R, E, sp, noise, rec, s0) in zip(pts, runs):
                c = q.controller
                loop(act.initial_state(), p, load, R, E, sp, noise, c.params, s0, c.fuzzy, 0, n_l, int(sc.substeps),
                     sc.dt, rec, np.zeros(N_MEAS), np.full(N_DIAG, np.nan), np.zeros(N_SENSOR_STATE),
                     DAQ().state())  # fmt: skip

        a, b = batch_copies(), single_copies()
        lane_loop(*a)
        one_by_one(*b)
        same = all(
            np.array_equal(lane_record(a[13], j, n_l).view(np.int64), b[0][j][6].view(np.int64)) for j in range(L)
        )
        t_b, t_1 = [], []
        for _ in range(cfg["repeats"]):
            t_b.append(_fastest(lane_loop, batch_copies, 1))
            t_1.append(_fastest(one_by_one, single_copies, 1))

        # end to end: run_lanes (preparing the batch, unpacking the records) against simulate() per point
        def sims():
            for q in pts:
                simulate(q.controller, q.reference, actuator=q.actuator, duration=q.duration, dt=q.dt,
                         substeps=q.substeps, sensors=q.sensors, seed=q.seed)  # fmt: skip

        t_e, t_s = [], []
        for _ in range(cfg["repeats"]):
            t_e.append(_fastest(lambda: run_lanes(pts), tuple, 1))
            t_s.append(_fastest(sims, tuple, 1))
        lanes[str(L)] = {
            "lanes_us_per_point_period": min(t_b) / (L * n_l) * 1e6,
            "one_point_us_per_point_period": min(t_1) / (L * n_l) * 1e6,
            "gain": min(t_1) / min(t_b),
            "bit_identical": bool(same),
            "run_lanes_over_simulate": min(t_s) / min(t_e),
        }
    out["lanes"] = lanes
    out["load_average_end"] = list(os.getloadavg())
    return out


def targets(r: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The issue-25 targets of this section: the loop within 1.10× of the C port; lanes ≥ 2× at 32."""
    out: dict[str, dict[str, Any]] = {}
    if "numba_over_c" in r:
        out["loop_over_c_port"] = {
            "target": "<= 1.10x, records bit-identical",
            "value": r["numba_over_c"],
            "met": r["numba_over_c"] <= 1.10 and r["c_record_bit_identical"],
        }
    g = r["lanes"]["32"]
    out["lanes_gain_32"] = {
        "target": ">= 2x, bit-identical",
        "value": g["gain"],
        "met": g["gain"] >= 2.0 and g["bit_identical"],
    }
    return out


def rows(r: dict[str, Any], tg: dict[str, Any], g: Callable[..., str]) -> list[tuple[str, str, str, str]]:
    """The table rows of :func:`bench_loop`'s figures."""

    def met(key: str) -> tuple[str, str]:
        return tg[key]["target"], "yes" if tg[key]["met"] else "NO"

    la = r["load_average_start"]
    out = [(f"loop: Fig 9 ARFIC, {r['periods']} periods, fastest of the repeats (load {la[0]:.2f})", "", "", "")]
    out.append(("  compiled loop (numba)", f"{g(r['numba_us_per_period'])} us/period", "", ""))
    if "c_us_per_period" in r:
        out.append(("  C port (gcc -O2, same record bit for bit)", f"{g(r['c_us_per_period'])} us/period", "", ""))
        out.append(("  numba / C", f"{g(r['numba_over_c'], '.3f')}x", *met("loop_over_c_port")))
    else:
        out.append(("  C port", "skipped: gcc not found", "", ""))
    out.append(("  physics off (constant β_e, paper law)", f"{g(r['physics_off_us_per_period'])} us/period", "", ""))
    out.append(("  numba / physics off", f"{g(r['numba_over_physics_off'], '.3f')}x", "", ""))
    ln = r["lanes"]
    out.append(
        (
            f"lanes: Fig 9 points, {ln['periods']} periods, one core: us per point-period (lanes | one by one)",
            "",
            "",
            "",
        )
    )
    for L in LANES:
        s = ln[str(L)]
        row = (f"  {L} lanes", f"{g(s['lanes_us_per_point_period'])} | {g(s['one_point_us_per_point_period'])} us; "
               f"gain {g(s['gain'], '.2f')}x; bit-identical {s['bit_identical']}; "
               f"run_lanes vs simulate() {g(s['run_lanes_over_simulate'], '.2f')}x")  # fmt: skip
        out.append(row + (met("lanes_gain_32") if L == 32 else ("", "")))
    return out
