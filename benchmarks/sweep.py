"""The sweep benchmark of ``arfic bench`` (section ``sweep``): every figure a ratio from one run.

* ``points_200`` / ``points_24``: a Monte Carlo sweep of the Fig 9 scenario
  (``plant_scale.m`` uniform on [0.8, 1.3]) through :func:`arfic.sweep.run_plan`
  into a fresh folder, end to end (warm-up, workers, part files,
  results.parquet, summary, manifest), with ``jobs`` = the machine's cores and
  with ``jobs = 1``, interleaved (1, all, 1, all) and the median of each
  taken; the ratio is the speed-up.
* ``first_result_cli_s``: ``arfic sweep`` in a fresh process (warm numba
  cache): time from starting the process to the first finished point.
* ``first_result_api_s``: a warm :class:`~arfic.sweep.LocalEngine`: time from
  ``submit`` of one Fig 9 point to its row (median of 5).
* ``cold_run_s``: ``arfic run`` of Fig 9 (its ARC calibration and its ARFIC
  run) in a fresh process with an empty numba cache, wall time.
* ``cold_sweep``: a 24-point sweep in a fresh process with an empty cache:
  how many signatures the parent compiled and how many each worker compiled
  (0: every loop compiled once, before the workers start).
* ``dask``: the 200-point sweep on a 2-worker :class:`distributed.LocalCluster`;
  the cluster's start-up (and warm-up) is reported and left out of the ratio.
* ``dask_cold``: a 2-worker LocalCluster whose workers start with an empty numba cache: the time from
  the cluster's start to the first finished point and the signatures each worker compiled, with this
  process's compiled code shipped to the workers (:mod:`arfic.sweep.ship`) and without.
* ``tune``: the README's ``arfic tune scenarios/arfic_realistic_perturbed.toml --gains k1,k2s1,k3s1`` through
  :func:`arfic.analysis.tune.tune` on every core ("tiny": 2 generations of 4), wall time against its
  loops on every core: the search's own compiled loops, timed (:func:`_timed_loops`) in its forked
  workers and in this process during the same run, divided by the cores (with ``spawn``, not Linux:
  the candidates that passed the check times the loops of one candidate, calibration and two runs,
  plus those that failed times a calibration's, measured here on candidates near the start).  Beside
  it the search's CPU time (this process's and its workers') against its loops' CPU time, and one
  candidate's wall time in this process against its loops.
* ``lanes``: whether advancing several runs together pays (:func:`bench_lanes`).
* ``expand_us_per_point``: :func:`arfic.sweep.expand` of a Monte Carlo sweep of ``n_expand`` points
  (two sampled keys), µs per point, median of 3.
* ``point_cost`` (:func:`bench_point_cost`): Fig 9 points run one after another in this warm process
  (what a warm worker does), the wall time of each against the time spent in its compiled loops (the
  closed loops of the calibration and the run, and their open-loop inputs, timed call by call): the
  per-point overhead is ``wall / loops - 1``.  ``mc_200_vs_loops`` is the 200-point sweep's rate
  against ``cores / loops per point``, the rate of loops alone on every core; ``fixed_cost_s`` is a
  2-point sweep at ``--jobs 1`` (warm-up, worker, files, summary) less its two points' wall times.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

TARGETS = {
    "sweep_200_speedup": 1.7,
    "sweep_24_speedup": 1.5,
    "first_result_cli_s": 1.0,
    "first_result_api_s": 0.1,
    "cold_run_s": 10.0,
    "dask_200_speedup": 1.4,
    "point_overhead": 0.10,
    "mc_200_vs_loops": 0.9,
    "fixed_cost_s": 0.5,
    "expand_us_per_point": 20.0,
    "tune_vs_loops": 1.5,
}

SIZES = {
    "full": dict(
        duration=20.0,
        n_large=200,
        n_small=24,
        repeats=2,
        cold=True,
        dask=True,
        lane_periods=20_000,
        first_repeats=3,
        n_cost=20,
        repeats_cost=3,
        n_expand=100_000,
        tune=dict(generations=15, popsize=None),
    ),
    "tiny": dict(
        duration=0.3,
        n_large=8,
        n_small=4,
        repeats=1,
        cold=False,
        dask=False,
        lane_periods=200,
        first_repeats=1,
        n_cost=4,
        repeats_cost=1,
        n_expand=2_000,
        tune=dict(generations=2, popsize=4),
    ),
}


def _base(duration: float) -> dict[str, Any]:
    from arfic.experiments.paper import shortened_fig09 as _fig09

    base = _fig09(duration)
    if duration < 2.0:
        base = {**base, "metrics": {"settle_time": 0.1}}  # Fig 9's own calibration: a shorter one is not steady
    return base


def _load() -> list[float] | None:
    """The 1, 5 and 15 min load averages (other processes on the machine), where the OS gives them."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def _plan(base: dict, n: int):
    from arfic.sweep import expand, parse_sample

    return expand(base, [], parse_sample(["plant_scale.m=uniform(0.8,1.3)"]), n=n, seed=1, name="fig09_arfic")


