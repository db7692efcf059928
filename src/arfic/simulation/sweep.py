"""Parameter sweeps: one scenario over a grid of values, run in parallel.

``arfic sweep SCENARIO --vary plant_scale.m=0.7,1.0,1.3 --vary load.u_L=-1,-2 --out DIR``
runs the full grid (here 3 × 2 scenarios) and writes ``DIR/sweep.csv``, one
row per grid point: the varied values, then the run's metrics
(:func:`arfic.simulation.metrics.compute_metrics`).

* :func:`parse_vary` turns the ``--vary`` strings into an ordered grid.
* :func:`expand_grid` sets each combination of values (dotted keys, tables
  created as needed) in a deep copy of the raw scenario mapping and validates
  **every** point with :func:`~arfic.simulation.scenario.parse_scenario` before
  anything runs, so a bad value fails in milliseconds, not after an hour.
* :func:`run_sweep` runs the scenarios in a process pool (spawn start method:
  safe with numba's threading layer; workers get plain dicts and compile once,
  from numba's disk cache).  Results come back in input order.  A run that ends
  early (stroke end, divergence, a calibration that cannot complete) is a row
  with its ``event`` and ``error``, not a crash.
* :func:`run_sweep_file` does all of it and writes the CSV atomically.

Runs are deterministic (seeded sensor noise), so the metrics do not depend on
the number of worker processes.
"""

from __future__ import annotations

import copy
import csv
import io
import itertools
import math
import multiprocessing
import os
import re
import tomllib
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from arfic.errors import ConfigError
from arfic.report.files import format_cell

_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_INT = re.compile(r"^[+-]?\d+$")


def _parse_value(text: str) -> Any:
    """``"3"`` -> 3, ``"-0.7"``/``"1e-3"`` -> float, ``"true"``/``"false"`` -> bool, else the string."""
    s = text.strip()
    if len(s) >= 2 and s[0] == s[-1] and s[0] in "'\"":
        return s[1:-1]
    if _INT.match(s):
        return int(s)
    try:
        return float(s)
    except ValueError:
        pass
    if s.lower() in ("true", "false"):
        return s.lower() == "true"
    return s


def parse_vary(vary: Sequence[str]) -> dict[str, list]:
    """The ``--vary KEY=V1,V2,...`` options as an ordered ``{dotted key: [values]}``.

    Numbers become int or float, ``true``/``false`` booleans, anything else a
    string (quotes optional, e.g. ``controller.kind=arc,arfic``).

    Raises
    ------
    ConfigError
        No ``=``, an empty or malformed key, a repeated key, an empty value or
        a non-finite number; the error names the key.
    """
    grid: dict[str, list] = {}
    for item in vary:
        if not isinstance(item, str) or "=" not in item:
            raise ConfigError("--vary", item, "", "KEY=V1,V2,... (e.g. plant_scale.m=0.7,1.0,1.3)")
        key, _, values = item.partition("=")
        key = key.strip()
        if not _KEY.match(key):
            raise ConfigError(f"--vary {key or '(empty key)'}", item, "",
                              "a dotted scenario key such as plant_scale.m or load.u_L")
        if key in grid:
            raise ConfigError(f"--vary {key}", item, "", "each key given once")
        parts = [v.strip() for v in values.split(",")]
        if not values.strip() or any(p == "" for p in parts):
            raise ConfigError(f"--vary {key}", values, "", "a comma-separated list of values, none empty")
        vals = [_parse_value(p) for p in parts]
        for v in vals:
            if isinstance(v, float) and not math.isfinite(v):
                raise ConfigError(f"--vary {key}", v, "", "finite numbers")
        grid[key] = vals
    return grid


def _set_dotted(data: dict, key: str, value: Any) -> None:
    parts = key.split(".")
    node = data
    for i, part in enumerate(parts[:-1]):
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        elif not isinstance(nxt, dict):
            raise ConfigError(key, value, "", f"a key inside a table, but {'.'.join(parts[:i + 1])} "
                                              f"is {nxt!r}, not a table")
        node = nxt
    node[parts[-1]] = value


