"""``arfic tune``: controller gains by CMA-ES, constrained by ``arfic check``, resumable.

The search runs over the logarithms of the chosen ARC gains (any positive number of
``[controller.params]``: k1, k2s1, k3s1, observer bandwidths, …; and of the impedance layer,
``impedance.scaling.b_max`` and the other fuzzy ranges) relative to the first
scenario's values, within ×0.1 … ×10, with ``cma`` (CMA-ES).  Each candidate is
first checked (:func:`arfic.analysis.check.check` on every scenario, and with
``corners`` on its 16 corner plants: Eqs 18 and 26 and the sampled loop's spectral
radius); a candidate that fails is not simulated and gets ``J = 1000·(1 + number of failed conditions)``.  The
others run every scenario
at every training seed, in parallel worker processes, and get the mean of the
default cost (docs/tuning.md)::

    J = (e_rms / 1e-4 m/s)² + (c / 0.01 V)² + 0.1·(u_rms / 1 V)² + 0.1·(F_rms / 1 kN)²

e_rms the RMS velocity error against ẋ_s, c the chatter (std of the per-period change
of u), u_rms the RMS valve voltage, F_rms the RMS deviation of the load force from
the scenario's force reference (0 without one), all after the metrics' settle time.
A run that ends early costs 1e4.

Resumable: every generation is a closed part file ``history/part-NNNNN.parquet``; a
rerun of the same command replays the stored generations through CMA-ES (seeded, so
it asks for the same candidates) and continues.  At the end: ``history.parquet``,
``scenario.toml`` (the first scenario with the tuned gains; ``tuned/NAME.toml`` for
each), ``tune.json`` and ``convergence.png``.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import math
import queue
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from arfic.core import portable
from arfic.core.errors import ConfigError

WEIGHTS = {"e_ref": 1e-4, "c_ref": 0.01, "u_ref": 1.0, "w_u": 0.1, "F_ref": 1e3, "w_F": 0.1}
EARLY_END_COST = 1e4
CHECK_FAIL_COST = 1e3
_NO_TERMS = {"e_rms": math.nan, "chatter": math.nan, "u_rms": math.nan, "F_rms": math.nan}  # a run that gave none


def cost_terms(metrics: dict) -> dict[str, float]:
    """The terms of the default cost J for one run, from its metrics (module docstring)."""
    if metrics.get("event") != "completed":
        return {"J": EARLY_END_COST, **_NO_TERMS}
    e_rms, c, u_rms = (float(metrics[k]) for k in ("rms_velocity_error", "chatter", "u_rms"))
    F_rms = float(metrics.get("rms_force_deviation") or 0.0)
    W = WEIGHTS
    J = (
        (e_rms / W["e_ref"]) ** 2
        + (c / W["c_ref"]) ** 2
        + W["w_u"] * (u_rms / W["u_ref"]) ** 2
        + W["w_F"] * (F_rms / W["F_ref"]) ** 2
    )
    return {
        "J": float(J) if math.isfinite(J) else EARLY_END_COST,
        "e_rms": e_rms,
        "chatter": c,
        "u_rms": u_rms,
        "F_rms": F_rms,
    }


def with_gains(source: dict, values: dict[str, float]) -> dict:
    """A scenario mapping with ``values`` set: a plain name is a ``[controller.params]`` entry, a
    dotted one a path under ``[controller]`` (``impedance.scaling.b_max``)."""
    data = copy.deepcopy(dict(source))
    ctrl = data.setdefault("controller", {})
    for name, v in values.items():
        path = name.split(".") if "." in name else ["params", name]
        table = ctrl
        for key in path[:-1]:
            table = table.setdefault(key, {})
        table[path[-1]] = float(v)
    return data


CORNERS = tuple(
    dict(zip(("m", "b", "F_fc0", "beta_e"), f)) for f in __import__("itertools").product((0.7, 1.3), repeat=4)
)


def evaluate(
    sources: Sequence[dict],
    values: dict[str, float],
    seeds: Sequence[int],
    check_first: bool = True,
    corners: bool = False,
) -> dict[str, float]:
    """Mean cost terms of ``values`` over every scenario and seed (the check first).

    ``corners``: the check also runs on the 16 corner plants (m, b, F_fc0, β_e × 0.7 or × 1.3)
    of every scenario, so the tuned gains keep the conditions on a plant 30 % off.
    """
    got = _prepare(sources, values, check_first, corners)
    if isinstance(got, dict):
        return got
    return _combine([_run(sc, seed) for sc in got for seed in seeds])


def _prepare(sources, values, check_first: bool = True, corners: bool = False):
    """The scenarios with ``values``, each calibrated once (for the check and for the runs), or the
    candidate's result when the check fails (:func:`evaluate`)."""
    from arfic.analysis.check import check
    from arfic.simulation.scenario import parse_scenario

    scs = [parse_scenario(with_gains(s, values), name=str(s.get("name", "scenario"))) for s in sources]
    if not check_first:
        return [sc.resolve() for sc in scs]
    resolved: list = [None] * len(scs)
    fails = 0
    checked: list = list(enumerate(scs))
    if corners:
        checked += [
            (None, parse_scenario(dict(with_gains(s, values), plant_scale=c))) for s in sources for c in CORNERS
        ]
    for k, sc in checked:
        try:
            if k is not None:
                sc = resolved[k] = sc.resolve()
            r = check(sc)
            fails += sum(not c.holds for c in (r.eq18, r.eq26) if c is not None)
            fails += sum(not s.stable for s in r.stability) + len(r.failures)
        except ConfigError:
            fails += 1
    if fails:
        return {"J": CHECK_FAIL_COST * (1 + fails), **_NO_TERMS, "check_failures": float(fails)}
    return resolved