def _expand_s(base: dict, n: int) -> float:
    """Seconds per point of expanding ``n`` Monte Carlo points of ``base`` (two sampled keys)."""
    from arfic.sweep import expand, parse_sample

    sample = parse_sample(["plant_scale.m=uniform(0.8,1.3)", "plant_scale.b=lognormal(0,0.1)"])
    t0 = time.perf_counter()
    expand(base, [], sample, n=n, seed=1, name="fig09_arfic")
    return (time.perf_counter() - t0) / n


def _sweep_wall(plan, jobs: int, executor: str = "local") -> tuple[float, dict[str, float]]:
    from arfic.sweep import run_plan

    with tempfile.TemporaryDirectory(prefix="arfic-bench-") as d:
        t0 = time.perf_counter()
        res = run_plan(plan, Path(d) / "o", jobs=jobs, executor=executor, progress=False)
        wall = time.perf_counter() - t0
    bad = [r["event"] for r in res.rows if r["event"] != "completed"]
    if bad:
        raise RuntimeError(f"benchmark sweep: {len(bad)} points did not complete ({sorted(set(bad))})")
    return wall, res.timings


@contextlib.contextmanager
def _timed_loops(shared=None):
    """While the body runs, the wall time [s] spent in the compiled loops of :mod:`arfic.simulation.simulate`
    (the closed loop and its open-loop inputs) accumulates in the yielded list's first entry, their CPU
    time (this thread's) in its second; with ``shared`` (a ``multiprocessing`` Array of 2 doubles) also
    there, by this process and the workers it forks meanwhile."""
    S = sys.modules["arfic.simulation.simulate"]  # the package's ``simulate`` name is the function
    spent = [0.0, 0.0]

    def timed(f):
        def call(*a):
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                return f(*a)
            finally:
                dw, dc = time.perf_counter() - t0, time.thread_time() - c0
                spent[0] += dw
                spent[1] += dc
                if shared is not None:
                    with shared.get_lock():
                        shared[0] += dw
                        shared[1] += dc

        call.signatures = f.signatures  # simulate_chunks asks whether the loop is compiled
        return call

    loop, parts = S.compiled_loop, S.load_parts
    S.compiled_loop = lambda kernel, load_cls: timed(loop(kernel, load_cls))
    S.load_parts = lambda load_cls: (timed(parts(load_cls)[0]), *parts(load_cls)[1:])
    try:
        yield spent
    finally:
        S.compiled_loop, S.load_parts = loop, parts


def bench_point_cost(base: dict, n: int, repeats: int = 3) -> dict[str, Any]:
    """``n`` Monte Carlo points of ``base`` run here one after another (this process warm): wall and loop
    time per point, median over ``repeats`` passes (see the module docstring)."""
    from arfic.sweep.engine import run_point, warm_up

    # points of their own for each pass: a point seen before would find its calibration in this process's
    # memo and leave out the calibration's loop, which every point of a Monte Carlo sweep of the plant runs
    plan = _plan(base, n * repeats + 1)
    warm_up([plan.scenarios[0]], plan.name)
    run_point(plan.scenarios[0], plan.name)  # the first full point: every buffer and cache in place
    walls, loops = [], []
    for r in range(repeats):
        with _timed_loops() as spent:
            t0 = time.perf_counter()
            for data in plan.scenarios[1 + r * n : 1 + (r + 1) * n]:
                run_point(data, plan.name)
            walls.append((time.perf_counter() - t0) / n)
        loops.append(spent[0] / n)
    over = [w / lp - 1.0 for w, lp in zip(walls, loops)]
    k = over.index(statistics.median(over)) if len(over) % 2 else 0
    return {
        "points": n,
        "wall_s_per_point": walls[k],
        "loops_s_per_point": loops[k],
        "overhead": statistics.median(over),
        "overhead_all": over,
    }


