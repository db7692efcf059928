"""``arfic sweep``: a whole sweep into a result folder that survives interruption and resumes."""

from __future__ import annotations

import itertools
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from arfic.core.errors import ConfigError, message
from arfic.sweep.engine import (
    DaskEngine,
    LocalEngine,
    WarmUpError,
    check_executor,
    compiled_here,
    default_jobs,
    run_point,
    warm_up,
)
from arfic.sweep.spec import Plan, Requirement, structure
from arfic.sweep.store import PARTS, Columns, finished_rows, write_results
from arfic.sweep.summary import finite, import_figure, write_summary

#: Row keys that describe how a point ran, not what it computed (left out of the resume check).
_HOW = {"attempts", "worker_error"}


class ResumeMismatch(ConfigError):
    """A rerun of a finished point does not reproduce its stored row."""


@dataclass
class Outcome:
    """What :func:`run_plan` did."""

    status: str  # "complete" or "incomplete"
    rows: list[dict[str, Any]]  # every finished row, by point
    summary: dict[str, Any]
    resumed: int = 0  # rows found in the folder
    ran: int = 0  # points run now
    timings: dict[str, float] = field(default_factory=dict)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def check_resume(plan: Plan, cols: Columns, stored: Mapping[int, Mapping[str, Any]]) -> int | None:
    """Rerun the first stored point here; raise :class:`ResumeMismatch` unless its row is identical."""
    if not stored:
        return None
    i = min(stored)
    row = cols.row(
        {
            "point": i,
            "grid": i // plan.n,
            "sample": i % plan.n,
            **plan.inputs[i],
            **run_point(plan.scenarios[i], plan.name),
        }
    )
    old = stored[i]
    for k, v in row.items():
        if k not in _HOW and not _same(v, old.get(k)):
            raise ResumeMismatch(
                "--out",
                f"point {i}",
                "",
                f"a folder whose finished points this code reproduces, but a rerun of "
                f"point {i} gives {k} = {v!r} where the folder has {old.get(k)!r} (the code or its environment "
                "changed since); use --force to start over",
            )
    return i


def _warm_points(plan: Plan, pending: Sequence[int]) -> tuple[float, list[dict], list[dict[str, Any]]]:
    """One point of each structure among ``pending`` run shortened here (:func:`warm_up`):
    ``(wall time [s], those points, their metrics rows)``.

    A point that cannot run (its warm-up raises a ConfigError, e.g. a calibration
    that hits a stroke end) becomes a ``config_error`` row later; the next point of
    its structure warms up instead.  When no point can run, the first error is raised.
    """
    t0 = time.perf_counter()
    warm, rows, seen, failed, first_error = [], [], set(), set(), None
    reps = plan.representatives
    # the representatives first (one point of each structure), then, only for a structure whose
    # representative cannot run, the pending points until one of that structure can
    for n_tried, i in enumerate(itertools.chain(reps, pending or [0])):
        if n_tried >= len(reps) and not failed:
            break
        s = structure(plan.scenarios[i])
        if s in seen or (n_tried >= len(reps) and s not in failed):
            continue
        try:
            rows += warm_up([plan.scenarios[i]], plan.name)[1]
        except WarmUpError as e:
            if not isinstance(e.__cause__, ConfigError):
                raise
            first_error = first_error or e
            failed.add(s)
            continue
        seen.add(s)
        failed.discard(s)
        warm.append(plan.scenarios[i])
    if not warm:
        raise first_error
    return time.perf_counter() - t0, warm, rows