def _run(sc, seed: int) -> dict[str, float]:
    """The cost terms of one run of the calibrated scenario ``sc`` at ``seed``."""
    return cost_terms(dataclasses.replace(sc, seed=int(seed)).run()[1])


def _combine(rows: list[dict]) -> dict[str, float]:
    """A candidate's result: the mean of its runs' cost terms (scenario by scenario, seed by seed)."""
    out = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    out["check_failures"] = 0.0
    return out


def _checked(sources, values, seeds, corners) -> dict[str, Any]:
    """A candidate's check and calibrations: its result when the check fails, else its runs
    (``{"runs": [(calibrated scenario, seed), ...]}``, each for :func:`_work_run`).  A candidate that
    cannot run is a bad candidate, not a crash."""
    try:
        got = _prepare(sources, values, corners=corners)
    except Exception as e:
        return _failed(f"{type(e).__name__}: {e}")
    return got if isinstance(got, dict) else {"runs": [(sc, int(seed)) for sc in got for seed in seeds]}


def _work(sources, values, seeds, corners) -> dict[str, Any]:
    """:func:`_checked` in a worker."""
    return _checked(sources, values, seeds, corners)


def _work_run(sc, seed: int) -> dict[str, Any]:
    """:func:`_run` in a worker (a run that raises is the candidate's failure)."""
    try:
        return _run(sc, seed)
    except Exception as e:
        return _failed(f"{type(e).__name__}: {e}")


def _failed(why: str) -> dict[str, Any]:
    return {"J": EARLY_END_COST, **_NO_TERMS, "check_failures": math.nan, "error": why}


def parse_gains(text: str, sc) -> dict[str, float]:
    """``k1,k2s1,...`` → their values in ``sc``'s controller (checked: positive numbers).

    A plain name is a field of ``[controller.params]``; ``impedance.NAME`` and
    ``impedance.scaling.NAME`` (the fuzzy ranges, e.g. ``impedance.scaling.b_max``) are the
    impedance layer's, for the controllers that have one (not ``impedance.F_Ln``: measured, not tuned).
    """
    params = sc.controller_args.get("params")
    if params is None or not hasattr(params, "k2s1"):
        raise ConfigError(
            "controller.kind",
            sc.controller_kind,
            "",
            "an ARC-based controller (arc, drc, arfic, fixed_impedance) to tune",
        )
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ConfigError("--gains", text, "", "a comma-separated list of controller.params names")
    out = {}
    for n in names:
        if n == "impedance.F_Ln":
            raise ConfigError(
                "--gains",
                n,
                "",
                "a gain: the nominal load force is measured in advance ([D12]), "
                "and J's force term is the deviation from it",
            )
        if "." in n:
            head, *rest = n.split(".")
            obj = sc.controller_args.get(head) if head == "impedance" else None
            for key in rest:
                obj = getattr(obj, key, None) if obj is not None and not key.startswith("_") else None
            v = obj
        else:
            v = params.k3s1_value if n == "k3s1" else getattr(params, n, None)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            raise ConfigError(
                "--gains",
                n,
                "",
                "names of positive numbers of controller.params (e.g. "
                "k1,k2s1,k3s1,observer_pressure) or of the impedance layer (impedance.b_c, "
                "impedance.scaling.b_max)",
            )
        out[n] = float(v)
    return out