def _cli(args: list[str], cold_cache: str | None = None) -> tuple[float, subprocess.CompletedProcess]:
    """Run ``arfic ARGS`` in a fresh process; ``cold_cache``: an empty folder as its XDG_CACHE_HOME."""
    exe = Path(sys.executable).with_name("arfic")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "arfic.cli"]
    env = dict(os.environ)
    if cold_cache is not None:
        env.pop("NUMBA_CACHE_DIR", None)  # set by importing arfic here: the child would inherit our warm cache
        env["XDG_CACHE_HOME"] = cold_cache
    cpu0 = _children_cpu()
    t0 = time.time()
    r = subprocess.run(cmd + args, capture_output=True, text=True, env=env)
    r.cpu_s = _children_cpu() - cpu0  # user + system time of the process and its workers
    if r.returncode not in (0, 1):
        raise RuntimeError(f"arfic {' '.join(args)} exited {r.returncode}: {r.stderr.strip()[-500:]}")
    return t0, r


def _children_cpu() -> float:
    try:
        import resource
    except ImportError:  # pragma: no cover - not POSIX
        return math.nan
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def bench_sweeps(size: str, progress: Callable[[str], None], cores: int) -> dict[str, Any]:
    """The figures of the module docstring (``None`` where a size leaves a part out)."""
    import tomli_w

    cfg = SIZES[size]
    base = _base(cfg["duration"])
    out: dict[str, Any] = {
        "cores": cores,
        "scenario": "fig09_arfic",
        "duration_s": cfg["duration"],
        "sample": "plant_scale.m=uniform(0.8,1.3)",
        "load_average_start": _load(),
    }
    progress("sweep: an untimed 2-point sweep (imports pyarrow and matplotlib for every timed one)")
    _sweep_wall(_plan(base, 2), 1)
    progress(f"sweep: expanding {cfg['n_expand']} Monte Carlo points")
    out["expand_us_per_point"] = statistics.median(_expand_s(base, cfg["n_expand"]) for _ in range(3)) * 1e6
    progress(f"sweep: {cfg['n_cost']} Fig 9 points one after another here, wall against their compiled loops")
    out["point_cost"] = pc = bench_point_cost(base, cfg["n_cost"], cfg["repeats_cost"])
    fixed = []
    for _ in range(cfg["repeats_cost"]):
        fixed.append(_sweep_wall(_plan(base, 2), 1)[0] - 2 * pc["wall_s_per_point"])
    out["fixed_cost_s"] = statistics.median(fixed)
    out["fixed_cost_s_all"] = fixed
    for key, n in (("points_200", cfg["n_large"]), ("points_24", cfg["n_small"])):
        plan = _plan(base, n)
        one, many = [], []
        for _ in range(cfg["repeats"]):
            progress(f"sweep: {n} Fig 9 points, --jobs 1")
            one.append(_sweep_wall(plan, 1)[0])
            progress(f"sweep: {n} Fig 9 points, --jobs {cores}")
            many.append(_sweep_wall(plan, cores)[0])
        w1, wn = statistics.median(one), statistics.median(many)
        out[key] = {
            "points": n,
            "jobs_1_wall_s": w1,
            f"jobs_{cores}_wall_s": wn,
            "wall_s_all": [one, many],
            "speedup": w1 / wn,
            "runs_per_s": n / wn,
            "jobs_1_runs_per_s": n / w1,
        }
    out["runs_per_s"] = out["points_200"]["runs_per_s"]
    out["loops_runs_per_s"] = cores / pc["loops_s_per_point"]  # every core running compiled loops only
    out["mc_200_vs_loops"] = out["runs_per_s"] / out["loops_runs_per_s"]

    with tempfile.TemporaryDirectory(prefix="arfic-bench-") as d:
        sc = Path(d) / "fig09_arfic.toml"
        sc.write_text(tomli_w.dumps(base), encoding="utf-8")
        progress("sweep: first result of `arfic sweep` in a fresh process (warm cache)")
        firsts = []
        for k in range(cfg["first_repeats"]):
            t0, r = _cli(
                [
                    "sweep",
                    str(sc),
                    "--sample",
                    "plant_scale.m=uniform(0.8,1.3)",
                    "--n",
                    str(cfg["n_small"]),
                    "--jobs",
                    str(cores),
                    "--out",
                    f"{d}/first{k}",
                ]
            )
            m = json.loads((Path(d) / f"first{k}" / "manifest.json").read_text())
            firsts.append(m["first_result_unix_s"] - t0)
        out["first_result_cli_s"] = statistics.median(firsts)
        out["first_result_cli_s_all"] = firsts

        from arfic.sweep import LocalEngine

        progress("sweep: first result from a warm LocalEngine (Python API)")
        pt = _plan(base, 1).scenarios[0]
        with LocalEngine(jobs=cores, warm=[pt]) as eng:
            lat = []
            for i in range(5):
                t0 = time.perf_counter()
                eng.submit(pt, i).result()
                lat.append(time.perf_counter() - t0)
        out["first_result_api_s"] = statistics.median(lat)
        out["first_result_api_s_all"] = lat

        out["cold_run_s"] = out["cold_sweep"] = None
        if cfg["cold"]:
            progress("sweep: cold numba cache, `arfic run` of Fig 9")
            t0, r = _cli(["run", str(sc), "--out", f"{d}/cold_run"], cold_cache=f"{d}/cache1")
            out["cold_run_s"] = time.time() - t0
            out["cold_run_cpu_s"] = r.cpu_s
            progress("sweep: cold numba cache, a 24-point sweep")
            t0, r = _cli(
                [
                    "sweep",
                    str(sc),
                    "--sample",
                    "plant_scale.m=uniform(0.8,1.3)",
                    "--n",
                    "24",
                    "--jobs",
                    str(cores),
                    "--out",
                    f"{d}/cold_sweep",
                ],
                cold_cache=f"{d}/cache2",
            )
            m = json.loads((Path(d) / "cold_sweep" / "manifest.json").read_text())
            out["cold_sweep"] = {
                "wall_s": time.time() - t0,
                "cpu_s": r.cpu_s,
                "compiled_in_parent": m["compiled"]["here"],
                "compiled_in_workers": m["compiled"].get("workers"),
                "warm_up_s": m["timings"]["warm_up_s"],
            }

    progress("sweep: the README's `arfic tune` on every core, against its loops")
    out["tune"] = bench_tune(cfg, cores)
    out["load_average_end"] = _load()
    progress("sweep: 8 plants advanced one after another vs together")
    out["lanes"] = bench_lanes(periods=cfg["lane_periods"])
    out["dask"] = None
    if cfg["dask"]:
        try:
            import distributed  # noqa: F401
        except ImportError:
            out["dask"] = {"skipped": "distributed is not installed (the 'dask' extra)"}
        else:
            plan = _plan(base, cfg["n_large"])
            progress(f"sweep: {cfg['n_large']} points on a 2-worker Dask LocalCluster, and --jobs 1 again")
            w1 = _sweep_wall(plan, 1)[0]
            wd, tim = _sweep_wall(plan, 2, executor="dask")
            start = tim.get("engine_start_s", 0.0)
            progress("sweep: a cold 2-worker Dask LocalCluster's first result, compiled code shipped / not")
            cold = {"shipped": bench_dask_cold(base, True), "not_shipped": bench_dask_cold(base, False)}
            out["dask"] = {
                "cold_worker": cold,
                "points": cfg["n_large"],
                "workers": 2,
                "wall_s": wd,
                "cluster_start_s": start,
                "wall_without_start_s": wd - start,
                "jobs_1_wall_s": w1,
                "speedup": w1 / (wd - start),
            }
            # a point's cost on a worker (wall x workers / points) and a task's beyond its points' own
            per_point = (wd - start) * 2 / cfg["n_large"]
            from arfic.sweep.engine import dask_task_sizes

            tasks = len(dask_task_sizes(cfg["n_large"], 2))
            per_task = cfg["n_large"] / tasks * (per_point - out["point_cost"]["wall_s_per_point"])
            out["dask"].update(worker_s_per_point=per_point, overhead_s_per_task=per_task, tasks=tasks)
    return out


