"""The ``arfic`` command line."""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import sys
import warnings
from pathlib import Path

from arfic.core import portable

portable.pin()  # numpy's BLAS kernels and SIMD loops chosen for any CPU, before numpy loads ([D39])

# Importing numba, pyarrow, ... and setting up numba's CPU target create about a million
# long-lived objects, which the collector's default thresholds rescan some 300 times in a warm
# `arfic run` (0.13 s of CPU): fewer young collections while the modules load, then (_imported)
# the loaded modules' objects leave the collector's view and the default thresholds return, so a
# cold compile's garbage is collected as usual.
_GC_DEFAULT = gc.get_threshold()
gc.set_threshold(10_000, 10, 10)
_FROZEN = False


def _imported() -> None:
    """The command's modules are loaded: move their objects out of the collector's scans (once)."""
    global _FROZEN
    if not _FROZEN:
        gc.freeze()
        _FROZEN = True
    gc.set_threshold(*_GC_DEFAULT)


import click  # noqa: E402
import tomli_w  # noqa: E402

from arfic.core.errors import ConfigError, ConfigNote, MissingExtra, message  # noqa: E402
from arfic.core.options import OutFolder, ScenarioFile, import_option  # noqa: E402


def _fail(msg: str) -> None:
    click.echo(message("error", msg), err=True)
    sys.exit(2)


@contextlib.contextmanager
def _in_file(scenario: Path):
    """A refusal of one of ``scenario``'s values names the file first, as the scenario's other errors do."""
    try:
        yield
    except ConfigError as e:
        if e.source:
            raise
        raise ConfigError(e.field, e.value, e.unit, e.allowed, source=str(scenario), context=e.context) from None


def _terminate(signum, frame) -> None:
    # SIGTERM as an exception, so half-written temporary files are removed on the way out.
    raise SystemExit(128 + signum)


def _note_or(show):
    """A ``warnings.showwarning`` printing a :class:`ConfigNote` as one ``arfic: note:`` line, others with ``show``."""

    def showwarning(msg, category, filename, lineno, file=None, line=None):
        if issubclass(category, ConfigNote):
            click.echo(message("note", msg), err=True)
        else:
            show(msg, category, filename, lineno, file, line)

    return showwarning


class _Group(click.Group):
    """One line on stderr, never a traceback, for what a user meets while a command writes.

    Bad input (:class:`ConfigError`, :class:`~arfic.io.FolderError`) exits 2;
    SIGINT 130, SIGTERM 143 (as ``SystemExit(143)`` from :func:`_terminate`);
    an ``OSError`` while working (full disk, permissions) exits 1.  A one-shot
    command's :class:`~arfic.io.ResultFolder` has already left ``--out`` as it was.
    """

    def main(self, *args, **kwargs):
        # Click's own refusals (unknown option, missing argument) as one line too.
        kwargs["standalone_mode"] = False
        try:
            super().main(*args, **kwargs)
        except click.exceptions.Exit as e:
            sys.exit(e.exit_code)
        except click.ClickException as e:
            click.echo(message("error", e.format_message()), err=True)
            sys.exit(e.exit_code)
        except click.exceptions.Abort:
            click.echo(message("error", "aborted"), err=True)
            sys.exit(1)
        sys.exit(0)

    def invoke(self, ctx):
        from arfic.io.folders import FolderError, describe_error

        try:
            with warnings.catch_warnings():
                warnings.showwarning = _note_or(warnings.showwarning)
                return super().invoke(ctx)
        except (ConfigError, FolderError, MissingExtra) as e:
            click.echo(message("error", e), err=True)
            sys.exit(2)
        except KeyboardInterrupt:
            click.echo(
                message("error", "interrupted (SIGINT); finished results kept, unfinished ones removed"), err=True
            )
            sys.exit(130)
        except SystemExit as e:
            if e.code == 128 + signal.SIGTERM:
                click.echo(
                    message("error", "terminated (SIGTERM); finished results kept, unfinished ones removed"), err=True
                )
            raise
        except BrokenPipeError:  # the reader of our output left (`arfic scenarios list | head`): stop quietly
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            sys.exit(128 + signal.SIGPIPE)
        except OSError as e:
            click.echo(message("error", describe_error(e)), err=True)
            sys.exit(1)


def _version(ctx, param, value) -> None:
    if not value or ctx.resilient_parsing:
        return
    from arfic import __version__
    from arfic.io.provenance import git_commit

    commit, dirty = git_commit()
    click.echo(f"arfic {__version__} (commit {commit or 'unknown'}{', modified' if dirty else ''})")
    ctx.exit()


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.option(
    "--version",
    is_flag=True,
    expose_value=False,
    is_eager=True,
    callback=_version,
    help="Show the version and the git commit it was built from, and exit.",
)
def main() -> None:
    """Adaptive robust fuzzy impedance control of an electro-hydraulic actuator."""
    signal.signal(signal.SIGTERM, _terminate)