def tune(
    sources: Sequence[dict],
    names_values: dict[str, float],
    out: Path,
    *,
    seeds: Sequence[int] = (0, 1),
    generations: int = 15,
    popsize: int | None = None,
    sigma0: float = 0.4,
    seed: int = 1,
    jobs: int | None = None,
    force: bool = False,
    args: Sequence[str] = (),
    progress: Callable[[str], None] = print,
    corners: bool = False,
    executor: str = "local",
    scheduler: str | None = None,
) -> dict[str, Any]:
    """Run (or resume) the search of the module docstring into the folder ``out``.

    Candidates are evaluated on the sweep engine's warm workers (:class:`arfic.sweep.engine.LocalEngine`,
    or :class:`~arfic.sweep.engine.DaskEngine` with ``executor="dask"``).
    """
    from arfic.io import LongRunFolder, PartWriter, consolidate, digest, read_parts, read_table
    from arfic.io.files import atomic_write_text, write_json

    portable.warn_if_unpinned("tune (CMA-ES)")
    _require_cma()  # before the folder: cma itself loads later, while the starting gains run
    from arfic.analysis.check import check
    from arfic.simulation.scenario import parse_scenario
    from arfic.sweep.engine import DaskEngine, LocalEngine

    import tomli_w

    names = list(names_values)
    # libm per gain, not numpy's CPU-dispatched array exp/log: the same candidates on any CPU
    x0 = np.array([math.log(names_values[n]) for n in names])
    identity = {
        "scenarios": digest(list(sources)),
        "gains": names,
        "seeds": list(seeds),
        "generations": generations,
        "popsize": popsize,
        "sigma0": sigma0,
        "seed": seed,
        "corners": corners,
    }
    t0 = time.perf_counter()
    with LongRunFolder(out, command="tune", args=args, identity=identity, force=force) as lf:
        hist_dir = lf.path / "history"
        stored = read_parts(hist_dir) if hist_dir.is_dir() else None
        if (stored is None or not len(stored)) and (lf.path / "history.parquet").is_file():
            stored = read_table(lf.path / "history.parquet")
        done: dict[tuple[int, int], dict] = {}
        if stored is not None and len(stored):
            for i in range(len(stored)):
                done[(int(stored["generation"][i]), int(stored["index"][i]))] = {
                    k: float(stored[k][i]) for k in stored.columns
                }
        opts = {
            "seed": seed,
            "bounds": [list(x0 + math.log(0.1)), list(x0 + math.log(10.0))],
            "verbose": -9,
            "maxiter": generations,
        }
        if popsize:
            opts["popsize"] = popsize
        units = {"J": "", "e_rms": "m/s", "chatter": "V", "u_rms": "V", "F_rms": "N"}
        pw = PartWriter(hist_dir, units, rows_per_part=10_000)
        history = []

        def task(x) -> tuple:
            return (list(sources), {n: math.exp(float(xi)) for n, xi in zip(names, x)}, list(seeds), corners)

        # generation -1 is the starting gains, evaluated with the first generation: its check and
        # calibrations here, which also compiles the check's parts before the workers start (with the
        # corners' 16 checks: on a worker, like any candidate)
        first = [] if (-1, 0) in done else [(-1, 0, x0)]
        start_checked = _checked(*task(x0)) if first and not corners else None
        # warm workers of the sweep engine: each scenario's loops compiled once, here, before they start
        warm = [with_gains(src, names_values) for src in sources]
        for w in warm if start_checked is None else ():  # and the check's compiled parts
            try:
                check(parse_scenario(w))
            except ConfigError:
                pass  # the starting gains' own result says so
        engine = DaskEngine(jobs, warm, scheduler=scheduler) if executor == "dask" else LocalEngine(jobs, warm)
        with engine:
            ev = _Evaluations(engine)
            for gg, i, x in first:  # its runs started while cma loads here
                ev.add((gg, i), task(x), checked=start_checked)
            es = _import_cma().CMAEvolutionStrategy(x0, sigma0, opts)
            try:
                for g in range(generations):
                    X = es.ask()
                    todo = [(g, i, np.asarray(x)) for i, x in enumerate(X) if (g, i) not in done]
                    for gg, i, x in todo:
                        ev.add((gg, i), task(x))
                    todo = (first if g == 0 else []) + todo
                    # while the workers run: the previous generation's part file and manifest, and before
                    # the last one the plot's matplotlib (the search's end would wait for them)
                    if pw.flush() is not None:
                        lf.update()
                    if g == generations - 1:
                        importlib.import_module("matplotlib.figure")
                    for (gg, i, x), r in zip(todo, ev.wait([(gg, i) for gg, i, _ in todo])):
                        row = {
                            "generation": gg,
                            "index": i,
                            **{f"log_{n}": float(v) for n, v in zip(names, x)},
                            **{n: float(math.exp(v)) for n, v in zip(names, x)},
                            **{k: r.get(k, math.nan) for k in ("J", "e_rms", "chatter", "u_rms", "F_rms")},
                            "check_failures": r.get("check_failures", math.nan),
                        }
                        done[(gg, i)] = row
                        pw.append(row)
                    for i, x in enumerate(X):
                        stored_x = np.array([done[(g, i)][f"log_{n}"] for n in names])
                        if not np.allclose(stored_x, x, rtol=0, atol=1e-9):
                            raise ConfigError(
                                "--out",
                                str(out),
                                "",
                                "a folder of this same search (its stored candidates "
                                "differ from what the seeded search asks now)",
                            )
                    J = [done[(g, i)]["J"] for i in range(len(X))]
                    es.tell(X, J)
                    best = min(done.values(), key=lambda r: r["J"])
                    history.append((g, min(J), float(np.median(J)), best["J"]))
                    progress(f"tune: generation {g + 1}/{generations}: best J {min(J):.4g} (overall {best['J']:.4g})")
                    if es.stop() and "maxiter" not in es.stop():
                        break
            finally:
                pw.flush()  # the finished generations, also when interrupted
        pw.close()
        consolidate(hist_dir, lf.path / "history.parquet")
        start = done[(-1, 0)]
        best = min(done.values(), key=lambda r: r["J"])
        tuned = {n: best[n] for n in names}
        (lf.path / "tuned").mkdir(exist_ok=True)
        for k, s in enumerate(sources):
            text = tomli_w.dumps(with_gains(s, tuned))
            atomic_write_text(lf.path / "tuned" / f"{s.get('name', f'scenario{k}')}.toml", text)
            if k == 0:
                atomic_write_text(lf.path / "scenario.toml", text)
        summary = {
            "gains": {n: {"start": names_values[n], "tuned": tuned[n]} for n in names},
            "executor": executor,
            "workers": engine.jobs,
            "J_start": start["J"],
            "J_tuned": best["J"],
            "ratio": best["J"] / start["J"],
            "terms_start": {k: start[k] for k in units},
            "terms_tuned": {k: best[k] for k in units},
            "evaluations": len(done),
            "seeds": list(seeds),
            "weights": WEIGHTS,
            "seconds": time.perf_counter() - t0,
        }
        write_json(lf.path / "tune.json", summary)
        _plot(lf.path / "convergence.png", read_table(lf.path / "history.parquet"))
        lf.finish()
    return summary