def bench_dask_cold(base: dict, ship: bool) -> dict[str, Any]:
    """A cold 2-worker LocalCluster's first result (see the module docstring); this process warm."""
    from distributed import LocalCluster

    from arfic.sweep.engine import DaskEngine, warm_up

    plan = _plan(base, 2)
    warm_up([plan.scenarios[0]], plan.name)
    with tempfile.TemporaryDirectory(prefix="arfic-bench-cache-") as d:
        t0 = time.perf_counter()
        cluster = LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=40,
            env={"NUMBA_CACHE_DIR": d},  # an empty cache in each worker
        )
        try:
            t1 = time.perf_counter()
            with DaskEngine(warm=[plan.scenarios[0]], scheduler=cluster.scheduler_address, ship_cache=ship) as eng:
                next(iter(eng.map([(1, plan.scenarios[1], None)])))
                t2 = time.perf_counter()
                compiles = sorted(eng.worker_compiles.values())
        finally:
            cluster.close()
    return {"cluster_start_s": t1 - t0, "first_result_s": t2 - t1, "compiled_in_workers": compiles}


def bench_dask_map(base: dict, n: int = 200, rounds: int = 3) -> dict[str, Any]:
    """``n`` points on a 2-worker Dask LocalCluster against the local engine's 2 workers, in paired rounds:
    the wall of the map alone (start-up and close timed apart), its ratio to the local one in the
    same round, and the minor page faults of the workers during the map."""
    import psutil

    from arfic.sweep.engine import DaskEngine, LocalEngine, warm_up

    plan = _plan(base, n)
    warm_up([plan.scenarios[0]], plan.name)

    def faults() -> int:
        return sum(_minflt(c.pid) for c in psutil.Process().children(recursive=True))

    engines = {"local": LocalEngine, "dask": DaskEngine}
    out: dict[str, Any] = {"points": n, "load_average_start": _load()}
    out.update({k: {"map_s": [], "start_s": [], "close_s": [], "worker_minor_faults": []} for k in engines})
    for _ in range(rounds):
        for kind, engine in engines.items():
            t0 = time.perf_counter()
            with engine(jobs=2, warm=[plan.scenarios[0]], name=plan.name) as eng:
                t1, f0 = time.perf_counter(), faults()
                list(eng.map((i, plan.scenarios[i], None) for i in range(n)))
                t2, f1 = time.perf_counter(), faults()
            r = out[kind]
            r["start_s"].append(t1 - t0)
            r["map_s"].append(t2 - t1)
            r["close_s"].append(time.perf_counter() - t2)
            r["worker_minor_faults"].append(f1 - f0)
    out["dask_map_vs_local"] = [d / l for d, l in zip(out["dask"]["map_s"], out["local"]["map_s"])]
    out["load_average_end"] = _load()
    return out