def _process_age() -> float | None:
    """Seconds since this process started (Linux /proc; None elsewhere): start-up before main()."""
    try:
        start_ticks = float(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return max(0.0, uptime - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return None


def _wrote(out: Path, files: list[str]) -> None:
    """The last line of every command that writes: what and where."""
    click.echo(f"wrote {', '.join(files)} to {out}")


#: ``arfic run --help``'s list of exit statuses (``\b``: Click keeps the lines as they are).
RUN_EXIT = """\b
Exit status:
  0    the run completed (also one that went on on a contact end stop)
  1    it ended early (a stroke end, a diverged state) or the controller
       latched a fault; or writing failed (full disk, permissions)
  2    bad input (the scenario, an option, --out), before any work, or a
       calibration the scenario asks for that fails its check, before the run
  130  interrupted (SIGINT); 143: terminated (SIGTERM)
On 1 for writing, 2, 130 and 143 a previous --out is left as it was."""


@main.command(epilog=RUN_EXIT)
@import_option
@click.argument("scenario", type=ScenarioFile())
@click.option(
    "--out",
    "out",
    type=OutFolder(),
    required=True,
    help="Folder for timeseries.parquet, metrics.json, scenario.toml and manifest.json.",
)
@click.option(
    "--record",
    "record",
    default=None,
    metavar="NAMES",
    help="Signals to record, comma-separated (default: all; t always). E.g. v,u,F_L,xs_dot.",
)
@click.option(
    "--record-every",
    "record_every",
    type=float,
    default=None,
    metavar="SECONDS",
    help="Record one sample every SECONDS (a multiple of the control period); metrics still use every period.",
)
@click.option("--csv", "csv", is_flag=True, help="Write timeseries.csv instead of timeseries.parquet.")
@click.option("--force", is_flag=True, help="Replace --out even if another command or program wrote it.")
@click.option("--timings", is_flag=True, help="Print where the time went (also in manifest.json).")
def run(
    scenario: Path, out: Path, record: str | None, record_every: float | None, csv: bool, force: bool, timings: bool
) -> None:
    """Simulate one SCENARIO (a TOML file) and write its results to --out."""
    import time

    t0 = time.perf_counter()
    clock = {"startup_s": _process_age()}
    from arfic.io import ResultFolder, input_identity, provenance
    from arfic.io.bounded import read_toml

    data = read_toml(scenario)  # bounded, before the simulator is imported
    from arfic.simulation.record import SeriesRecorder, kind_signals, record_names, record_stride
    from arfic.simulation.scenario import parse_scenario

    try:
        sc = parse_scenario(data, name=scenario.stem)
    except ConfigError as e:
        _fail(f"{scenario}: {e}")
    _imported()
    signals = kind_signals(sc.controller_kind, sc.load, sc.valve)
    names = record_names(record, [s.name for s in signals])
    every = record_stride(record_every, sc.dt)
    folder = ResultFolder(
        out, command="run", args=sys.argv[2:], identity={"scenario": input_identity(scenario)}, force=force
    )
    t1 = time.perf_counter()
    clock["load_s"] = t1 - t0
    with folder:
        with _in_file(scenario):  # a calibration that fails its check names the file
            resolved = sc.resolve()
        t2 = time.perf_counter()
        clock["resolve_s"] = t2 - t1
        prov = provenance(seed=resolved.seed, scenario=resolved.resolved(), start=folder.start)
        folder.scenario_digest = prov["scenario_digest"]
        name = "timeseries.csv" if csv else "timeseries.parquet"
        with SeriesRecorder(folder.path / name, names, every, prov, csv=csv, signals=signals) as rec:
            res, metrics = sc.run(rec, resolved=resolved)
        t3 = time.perf_counter()
        clock["simulate_and_record_s"] = t3 - t2
        from arfic.io.files import write_json
        from arfic.simulation.metrics import outcome_metrics

        write_json(
            folder.path / "metrics.json",
            {**metrics, **outcome_metrics(res), "provenance": {k: v for k, v in prov.items() if k != "scenario"}},
        )
        (folder.path / "scenario.toml").write_text(tomli_w.dumps(res.metadata), encoding="utf-8")
        clock["write_s"] = time.perf_counter() - t3
        clock["total_s"] = time.perf_counter() - t0 + (clock["startup_s"] or 0.0)
        folder.timings.update({k: round(v, 4) for k, v in clock.items() if v is not None})
        folder.extra["recorded"] = {"file": name, "signals": names, "every_periods": every, "rows": rec.rows}
        if res.contact_time is not None:  # the run went on on a contact stop ([D25])
            folder.extra["end_stop_contact_s"] = res.contact_time
    status = "completed" if res.completed else f"ended early: {res.message}"
    if res.completed and res.contact_time is not None:
        status += f" ({res.message})"
    rms = metrics["rms_velocity_error"]
    rms_txt = f"{rms:.3g} m/s" if rms is not None else "n/a (non-finite)"
    if sc.controller_kind == "open_loop":  # a valve schedule tracks no velocity command
        click.echo(f"{sc.name}: {status}; open loop, |u| <= {max(abs(metrics['u_min']), abs(metrics['u_max'])):.3g} V")
    else:
        click.echo(f"{sc.name}: {status}; rms velocity error {rms_txt}")
    if timings:
        click.echo("timings: " + ", ".join(f"{k[:-2]} {v:.3f} s" for k, v in clock.items() if v is not None))
    warnings = []
    if metrics["fault"]:
        warnings.append(
            "the controller latched a fault (an implausible or non-finite measurement, or a non-finite "
            "reference or output): its output went to u_safe"
        )
    sat = metrics.get("u_saturated_s") or 0.0
    if sat > 0.1 * metrics["simulated_time"]:
        warnings.append(f"the valve was saturated for {sat:.3g} s of {metrics['simulated_time']:.3g} s")
    for w in warnings:
        click.echo(message("warning", w), err=True)
    _wrote(folder.out, folder.written + ["manifest.json"])
    if not res.completed or metrics["fault"]:
        sys.exit(1)


@main.command()
@click.option(
    "--out",
    "out",
    type=OutFolder(),
    default=Path("results"),
    show_default=True,
    help="Folder for the figures, metrics and report.html.",
)
@click.option(
    "--quick", is_flag=True, help="Shorter runs: a smoke test of the whole pipeline, not the paper's numbers."
)
@click.option("--force", is_flag=True, help="Replace --out even if another command or program wrote it.")
def reproduce(out: Path, quick: bool, force: bool) -> None:
    """Rerun the paper's experiments (its Section 6): figures, metrics and an HTML report."""
    from arfic.io import ResultFolder
    from arfic.report.reproduce import earlier_output, reproduce as run_all

    folder = ResultFolder(out, command="reproduce", args=sys.argv[2:], force=force, earlier=earlier_output)

    with folder:
        summary = run_all(folder.path, quick=quick, progress=True)
        folder.timings.update({k: round(v, 3) for k, v in summary["timings"].items()})
        folder.timings["total_s"] = round(summary["wall_s"], 3)
        folder.extra["quick"] = quick
    figs = [f for f in folder.written if f.endswith((".png", ".svg"))]
    others = [f for f in folder.written if f not in figs]
    _wrote(folder.out, others + [f"{len(figs)} figures (figNN.png/.svg)", "manifest.json"])
    click.echo(f"report: {folder.out / 'report.html'}")


def _benchmarks():
    """The checkout's ``benchmarks`` package (outside the library: a wheel has none)."""
    import importlib

    import arfic

    root = Path(arfic.__file__).resolve().parents[2]
    if not (root / "benchmarks" / "__init__.py").is_file():
        raise ConfigError(
            "arfic bench", str(root), "", "a source checkout with its benchmarks/ folder "
            "(git clone the repository and pip install -e '.[bench]'; a wheel carries no benchmarks)"
        )  # fmt: skip
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    return importlib.import_module("benchmarks")


@main.command()
@click.option(
    "--json",
    "json_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write the figures as JSON.",
)
@click.option(
    "--size",
    type=click.Choice(["full", "tiny"]),
    default="full",
    show_default=True,
    help="'tiny' only checks that every benchmark runs.",
)
@click.option(
    "--only",
    type=click.Choice(["sweep", "realtime", "soak", "analysis", "outputs", "export", "loop"]),
    default=None,
    help="Run one section of the benchmark.",
)
@click.option("--check", is_flag=True, help="Exit 1 when a target is missed.")
@click.option(
    "--markdown",
    "md_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write the table as a Markdown page naming the command, date and commit.",
)
def bench(json_path: Path | None, size: str, only: str | None, check: bool, md_path: Path | None) -> None:
    """Measure arfic against the tools a user would pick instead (scipy, scikit-fuzzy, simpful)."""
    from arfic.core.errors import need

    if only is None:  # the comparison with scikit-fuzzy and simpful, before minutes of work
        for module in ("skfuzzy", "simpful", "networkx"):
            need(module, "bench")
    from arfic.io.files import atomic_write_text, write_json

    benchmarks = _benchmarks()
    format_table, run_benchmarks = benchmarks.format_table, benchmarks.run_benchmarks

    results = run_benchmarks(size=size, progress=True, only=only)
    click.echo(format_table(results))
    if json_path is not None:
        write_json(json_path, results)
    if md_path is not None:
        atomic_write_text(md_path, benchmarks.format_markdown(results, " ".join(["arfic", *sys.argv[1:]])))
    missed = [k for k, t in results["targets"].items() if not t["met"]]
    if check and missed:
        click.echo(message("error", f"missed targets: {', '.join(missed)}"), err=True)
        sys.exit(1)


#: ``arfic sweep --help``'s list of exit statuses.
SWEEP_EXIT = """\b
Exit status:
  0    every requirement's yield is at least --min-yield (without --require:
       every point completed)
  1    a yield below --min-yield; without --require, a point that did not
       complete (the event column); no point could run; or writing failed
  2    bad input (the scenario, a --vary/--sample value, an option, --out),
       before any work; or a resumed folder's rows no longer reproduce
  130  interrupted (SIGINT); 143: terminated (SIGTERM): finished rows kept,
       the same command resumes"""


@main.command(epilog=SWEEP_EXIT)
@import_option
@click.argument("scenario", type=ScenarioFile())
@click.option(
    "--vary",
    "vary",
    multiple=True,
    metavar="KEY=V1,V2,...",
    help="A scenario key and its values (KEY=..., KEY:=... to replace a table, KEY*=... to scale); "
    "repeat to form a grid.",
)
@click.option(
    "--sample",
    "sample",
    multiple=True,
    metavar="KEY=DIST",
    help="A scenario key drawn from uniform(a,b), normal(mu,sigma), lognormal(mu,sigma) or "
    "truncnormal(mu,sigma,a,b) (scipy.stats semantics); KEY*=DIST scales.",
)
@click.option("--n", "n", type=int, default=1, show_default=True, help="Samples (and seeds) per grid point.")
@click.option("--seed", type=int, default=None, help="Root seed of the sweep (default: the scenario's seed).")
@click.option(
    "--require",
    "require",
    multiple=True,
    metavar="'METRIC<X'",
    help="A pass criterion (<, <=, >, >=); repeat for several. Gives a yield with a 95 % Wilson interval.",
)
@click.option(
    "--min-yield", type=float, default=1.0, show_default=True, help="Exit 1 when a requirement's yield is below this."
)
@click.option("--jobs", type=int, default=None, help="Worker processes (default: all cores).")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local", show_default=True)
@click.option(
    "--scheduler",
    default=None,
    metavar="tcp://HOST:PORT",
    help="An existing Dask scheduler (with --executor dask; default: a LocalCluster on loopback).",
)
@click.option("--keep-timeseries", is_flag=True, help="Also store each point's time series under timeseries/.")
@click.option("--force", is_flag=True, help="Replace an --out folder that holds something else.")
@click.option(
    "--out",
    "out",
    type=OutFolder(),
    required=True,
    help="Folder for results.parquet (one row per point), summary.html and manifest.json.",
)
def sweep(scenario: Path, out: Path, **options) -> None:
    """Run SCENARIO over a grid and/or Monte Carlo samples; resumes when rerun over its own --out."""
    from arfic.sweep.engine import WarmUpError
    from arfic.sweep.run import sweep_command

    try:
        status = sweep_command(scenario, out=out, args=sys.argv[2:], echo=click.echo, **options)
    except WarmUpError as e:  # no point can run, or a worker cannot: one line, not a traceback
        click.echo(message("error", e), err=True)
        sys.exit(1)
    sys.exit(status)


@main.group()
def fuzzy() -> None:
    """The fuzzy impedance system (paper Tables 1, 2)."""


@fuzzy.command("plot")
@click.option(
    "--out", "out", type=OutFolder(), required=True, help="Folder for the figures (PNG and SVG) and manifest.json."
)
@click.option("--force", is_flag=True, help="Replace --out even if another command or program wrote it.")
def fuzzy_plot(out: Path, force: bool) -> None:
    """Plot the membership functions (Figs 2, 3) and the M, B surfaces."""
    from arfic.io import ResultFolder

    folder = ResultFolder(out, command="fuzzy plot", args=sys.argv[3:], force=force)
    from arfic.fuzzy.plots import write_fuzzy_plots

    with folder:
        write_fuzzy_plots(folder.path)
    _wrote(folder.out, folder.written + ["manifest.json"])


@fuzzy.command("export")
@click.argument("path", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--implication", type=click.Choice(["min", "prod"]), default="min", show_default=True)
def fuzzy_export(path: Path, implication: str) -> None:
    """Write the paper's fuzzy system to PATH: fuzzylite FLL (.fll) or MATLAB FIS (.fis)."""
    from arfic.fuzzy import paper_impedance_system, save

    try:
        click.echo(str(save(paper_impedance_system(implication=implication), path)))
    except ConfigError as e:
        _fail(str(e))


@fuzzy.command("eval")
@click.argument("system_file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.argument("inputs", nargs=-1, type=float, required=True)
def fuzzy_eval(system_file: Path, inputs: tuple[float, ...]) -> None:
    """Evaluate a FLL/FIS system at INPUTS (exact centroid); prints one output per line."""
    from arfic.fuzzy import load

    try:
        system = load(system_file)
        outs, flags = system.evaluate(*inputs, return_flags=True)
    except (ConfigError, ValueError) as e:
        _fail(f"{system_file}: {e}")
    for var, y in zip(system.outputs, outs):
        click.echo(f"{var.name} = {float(y)!r}")
    if flags:
        click.echo(f"flags = {int(flags)} (1: input clamped, 2: no rule fired, fallback used)", err=True)


@main.group()
def scenarios() -> None:
    """The shipped scenarios: each runs by name (arfic run paper/fig09)."""


@scenarios.command("list")
def scenarios_list() -> None:
    """Name, description and path of every shipped scenario."""
    from arfic.io.bounded import read_toml
    from arfic.core.options import SHIPPED, shipped_scenarios

    table = shipped_scenarios()
    for name, path in table.items():
        click.echo(f"{name:38s} {read_toml(path).get('description', '')}")
    click.echo(f"({len(table)} scenarios in {SHIPPED}; run one with `arfic run NAME --out DIR`)")


from arfic.rt.cli import control, rig  # noqa: E402  (arfic rig serve, arfic control)

main.add_command(rig)
main.add_command(control)


# ----------------------------------------------------------------------------- issue 14: analysis
@main.command("check")
@click.argument("scenario", type=ScenarioFile())
@click.option(
    "--out", "out", type=OutFolder(), default=None, help="Also write check.json (and manifest.json) to this folder."
)
@click.option("--force", is_flag=True, help="Replace an --out folder written by another command.")
@click.option("--v3", "v3", is_flag=True, help="Also log the Lyapunov function V3 (Eq 29) along a run (with --out).")
def check_cmd(scenario: Path, out: Path | None, force: bool, v3: bool) -> None:
    """Check SCENARIO's gains before closing the loop: Eqs 18, 26 and the sampled loop's stability.

    Exit status 0 when every condition holds, 1 when one fails.
    """
    from arfic.analysis.check import check
    from arfic.simulation.scenario import load_scenario

    sc = load_scenario(scenario)
    if v3 and out is None:
        raise ConfigError("--v3", True, "", "given with --out (V3 is written to DIR/v3.parquet)")
    rf = None
    if out is not None:
        from arfic.io import ResultFolder, digest, input_identity

        rf = ResultFolder(
            out,
            command="check",
            args=sys.argv[2:],
            identity={"scenario": input_identity(scenario)},
            force=force,
            scenario_digest=digest(sc.source),
        )
    report = check(sc)
    for line in report.lines():
        click.echo(line)
    if rf is not None:
        from arfic.report.files import write_json

        with rf:
            write_json(rf.path / "check.json", report.to_dict())
            if v3:
                from arfic.analysis.check import lyapunov_log
                from arfic.io import write_table

                write_table(
                    rf.path / "v3.parquet",
                    lyapunov_log(sc),
                    units={"t": "s", "z2": "m/s", "z3": "Pa", "V3": "(m/s)^2 + Pa^2 (w2, w3 weighted)"},
                )
            rf.extra["passed"] = report.passed
    if not report.passed:
        sys.exit(1)


@main.group()
def identify() -> None:
    """Plant identification: design an experiment, fit parameters to a logged run."""


@identify.command("fit")
@click.argument("log", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--scenario",
    "scenario",
    type=ScenarioFile(),
    required=True,
    help="The model's structure, load and starting values (its [plant] table).",
)
@click.option(
    "--params",
    "params",
    default=None,
    metavar="NAME,NAME,...",
    help="Parameters to fit (default: m,b,F_fc0,beta_e,k_qx,C_t and k_qxL for the load cylinder).",
)
@click.option(
    "--out",
    "out",
    type=OutFolder(),
    required=True,
    help="Folder for fit.json, scenario.toml (the fitted plant) and fit.png.",
)
@click.option("--force", is_flag=True, help="Replace an --out folder written by another command.")
def identify_fit(log: Path, scenario: Path, params: str | None, out: Path, force: bool) -> None:
    """Fit plant parameters of SCENARIO to LOG (Parquet or CSV) by simulation error."""
    from arfic.analysis.identify import DEFAULT_FIT, fit, fitted_scenario, plot_fit, read_log
    from arfic.io import ResultFolder, digest, input_identity
    from arfic.report.files import atomic_write_text, write_json
    from arfic.simulation.scenario import load_scenario

    sc = load_scenario(scenario)
    names = tuple(n.strip() for n in params.split(",") if n.strip()) if params else DEFAULT_FIT
    lg = read_log(log, sc.plant, float(sc.controller_args.get("u_max", 10.0)))
    rf = ResultFolder(
        out,
        command="identify fit",
        args=sys.argv[2:],
        identity={"log": input_identity(log), "scenario": input_identity(scenario)},
        force=force,
        scenario_digest=digest(sc.source),
    )
    result = fit(lg, sc, names)
    with rf:
        data = result.to_dict()
        data.update(log=str(log), scenario=str(scenario))
        write_json(rf.path / "fit.json", data)
        atomic_write_text(rf.path / "scenario.toml", tomli_w.dumps(fitted_scenario(sc, result)))
        plot_fit(rf.path / "fit.png", lg, result, sc.plant.A3)
        rf.timings["fit_s"] = result.seconds
    for nm, p in data["parameters"].items():
        click.echo(
            f"{nm:7s} = {p['value']:.6g} {p['unit']}  (95 %: {p['ci95'][0]:.6g} .. {p['ci95'][1]:.6g}; "
            f"start {p['start']:.6g})"
        )
    click.echo(
        f"{result.samples_used} samples used, {result.samples_skipped} skipped; fit {result.seconds:.1f} s; "
        f"results in {out}"
    )
    if not result.explains_log:
        over = ", ".join(f"{k.rsplit('_', 1)[0]} {r:.3g}" for k, r in result.rms_over_noise.items())
        bounds = f"; stopped at x0.2 or x5 of the start: {', '.join(result.at_bounds)}" if result.at_bounds else ""
        click.echo(
            message(
                "warning",
                f"the fitted model does not explain the log: rms error / sensor noise {over} "
                f"(about 1 when it does){bounds}; check that the scenario's load, disturbance and fixed plant "
                "numbers are the log's",
            ),
            err=True,
        )
        sys.exit(1)


@identify.command("design")
@click.argument("scenario", required=False, type=ScenarioFile())
@click.option("--duration", type=float, default=10.0, show_default=True, help="Experiment length, s.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the multisine's phases.")
@click.option(
    "--out",
    "out",
    type=OutFolder(),
    required=True,
    help="Folder for scenario.toml (the experiment: an open-loop valve schedule).",
)
@click.option("--force", is_flag=True, help="Replace an --out folder written by another command.")
def identify_design(scenario: Path | None, duration: float, seed: int, out: Path, force: bool) -> None:
    """Write an identification experiment for SCENARIO's plant and load (the paper's if omitted)."""
    from arfic.analysis.identify import design
    from arfic.io import ResultFolder, digest, input_identity
    from arfic.report.files import atomic_write_text
    from arfic.simulation.scenario import load_scenario, parse_scenario

    sc = (
        load_scenario(scenario)
        if scenario is not None
        else parse_scenario({"sensors": {"profile": "realistic"}}, name="paper_plant")
    )
    if seed < 0:
        raise ConfigError("--seed", seed, "", "an integer >= 0")
    rf = ResultFolder(
        out,
        command="identify design",
        args=sys.argv[2:],
        identity={"scenario": input_identity(scenario)},
        force=force,
        scenario_digest=digest(sc.source),
    )
    data = design(sc, duration=duration, seed=seed)
    with rf:
        atomic_write_text(rf.path / "scenario.toml", tomli_w.dumps(data))
    click.echo(f"{data['description']}; written to {out / 'scenario.toml'}")


@main.group()
def export() -> None:
    """The controller (and plant) as code for other tools: C libraries and FMI units (docs/export.md)."""


def _export_scenario(scenario: Path):
    """The parsed scenario an ``export`` command writes out (one line and exit 2 if it is invalid)."""
    from arfic.io.bounded import read_toml
    from arfic.simulation.scenario import parse_scenario

    data = read_toml(scenario)
    try:
        return parse_scenario(data, name=scenario.stem)
    except ConfigError as e:
        _fail(f"{scenario}: {e}")


def _export_folder(command: str, scenario: Path, sc, out: Path, force: bool, **identity):
    """The result folder of an ``export`` command (its manifest names the scenario and ``identity``)."""
    from arfic.io import ResultFolder, digest, input_identity

    return ResultFolder(
        out,
        command=command,
        args=sys.argv[3:],
        force=force,
        scenario_digest=digest(sc.source),
        identity={"scenario": input_identity(scenario), **identity},
    )


@export.command("c")
@import_option
@click.argument("scenario", type=ScenarioFile())
@click.option(
    "--out",
    "out",
    type=OutFolder(),
    required=True,
    help="Folder for the C library (arfic_ctrl.h, .c, the generated parameters) and manifest.json.",
)
@click.option("--force", is_flag=True, help="Replace --out even if another command or program wrote it.")
def export_c(scenario: Path, out: Path, force: bool) -> None:
    """Write SCENARIO's controller as a self-contained C99 library: init, reset, step, safety shell."""
    sc = _export_scenario(scenario)
    from arfic.export.c import write_c

    folder = _export_folder("export c", scenario, sc, out, force)
    _imported()
    with _in_file(scenario):
        ctrl = sc.resolve().make_controller()  # F_Ln calibrated where the scenario asks, as `arfic run` does
    with _in_file(scenario), folder:
        folder.extra["controller"] = write_c(ctrl, folder.path, source=scenario.name)
    click.echo(f"{sc.name}: {ctrl.kind} controller, {len(ctrl.params)} parameters, {len(ctrl.initial_state)} states")
    _wrote(folder.out, folder.written + ["manifest.json"])


@export.command("plant")
@import_option
@click.argument("scenario", type=ScenarioFile())
@click.option(
    "--out",
    "out",
    type=OutFolder(),
    required=True,
    help="Folder for the plant's C (arfic_plant.h, .c, the generated numbers) and manifest.json.",
)
@click.option("--force", is_flag=True, help="Replace --out even if another command or program wrote it.")
def export_plant(scenario: Path, out: Path, force: bool) -> None:
    """Write SCENARIO's true plant as C99 (no allocation, no globals): the simulator's step bit for bit."""
    sc = _export_scenario(scenario)
    from arfic.export.plant_c import check_load, check_rig, plant_sources

    with _in_file(scenario):
        check_load(sc.actuator())
        check_rig(sc.actuator(), sc.daq.delay)
    folder = _export_folder("export plant", scenario, sc, out, force)
    _imported()
    with _in_file(scenario):
        resolved = sc.resolve()  # the start state set where the scenario asks, as `arfic run` does
    with folder:
        for name, text in plant_sources(resolved.actuator(), resolved.dt, resolved.substeps, scenario.name).items():
            (folder.path / name).write_text(text, encoding="utf-8")
        folder.extra["plant"] = {"load": resolved.load.load_kind, "dt_s": resolved.dt, "substeps": resolved.substeps}
    click.echo(
        f"{sc.name}: the true plant ({resolved.load.load_kind} load), {resolved.substeps} RK4 steps per "
        f"period of {resolved.dt:g} s"
    )
    _wrote(folder.out, folder.written + ["manifest.json"])


@export.command("fmu")
@import_option
@click.argument("scenario", type=ScenarioFile())
@click.option(
    "--part",
    type=click.Choice(["controller", "plant"]),
    required=True,
    help="The controller (inputs: measurements, reference; outputs: u, diagnostics) or the true plant "
    "(inputs: u, the load input, f_d; outputs: the states, F_L).",
)
@click.option(
    "--out",
    "out",
    type=OutFolder(),
    required=True,
    help="Folder for the unit (NAME.fmu), scenario.toml (resolved) and manifest.json.",
)
@click.option("--fmi", type=click.Choice(["3", "2"]), default="3", show_default=True, help="FMI version.")
@click.option(
    "--cc", default=None, metavar="COMPILER", help="C compiler for the Linux x86-64 binary (default: $CC, gcc)."
)
@click.option("--force", is_flag=True, help="Replace --out even if another command or program wrote it.")
def export_fmu_cmd(scenario: Path, part: str, out: Path, fmi: str, cc: str | None, force: bool) -> None:
    """Write SCENARIO's controller or plant as an FMI co-simulation unit: C sources, build description, binary."""
    sc = _export_scenario(scenario)
    from arfic.export.build import compiler
    from arfic.export.fmu import export_fmu, fmi_headers
    from arfic.export.plant_c import check_load, check_rig

    with _in_file(scenario):
        check_load(sc.actuator(), unit=part == "plant")
        if part == "plant":
            check_rig(sc.actuator(), sc.daq.delay)
    fmi_headers()
    compiler(cc)
    folder = _export_folder("export fmu", scenario, sc, out, force, part=part)
    _imported()
    with _in_file(scenario):
        resolved = sc.resolve()  # F_Ln calibrated and the start state set where the scenario asks, as `arfic run` does
    if sc.sensors.profile != "ideal":
        click.echo(
            f"arfic: note: the {sc.sensors.profile} sensors of {scenario.name} are not part of the units: "
            "the plant's outputs are its true states",
            err=True,
        )
    with folder:
        path, info = export_fmu(resolved, part, folder.path, int(fmi), cc)
        (folder.path / "scenario.toml").write_text(tomli_w.dumps(resolved.resolved()), encoding="utf-8")
        folder.extra["unit"] = info
    click.echo(
        f"{sc.name}: the {part} as FMI {fmi}.0 co-simulation unit {path.name} "
        f"({info['inputs']} inputs, {info['outputs']} outputs)"
    )
    _wrote(folder.out, folder.written + ["manifest.json"])


@main.command("tune")
@import_option
@click.argument("scenarios", nargs=-1, required=True, type=ScenarioFile())
@click.option(
    "--gains",
    "gains",
    default="k1,k2s1,k3s1",
    show_default=True,
    metavar="NAME,NAME,...",
    help="controller.params entries to tune (positive numbers); impedance.NAME and impedance.scaling.NAME "
    "for the impedance layer and its fuzzy ranges.",
)
@click.option("--seeds", default="0,1", show_default=True, help="Training seeds (sensor noise), comma-separated.")
@click.option("--generations", type=int, default=15, show_default=True, help="CMA-ES generations.")
@click.option("--popsize", type=int, default=None, help="Candidates per generation (default: CMA-ES's).")
@click.option("--jobs", type=int, default=None, help="Worker processes (default: all cores).")
@click.option(
    "--executor",
    type=click.Choice(["local", "dask"]),
    default="local",
    show_default=True,
    help="Where candidates run: the sweep engine's warm local workers, or a Dask cluster.",
)
@click.option(
    "--scheduler",
    default=None,
    metavar="tcp://HOST:PORT",
    help="An existing Dask scheduler (with --executor dask; default: a LocalCluster on loopback).",
)
@click.option(
    "--out",
    "out",
    type=OutFolder(),
    required=True,
    help="Folder for scenario.toml (tuned), history.parquet, tune.json and convergence.png.",
)
@click.option(
    "--check-corners",
    "corners",
    is_flag=True,
    help="Also require arfic check on the 16 corner plants (m, b, F_fc0, beta_e x 0.7 or x 1.3).",
)
@click.option("--force", is_flag=True, help="Replace an --out folder written by another command.")
def tune_cmd(
    scenarios: tuple[Path, ...],
    gains: str,
    seeds: str,
    generations: int,
    popsize: int | None,
    jobs: int | None,
    executor: str,
    scheduler: str | None,
    corners: bool,
    out: Path,
    force: bool,
) -> None:
    """Tune controller gains against SCENARIOS (CMA-ES, constrained by arfic check); resumes when rerun."""
    from arfic.analysis.tune import parse_gains, tune
    from arfic.simulation.scenario import load_scenario

    scs = [load_scenario(p) for p in scenarios]
    starts = []
    for p, sc in zip(scenarios, scs):  # every scenario has the gains (else its candidates fail in the workers)
        try:
            starts.append(parse_gains(gains, sc))
        except ConfigError as e:
            raise ConfigError(f"{p}: {e.field}", e.value, e.unit, e.allowed) from None
    start = starts[0]  # the search is relative to the first scenario's gains
    try:
        seed_list = [int(s) for s in seeds.split(",") if s.strip()]
    except ValueError:
        raise ConfigError("--seeds", seeds, "", "comma-separated integers >= 0") from None
    if not seed_list or min(seed_list) < 0:
        raise ConfigError("--seeds", seeds, "", "comma-separated integers >= 0")
    if generations < 1:
        raise ConfigError("--generations", generations, "", "an integer >= 1")
    if popsize is not None and popsize < 2:
        raise ConfigError("--popsize", popsize, "", "an integer >= 2")
    if jobs is not None and jobs < 1:
        raise ConfigError("--jobs", jobs, "", "an integer >= 1")
    from arfic.sweep.engine import WarmUpError, check_executor

    check_executor(executor, scheduler)
    sources = [dict(sc.source, name=sc.name) for sc in scs]
    try:
        summary = tune(
            sources,
            start,
            out,
            seeds=seed_list,
            generations=generations,
            popsize=popsize,
            jobs=jobs,
            force=force,
            args=sys.argv[2:],
            progress=lambda m: click.echo(m, err=True),
            corners=corners,
            executor=executor,
            scheduler=scheduler,
        )
    except WarmUpError as e:  # a scenario that cannot run at its starting gains: one line, not a traceback
        click.echo(message("error", e), err=True)
        sys.exit(1)
    for n, g in summary["gains"].items():
        click.echo(f"{n:18s} {g['start']:.4g} -> {g['tuned']:.4g}")
    click.echo(f"J {summary['J_start']:.4g} -> {summary['J_tuned']:.4g} (x {summary['ratio']:.3f}); results in {out}")
    if summary["ratio"] > 0.99:
        click.echo(
            message(
                "note",
                "J moved by less than 1 %: these gains barely change the cost here (see "
                "terms_start in tune.json for what dominates it); the tuned values are no better "
                "than the start",
            ),
            err=True,
        )


if __name__ == "__main__":
    main()