#: What ``import cma`` pulls in that the search does not use: its plotting (pyplot) and the scipy.stats
#: that only its surrogate fitness models read (kendalltau; they fall back to their own).  Half of a
#: tune's start-up on the 2-core machine (2.2 s and 1.6 s of 4.5 s at load 10, ``python -X importtime``).
_CMA_UNUSED = ("matplotlib.pyplot", "scipy.stats")


def _require_cma() -> None:
    """Raise :func:`~arfic.core.errors.need`'s error when cma is not installed, without importing it."""
    import importlib.util
    import sys

    from arfic.core.errors import need

    if sys.modules.get("cma", 0) is None or importlib.util.find_spec("cma") is None:
        need("cma", "analysis")


def _import_cma():
    """``cma`` (the 'analysis' extra) imported without :data:`_CMA_UNUSED` where nothing else loaded them
    yet: those imports are refused while cma's modules load, then allowed again."""
    import sys
    import warnings

    from arfic.core.errors import need

    if sys.modules.get("cma") is not None:
        return sys.modules["cma"]
    hidden = [m for m in _CMA_UNUSED if m not in sys.modules]
    for m in hidden:
        sys.modules[m] = None  # type: ignore[assignment]  # an import of it raises ImportError
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Could not import matplotlib.pyplot")
            return need("cma", "analysis")
    finally:
        for m in hidden:
            if sys.modules.get(m, 0) is None:
                del sys.modules[m]