def _minflt(pid: int) -> int:
    """The minor page faults of process ``pid`` so far (Linux: /proc/PID/stat; 0 elsewhere)."""
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[7])
    except (OSError, IndexError, ValueError):
        return 0


def bench_tune(cfg: dict, cores: int) -> dict[str, Any]:
    """The README's tune against its loops (see the module docstring)."""
    import multiprocessing

    from arfic.analysis.tune import evaluate, parse_gains, tune, with_gains
    from arfic.io import read_table
    from arfic.io.bounded import read_toml
    from arfic.simulation.scenario import parse_scenario
    from arfic.sweep.engine import default_start_method

    root = Path(__file__).resolve().parents[1]
    src = read_toml(root / "scenarios" / "arfic_realistic_perturbed.toml", what="scenario")
    src["name"] = "arfic_realistic_perturbed"
    start = parse_gains("k1,k2s1,k3s1", parse_scenario(src))
    evaluate([src], start, (0, 1))  # compiled, imported
    passed, cal, one = [], [], []
    for k in range(3):  # gains near the start, each new to the calibration cache
        near = {n: v * (1.0 + 1e-3 * (k + 1)) for n, v in start.items()}
        with _timed_loops() as spent:
            t0 = time.perf_counter()
            evaluate([src], near, (0, 1))
            one.append((time.perf_counter() - t0) / spent[0])
        passed.append(spent[0])
        with _timed_loops() as spent:
            parse_scenario(with_gains(src, {n: v * (1.0 + 2e-3 * (k + 1)) for n, v in start.items()})).resolve()
        cal.append(spent[0])
    # the search's own loops, timed in its forked workers (and here), in the same run as its wall time
    shared = multiprocessing.get_context("fork").Array("d", 2) if default_start_method() == "fork" else None
    with tempfile.TemporaryDirectory(prefix="arfic-bench-tune-") as d, _timed_loops(shared):
        cpu0, t0 = _children_cpu() + time.process_time(), time.perf_counter()
        tune([src], start, Path(d) / "t", jobs=cores, progress=lambda m: None, **cfg["tune"])
        wall, cpu = time.perf_counter() - t0, _children_cpu() + time.process_time() - cpu0
        fails = read_table(Path(d) / "t" / "history.parquet")["check_failures"]
    n_fail = int(sum(1 for f in fails if f != 0))  # NaN: a candidate that could not run (a calibration)
    n_pass = len(fails) - n_fail
    estimate = n_pass * statistics.median(passed) + n_fail * statistics.median(cal)
    loops, loops_cpu = (shared[0], shared[1]) if shared is not None else (estimate, math.nan)
    return {
        "candidates": len(fails),
        "checked_out": n_fail,
        "wall_s": wall,
        "loops_s_per_candidate": statistics.median(passed),
        "loops_s_per_calibration": statistics.median(cal),
        "loops_s": loops,
        "loops_on_every_core_s": loops / cores,
        "vs_loops": wall / (loops / cores),
        # the loops timed in the search against those of its candidates run one after another here: how
        # much the workers' loops were stretched (other jobs on the machine, two workers on two cores)
        "loops_vs_serial": loops / estimate,
        # the same work as CPU time (this process's and its workers'), which other jobs on the machine
        # do not stretch, and one candidate's wall time in this process against its loops
        "cpu_s": cpu,
        "cpu_vs_loops": cpu / loops_cpu,
        "one_candidate_vs_loops": statistics.median(one),
    }