def run_plan(
    plan: Plan,
    out: str | Path,
    *,
    requirements: Sequence[Requirement] = (),
    jobs: int | None = None,
    executor: str = "local",
    scheduler: str | None = None,
    keep_timeseries: bool = False,
    force: bool = False,
    progress: bool = True,
    args: Sequence[str] = (),
    start_method: str | None = None,
    flush_s: float = 1.0,
    on_row: Callable[[int, dict], None] | None = None,
) -> Outcome:
    """Run ``plan`` into the folder ``out`` (see :mod:`arfic.sweep.store` for its layout).

    Finished rows go to a closed part file at least every ``flush_s`` seconds.
    An interruption (KeyboardInterrupt, SystemExit from SIGTERM) stops the
    workers, keeps every part written, leaves the manifest ``incomplete`` and
    propagates.  The same sweep over the same folder resumes: finished points
    are skipped and the first of them is rerun to check it is identical.

    Raises
    ------
    arfic.io.FolderError
        ``out`` holds something else (and ``force`` is not given).
    ResumeMismatch
        A finished point does not reproduce.
    WarmUpError
        The warm-up failed in this process or a worker.
    """
    from arfic.io import LongRunFolder, PartWriter, digest, provenance

    if executor not in ("local", "dask"):
        raise ConfigError("--executor", executor, "", "'local' or 'dask'")
    t0 = time.perf_counter()
    identity = {**plan.identity(), "keep_timeseries": bool(keep_timeseries)}
    lf = LongRunFolder(
        out,
        command="sweep",
        args=args,
        identity={"sweep": digest(identity)},
        force=force,
        scenario_digest=digest(plan.base),
    )
    out = lf.path
    timings = lf.timings
    with lf:
        lf.extra["sweep"] = {k: v for k, v in identity.items() if k != "scenario"}
        lf.extra["points"] = len(plan)
        stored = finished_rows(out) if lf.resumed else {}
        pending = [i for i in range(len(plan)) if i not in stored]
        timings["warm_up_s"], warm, warm_rows = _warm_points(plan, pending)  # each loop compiled once, here
        lf.extra["compiled"] = {"here": compiled_here()}
        every = list(plan.inputs)  # each built on access: once
        inputs = {c: [p[c] for p in every] for c in every[0]}
        cols = Columns(inputs, warm_rows[0])
        prov = provenance(seed=plan.seed, scenario=plan.base, sweep=lf.extra["sweep"])
        lf.extra["resume_check_point"] = check_resume(plan, cols, stored)
        lf.extra["resumed_rows"] = len(stored)
        rows: dict[int, dict[str, Any]] = dict(stored)
        if pending:
            if keep_timeseries:
                (out / "timeseries").mkdir(exist_ok=True)
            engine: Any
            # no more workers than points to run (--jobs 99 for 2 points started 99)
            jobs = min(default_jobs() if jobs is None else jobs, len(pending))
            if executor == "dask":
                engine = DaskEngine(jobs=jobs, warm=warm, name=plan.name, scheduler=scheduler)
            else:
                engine = LocalEngine(jobs=jobs, warm=warm, name=plan.name, start_method=start_method, warm_here=False)
            timings["engine_start_s"] = engine.start_s
            lf.extra["compiled"]["workers"] = sorted(getattr(engine, "worker_compiles", {}).values())
            lf.extra.update(executor=executor, jobs=engine.jobs)
            pw = PartWriter(out / PARTS, cols.units, prov, rows_per_part=10**9)
            unwritten: list[dict[str, Any]] = []  # finished rows not in a part file yet

            def write_part() -> None:
                """The unwritten rows as the next part file (typed columns at once: the same file as row by row)."""
                if unwritten:
                    pw.append(cols.columns(unwritten))
                    unwritten.clear()
                pw.flush()

            bar = None
            try:
                if progress:
                    if "IPython" in sys.modules:  # a notebook's widget
                        from tqdm.auto import tqdm
                    else:  # tqdm.auto's choice outside a notebook, without its asyncio import (0.03-0.06 s)
                        from tqdm import tqdm

                    tqdm.monitor_interval = 0  # no monitor thread: workers may be forked again after a death
                    bar = tqdm(total=len(plan), initial=len(stored), desc="sweep", unit="run")
                last = time.monotonic()
                t_run = time.perf_counter()
                ts = (
                    (lambda i: str(out / "timeseries" / f"point-{i:05d}.parquet"))
                    if keep_timeseries
                    else (lambda i: None)
                )
                for i, r in engine.map(((i, plan.scenarios[i], ts(i)) for i in pending), total=len(pending)):
                    if "first_result_s" not in timings:
                        timings["first_result_s"] = time.perf_counter() - t0
                        lf.extra["first_result_unix_s"] = time.time()
                    row = cols.row({"point": i, "grid": i // plan.n, "sample": i % plan.n, **every[i], **r})
                    rows[i] = row
                    unwritten.append(row)
                    if on_row is not None:
                        on_row(i, row)
                    if len(rows) == len(stored) + 1:  # while the workers run, not alone after the last point
                        import_figure()
                    if bar is not None:
                        bar.update(1)
                    if time.monotonic() - last >= flush_s:
                        write_part()
                        last = time.monotonic()
                timings["run_s"] = time.perf_counter() - t_run
                lf.extra["worker_restarts"] = engine.restarts
            finally:
                if bar is not None:
                    bar.close()
                engine.close()
                write_part()  # on an interruption too: every finished row stays
        ordered = [rows[i] for i in sorted(rows)]
        write_results(out, cols, ordered, prov)
        summary = write_summary(
            out,
            ordered,
            plan.columns,
            requirements,
            {"scenario": plan.name, "n": plan.n, "seed": plan.seed, "notices": plan.notices},
        )
        timings["total_s"] = time.perf_counter() - t0
        lf.finish()
    return Outcome(
        status="complete", rows=ordered, summary=summary, resumed=len(stored), ran=len(pending), timings=dict(timings)
    )


def load_base(path: str | Path) -> dict[str, Any]:
    """A scenario file as a plain mapping, read with bounded time and memory (:func:`arfic.io.bounded.read_toml`)."""
    from arfic.io.bounded import read_toml

    return read_toml(path, what="scenario")


def sweep_command(
    scenario: Path,
    *,
    vary: Sequence[str],
    sample: Sequence[str],
    n: int,
    seed: int | None,
    require: Sequence[str],
    min_yield: float,
    jobs: int | None,
    executor: str,
    scheduler: str | None,
    keep_timeseries: bool,
    force: bool,
    out: Path,
    args: Sequence[str],
    echo: Callable[..., None],
) -> int:
    """``arfic sweep``: validate everything, run, print the yields; returns the exit status (0 or 1).

    Bad input raises :class:`ConfigError` before any work (the CLI's exit 2).
    """
    from arfic.sweep.spec import expand, parse_require, parse_sample, parse_vary
    from arfic.sweep.store import METRIC_UNITS

    if not (isinstance(min_yield, (int, float)) and 0.0 <= min_yield <= 1.0):
        raise ConfigError("--min-yield", min_yield, "", "a fraction in [0, 1]")
    if jobs is not None and jobs < 1:
        raise ConfigError("--jobs", jobs, "", "an integer >= 1")
    reqs = parse_require(require, sorted(METRIC_UNITS))
    check_executor(executor, scheduler)
    plan = expand(
        load_base(scenario),
        parse_vary(vary),
        parse_sample(sample),
        n=n,
        seed=seed,
        name=Path(scenario).stem,
        source=str(scenario),
    )
    for note in plan.notices:
        echo(message("note", f"{note}"), err=True)
    res = run_plan(
        plan,
        out,
        requirements=reqs,
        jobs=jobs,
        executor=executor,
        scheduler=scheduler,
        keep_timeseries=keep_timeseries,
        force=force,
        args=args,
    )
    events = res.summary["events"]
    bad = len(res.rows) - events.get("completed", 0)
    what = f"{len(res.rows)} points" + (
        f" ({res.resumed} found in {out}; the first of them rerun: identical)" if res.resumed else ""
    )
    echo(f"{plan.name}: {what}; " + ", ".join(f"{k} {v}" for k, v in sorted(events.items())))
    status = 0
    for y in res.summary["yields"]:
        low = y["yield"] < min_yield
        echo(
            f"  yield {y['requirement']}: {y['passed']}/{y['n']} = {y['yield']:.4g} "
            f"(95 % Wilson [{y['wilson95_low']:.4g}, {y['wilson95_high']:.4g}])"
            + (f" < --min-yield {min_yield:g}" if low else "")
        )
        status |= int(low)
    done = [row for row in res.rows if row.get("event") == "completed"]
    for r in reqs:  # a metric that does not apply (θ̂ of PI, an open loop's tracking error, event_time) is n/a
        if done and not any(finite(row.get(r.metric)) for row in done):
            echo(
                message(
                    "note",
                    f"{r.metric} has no value in any completed run (it does not apply to them), "
                    f"so '{r.text()}' holds in none",
                ),
                err=True,
            )
    if bad and not reqs:
        kinds = ", ".join(sorted(k for k in events if k != "completed"))
        echo(
            message(
                "warning",
                f"{bad} of {len(res.rows)} runs did not complete ({kinds}); see the event column "
                f"of {out / 'results.parquet'}",
            ),
            err=True,
        )
        status = 1
    echo(f"results in {out} (results.parquet, summary.html)")
    return status