class _Evaluations:
    """Candidates evaluated on ``engine``'s workers, in tasks of two kinds: a candidate's check and
    calibrations (:func:`_work`), then each of its runs (:func:`_work_run`), submitted as soon as its
    check is done.  The workers stay busy to a generation's end whatever the population size: its last
    tasks are runs, not whole candidates (7 candidates of 2 runs on 2 workers: at most a run's time idle,
    not a candidate's).  Each candidate's result is the same whichever worker ran what ([D34]).

    A worker that dies takes the pool's other running tasks with it: the candidates without a result
    run again one at a time on a fresh pool, so that only a candidate that kills its worker alone
    gets the failure as its result.
    """

    def __init__(self, engine) -> None:
        self.engine = engine
        self.tasks: dict = {}  # key -> (sources, values, seeds, corners), until its result is taken
        self._results: dict = {}
        self._runs: dict = {}  # key -> its runs' rows, None until each is done
        self._events: queue.SimpleQueue = queue.SimpleQueue()  # (key, run index or None, future), when done
        self._broken = False

    def add(self, key, task: tuple, checked: dict | None = None) -> None:
        """Start evaluating the candidate ``task`` (the arguments of :func:`_work`) under ``key``; ``checked``:
        its :func:`_checked` done already (its runs go to the workers)."""
        self.tasks[key] = task
        if not self._broken:
            try:
                if checked is None:
                    self._submit(_work, task, key, None)
                else:
                    self._checked(key, checked)
            except BrokenProcessPool:  # a worker died while the generation was being submitted
                self._broken = True

    def wait(self, keys: list) -> list[dict[str, Any]]:
        """The results of ``keys`` (each added before), when all are done."""
        try:
            while not self._broken and any(k not in self._results for k in keys):
                self._take(*self._events.get())
        except BrokenProcessPool:
            self._broken = True
        if self._broken:
            self._alone()
        out = [self._results.pop(k) for k in keys]
        for k in keys:
            del self.tasks[k]
        return out

    def _submit(self, fn, args: tuple, key, j) -> None:
        events = self._events
        self.engine.call(fn, *args).add_done_callback(lambda f: events.put((key, j, f)))

    def _take(self, key, j, f) -> None:
        if key in self._results:  # a candidate with a failed run already
            return
        try:
            r = f.result()
        except BrokenProcessPool:
            raise
        except Exception as e:  # a Dask worker lost on every attempt (KilledWorker)
            self._results[key] = _failed(f"{type(e).__name__}: {e}")
            return
        if j is None:
            self._checked(key, r)
            return
        rows = self._runs[key]
        rows[j] = r
        if all(x is not None for x in rows):
            errors = [x for x in rows if "error" in x]
            self._results[key] = errors[0] if errors else _combine(rows)
            del self._runs[key]

    def _checked(self, key, r: dict[str, Any]) -> None:
        if "runs" not in r:  # the check failed, or the candidate could not run
            self._results[key] = r
            return
        self._runs[key] = [None] * len(r["runs"])
        for j, run in enumerate(r["runs"]):
            self._submit(_work_run, run, key, j)

    def _alone(self) -> None:
        """Every added candidate without a result, again, one at a time on a fresh pool."""
        self.engine.restart()
        for key in [k for k in self.tasks if k not in self._results]:
            self._events, self._broken = queue.SimpleQueue(), False  # the dead pool's events are dropped
            self._runs.pop(key, None)
            try:
                self._submit(_work, self.tasks[key], key, None)
                while key not in self._results:
                    self._take(*self._events.get())
            except BrokenProcessPool:
                self._results[key] = _failed("the worker evaluating this candidate died, also when it ran alone")
                self.engine.restart()
        self._events, self._broken = queue.SimpleQueue(), False


def _evaluate_all(engine, tasks: list[tuple]) -> list[dict[str, Any]]:
    """Every task (the arguments of :func:`_work`) evaluated on ``engine``'s workers (:class:`_Evaluations`)."""
    ev = _Evaluations(engine)
    for k, task in enumerate(tasks):
        ev.add(k, task)
    return ev.wait(list(range(len(tasks))))


def _plot(path: Path, hist) -> None:
    from matplotlib.figure import Figure
    from matplotlib.ticker import LogFormatter

    g = np.asarray(hist["generation"])
    J = np.asarray(hist["J"])
    gens = sorted(set(int(x) for x in g if x >= 0))
    best = [np.min(J[g == k]) for k in gens]
    med = [np.median(J[g == k]) for k in gens]
    fig = Figure(figsize=(6, 3.5))
    ax = fig.subplots()
    ax.semilogy(gens, med, "o-", ms=3, label="median of the generation")
    ax.semilogy(gens, np.minimum.accumulate(best), "s-", ms=3, label="best so far")
    if np.any(g < 0):
        ax.axhline(float(J[g < 0][0]), color="k", lw=0.8, ls="--", label="starting gains")
    ax.set_xlabel("generation")
    ax.set_ylabel("cost J")
    # plain tick labels (1e-1, not mathtext's 10⁻¹) and fixed margins: mathtext's first use and
    # tight_layout were 1.2 s of a tune's fixed cost
    ax.yaxis.set_major_formatter(LogFormatter())
    ax.yaxis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(2, 0.4)))
    ax.legend()
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.14, top=0.96)
    fig.savefig(path, dpi=110)