def targets(sw: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The sweep targets of issue 12, met or not (``None`` values: not measured at this size)."""
    T = TARGETS

    def at_least(v, t):
        return {"target": f">= {t:g}x", "value": v, "met": v is not None and v >= t}

    def at_most(v, t):
        return {"target": f"<= {t:g} s", "value": v, "met": v is not None and v <= t}

    cold = sw.get("cold_sweep") or {}
    workers = cold.get("compiled_in_workers")
    dask = sw.get("dask") or {}
    return {
        "sweep_200_speedup": at_least(sw["points_200"]["speedup"], T["sweep_200_speedup"]),
        "sweep_24_speedup": at_least(sw["points_24"]["speedup"], T["sweep_24_speedup"]),
        "first_result_cli_s": at_most(sw["first_result_cli_s"], T["first_result_cli_s"]),
        "first_result_api_s": at_most(sw["first_result_api_s"], T["first_result_api_s"]),
        "cold_run_s": at_most(sw.get("cold_run_s"), T["cold_run_s"]),
        "cold_sweep_compiles_once": {
            "target": "0 compiled in every worker",
            "value": workers,
            "met": bool(workers) and all(w == 0 for w in workers),
        },
        "dask_200_speedup": at_least(dask.get("speedup"), T["dask_200_speedup"]),
        "dask_cold_workers_compile_nothing": {
            "target": "0 compiled in every cold worker",
            "value": (dask.get("cold_worker") or {}).get("shipped", {}).get("compiled_in_workers"),
            "met": bool(dask.get("cold_worker")) and not any(dask["cold_worker"]["shipped"]["compiled_in_workers"]),
        },
        "point_overhead": {
            "target": f"<= {T['point_overhead']:.0%} of the loops",
            "value": sw["point_cost"]["overhead"],
            "met": sw["point_cost"]["overhead"] <= T["point_overhead"],
        },
        "mc_200_vs_loops": at_least(sw["mc_200_vs_loops"], T["mc_200_vs_loops"]),
        "fixed_cost_s": at_most(sw["fixed_cost_s"], T["fixed_cost_s"]),
        "tune_vs_loops": {
            "target": f"<= {T['tune_vs_loops']:g}x its loops",
            "value": sw["tune"]["vs_loops"],
            "met": sw["tune"]["vs_loops"] <= T["tune_vs_loops"],
        },
        "expand_us_per_point": {
            "target": f"<= {T['expand_us_per_point']:g} us",
            "value": sw["expand_us_per_point"],
            "met": sw["expand_us_per_point"] <= T["expand_us_per_point"],
        },
    }


def rows(sw: dict[str, Any], tg: dict[str, dict[str, Any]], g: Callable[..., str]) -> list[tuple[str, ...]]:
    """Rows ``(benchmark, value, target, met)`` for :func:`benchmarks.format_table`."""

    def met(k):
        return tg[k]["target"], "yes" if tg[k]["met"] else ("-" if tg[k]["value"] is None else "NO")

    c = sw["cores"]
    out = [
        (
            "sweep: load average (1/5/15 min) at start / end of the sweep runs",
            f"{sw.get('load_average_start')} / {sw.get('load_average_end')}",
            f"{c} cores",
            "",
        )
    ]
    for key, tk in (("points_200", "sweep_200_speedup"), ("points_24", "sweep_24_speedup")):
        s = sw[key]
        out.append(
            (
                f"sweep: {s['points']} Fig 9 points, --jobs {c} / --jobs 1",
                f"{g(s['runs_per_s'])} / {g(s['jobs_1_runs_per_s'])} runs/s",
                "",
                "",
            )
        )
        out.append(("  speed-up (end to end, same engine)", f"{g(s['speedup'])}x", *met(tk)))
    pc = sw["point_cost"]
    out.append(
        (
            "  a point in a warm process: wall / its compiled loops",
            f"{g(pc['wall_s_per_point'] * 1e3)} / {g(pc['loops_s_per_point'] * 1e3)} ms (+{pc['overhead']:.1%})",
            *met("point_overhead"),
        )
    )
    out.append(
        (
            f"  {sw['points_200']['points']} points --jobs {c} / loops alone on {c} cores",
            f"{g(sw['runs_per_s'])} / {g(sw['loops_runs_per_s'])} runs/s = {g(sw['mc_200_vs_loops'])}",
            *met("mc_200_vs_loops"),
        )
    )
    out.append(
        (
            "  fixed cost of a sweep (2 points, --jobs 1, less the points)",
            f"{g(sw['fixed_cost_s'])} s",
            *met("fixed_cost_s"),
        )
    )
    tu = sw["tune"]
    out.append(
        (
            f"README tune: {tu['candidates']} candidates ({tu['checked_out']} failed the check), "
            f"wall / loops on {c} cores",
            f"{g(tu['wall_s'])} / {g(tu['loops_on_every_core_s'])} s = {g(tu['vs_loops'])}x",
            *met("tune_vs_loops"),
        )
    )
    out.append(
        (
            "README tune: CPU (parent and workers) / the loops' CPU; one candidate in one process, wall / loops",
            f"{g(tu['cpu_vs_loops'])}x; {g(tu['one_candidate_vs_loops'])}x",
            "",
            "",
        )
    )
    out.append(
        (
            "  expanding a Monte Carlo sweep, per point",
            f"{g(sw['expand_us_per_point'])} us",
            *met("expand_us_per_point"),
        )
    )
    out.append(
        ("  first result after `arfic sweep` starts", f"{g(sw['first_result_cli_s'])} s", *met("first_result_cli_s"))
    )
    out.append(
        (
            "  first result after submit, warm engine",
            f"{g(sw['first_result_api_s'] * 1e3)} ms",
            *met("first_result_api_s"),
        )
    )
    out.append(
        (
            "cold cache: `arfic run` Fig 9, wall (CPU)",
            f"{g(sw['cold_run_s'])} s ({g(sw.get('cold_run_cpu_s'))} s)",
            *met("cold_run_s"),
        )
    )
    cold = sw.get("cold_sweep") or {}
    out.append(
        (
            "cold cache: 24-point sweep, signatures compiled in parent / workers",
            f"{cold.get('compiled_in_parent', '-')} / {cold.get('compiled_in_workers', '-')}",
            *met("cold_sweep_compiles_once"),
        )
    )
    ln = sw.get("lanes")
    if ln:
        out.append(
            (
                f"plant RK4, {ln['lanes']} runs together vs one after another",
                f"{g(ln['together_speedup'])}x ({g(ln['together_us_per_period'])} us/period)",
                "",
                "",
            )
        )
    d = sw.get("dask") or {}
    if "speedup" in d:
        out.append(
            (
                f"dask: {d['points']} points, 2-worker LocalCluster (start-up {g(d['cluster_start_s'])} s excluded)",
                f"{g(d['speedup'])}x vs --jobs 1",
                *met("dask_200_speedup"),
            )
        )
        out.append(
            (
                f"  dask: a point on a worker / a task's cost beyond its points ({d['tasks']} tasks)",
                f"{g(d['worker_s_per_point'] * 1e3)} / {g(d['overhead_s_per_task'] * 1e3)} ms",
                "",
                "",
            )
        )
        cw = d.get("cold_worker")
        if cw:
            sh, ns = cw["shipped"], cw["not_shipped"]
            out.append(
                (
                    "dask: cold 2-worker cluster, first result, compiled code shipped / not",
                    f"{g(sh['first_result_s'])} / {g(ns['first_result_s'])} s "
                    f"(compiled {sh['compiled_in_workers']} / {ns['compiled_in_workers']})",
                    *met("dask_cold_workers_compile_nothing"),
                )
            )
    return out


# ------------------------------------------------------------------ several runs advanced together
def _lane_kernels():
    from numba import njit

    from arfic.plant.dynamics import plant_kernels
    from arfic.plant.loads import ThrottlingCylinder

    # the compiled plant the loops call, not the template (whose inlined stages numba would copy 16 times)
    rk4_advance = plant_kernels(ThrottlingCylinder).rk4_advance

    @njit(nogil=True, error_model="numpy")
    def one_after_another(X, U, exo, h, n_sub, p, load, periods):
        for j in range(X.shape[0]):
            x = X[j]
            for _ in range(periods):
                rk4_advance(x, U[j], exo, h, n_sub, p, load)

    @njit(nogil=True, error_model="numpy")
    def together(X, U, exo, h, n_sub, p, load, periods):
        for _ in range(periods):
            for j in range(X.shape[0]):
                rk4_advance(X[j], U[j], exo, h, n_sub, p, load)

    return one_after_another, together


def bench_lanes(lanes: int = 8, periods: int = 20_000, repeats: int = 5) -> dict[str, Any]:
    """Plant throughput: ``lanes`` runs advanced one after another vs period by period together.

    The same RK4 code (:func:`arfic.plant.dynamics.rk4_advance`, 2 substeps of
    0.5 ms, a held valve voltage per lane, small enough that no lane reaches a stroke end); the ratio says whether
    interleaving
    runs lets the compiler vectorise across them (it does not with the scalar,
    branching formulation of Eqs 1-8; SIMD would need a second, array-shaped
    copy of the equations).
    """
    import numpy as np

    from arfic.plant.dynamics import Actuator

    act = Actuator()
    p, load, _ = act.packed
    exo = np.array([-1.0, 0.0])
    U = np.linspace(-0.2, 0.2, lanes)  # every lane stays inside the stroke for the whole run
    seq, tog = _lane_kernels()
    x0 = np.tile(act.initial_state(), (lanes, 1))
    walls = {"one_after_another": [], "together": []}
    for f, key in ((seq, "one_after_another"), (tog, "together")):
        f(x0.copy(), U, exo, 5e-4, 2, p, load, 10)  # compile / load
    for _ in range(repeats):
        for f, key in ((seq, "one_after_another"), (tog, "together")):
            X = x0.copy()
            t0 = time.perf_counter()
            f(X, U, exo, 5e-4, 2, p, load, periods)
            walls[key].append(time.perf_counter() - t0)
    a, b = statistics.median(walls["one_after_another"]), statistics.median(walls["together"])
    return {
        "lanes": lanes,
        "periods": periods,
        "one_after_another_us_per_period": a / (lanes * periods) * 1e6,
        "together_us_per_period": b / (lanes * periods) * 1e6,
        "together_speedup": a / b,
    }