def _plain(obj: Any) -> Any:
    """A deep copy as plain dicts/lists (picklable, mutable)."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return copy.deepcopy(obj)


def expand_grid(base: Mapping[str, Any], grid: Mapping[str, Sequence[Any]], name: str = "scenario"
                ) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """Every combination of ``grid`` set in a copy of ``base``: ``[(varied values, scenario dict)]``.

    The first key varies slowest (``itertools.product`` order).  Each scenario
    is validated with :func:`~arfic.simulation.scenario.parse_scenario` before
    this returns.

    Raises
    ------
    ConfigError
        A key that cannot be set, or a grid point that is not a valid
        scenario (the message says which point).
    """
    from arfic.simulation.scenario import parse_scenario

    keys = list(grid)
    for k in keys:
        if not _KEY.match(k):
            raise ConfigError(f"--vary {k}", k, "", "a dotted scenario key such as plant_scale.m")
        if len(grid[k]) == 0:
            raise ConfigError(f"--vary {k}", list(grid[k]), "", "at least one value")
    points = []
    for combo in itertools.product(*(list(grid[k]) for k in keys)):
        varied = dict(zip(keys, combo))
        data = _plain(base)
        for k, v in varied.items():
            _set_dotted(data, k, _plain(v))
        try:
            parse_scenario(data, name=name)
        except ConfigError as e:
            where = ", ".join(f"{k}={v!r}" for k, v in varied.items())
            raise ConfigError(e.field, e.value, e.unit, f"{e.allowed} (sweep point {where})") from None
        points.append((varied, data))
    return points


def _run_one(data: dict, name: str) -> dict[str, Any]:
    """Worker: parse and run one scenario; failures become a row, not an exception."""
    from arfic.simulation.scenario import parse_scenario

    try:
        sc = parse_scenario(data, name=name)
        res, metrics = sc.run()
    except ConfigError as e:  # e.g. a calibration run that hits a stroke end
        return {"scenario": str(data.get("name", name)), "event": "config_error", "error": str(e)}
    row = dict(metrics)
    row["error"] = res.message
    return row


def _warm_up(data: dict, name: str) -> None:
    """Run the first scenario for two control periods here, before any worker starts.

    If numba's disk cache is cold (arfic's source changed since the last run),
    this compiles the kernels once and writes the cache; otherwise every worker
    would compile them at the same time.  With a warm cache it costs a few
    tenths of a second.
    """
    from arfic.simulation.scenario import parse_scenario

    try:
        short = _plain(data)
        rate = float(short.get("control_rate", 1000.0))
        short["duration"] = 2.0 / rate
        cal = short.setdefault("calibration", {})
        if isinstance(cal, dict):
            cal["duration"], cal["window"] = 2.0 / rate, 1.0 / rate
        parse_scenario(short, name=name).run()
    except Exception:  # only a warm-up: the real run reports any problem
        pass


def _init_worker() -> None:
    # One process per core already: keep numba from oversubscribing.
    try:
        import numba

        numba.set_num_threads(1)
    except Exception:  # pragma: no cover - best effort only
        pass


def run_sweep(scenarios: Iterable[Mapping[str, Any] | tuple[Mapping[str, Any], Mapping[str, Any]]],
              jobs: int | None = None, progress: bool = True, name: str = "scenario",
              start_method: str = "spawn") -> list[dict[str, Any]]:
    """Run scenarios (raw mappings, or ``(varied, mapping)`` pairs from :func:`expand_grid`).

    Parameters
    ----------
    jobs : int, optional
        Worker processes; default all cores.  ``1`` runs in this process.
    progress : bool
        Show a tqdm progress bar.
    start_method : {"spawn", "forkserver", "fork"}
        How worker processes start.  "spawn" (default, every platform) pays
        about a second per worker to import arfic and load numba's cache;
        "fork" (POSIX) inherits the parent's loaded code and starts at once, but
        is unsafe if the parent has started threads (e.g. numba's parallel
        threading layer).

    Returns
    -------
    list of dict
        One row per scenario, in input order: the varied values (pairs only),
        then the metrics.  A run that ends early carries its ``event``.
    """
    items: list[tuple[dict, dict]] = []
    for s in scenarios:
        if isinstance(s, tuple):
            items.append((dict(s[0]), _plain(s[1])))
        else:
            items.append(({}, _plain(s)))
    n = len(items)
    if jobs is None:
        try:
            jobs = len(os.sched_getaffinity(0))
        except AttributeError:  # not Linux
            jobs = os.cpu_count() or 1
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError("--jobs", jobs, "", "an integer >= 1")
    jobs = max(1, min(jobs, n))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n, desc="sweep", unit="run")
    results: list[dict | None] = [None] * n
    try:
        if jobs == 1:
            for i, (_, data) in enumerate(items):
                results[i] = _run_one(data, name)
                if bar is not None:
                    bar.update(1)
        else:
            if start_method not in multiprocessing.get_all_start_methods():
                raise ConfigError("start_method", start_method, "",
                                  f"one of {multiprocessing.get_all_start_methods()}")
            ctx = multiprocessing.get_context(start_method)
            _warm_up(items[0][1], name)
            with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker) as ex:
                futs = {ex.submit(_run_one, data, name): i for i, (_, data) in enumerate(items)}
                for f in as_completed(futs):
                    results[futs[f]] = f.result()
                    if bar is not None:
                        bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return [{**varied, **row} for (varied, _), row in zip(items, results)]


def _cell(v: Any) -> str:
    """A CSV cell: floats at full precision, non-finite and missing values empty."""
    return repr(v) if isinstance(v, (dict, list)) else format_cell(v, "{!r}", nonfinite="")


def rows_to_csv(rows: Sequence[Mapping[str, Any]], first: Sequence[str] = ()) -> str:
    """CSV text: a ``run`` index, the ``first`` columns, then every other key in order of appearance."""
    cols: list[str] = list(first)
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["run", *cols])
    for i, r in enumerate(rows):
        w.writerow([i, *(_cell(r.get(c)) for c in cols)])
    return buf.getvalue()


def run_sweep_file(scenario_path: str | Path, grid: Mapping[str, Sequence[Any]], out_dir: str | Path,
                   jobs: int | None = None, progress: bool = True) -> Path:
    """Validate the whole grid, run it, and write ``out_dir/sweep.csv`` atomically; returns its path."""
    from arfic.report.files import atomic_write_text

    p = Path(scenario_path)
    try:
        base = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise ConfigError("scenario", str(p), "", f"a readable file ({e.strerror})") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError("scenario", str(p), "", f"valid TOML ({e})") from None
    points = expand_grid(base, grid, name=p.stem)
    rows = run_sweep(points, jobs=jobs, progress=progress, name=p.stem)
    return atomic_write_text(Path(out_dir) / "sweep.csv", rows_to_csv(rows, first=list(grid)))
