"""The ``arfic`` command line."""

from __future__ import annotations

import sys
from pathlib import Path

import click
import tomli_w

from arfic.errors import ConfigError


def _fail(msg: str) -> None:
    click.echo(f"arfic: error: {msg}", err=True)
    sys.exit(2)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="arfic")
def main() -> None:
    """Adaptive robust fuzzy impedance control of an electro-hydraulic actuator."""


@main.command()
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder for timeseries.csv, metrics.json and scenario.toml.")
def run(scenario: Path, out: Path) -> None:
    """Simulate one SCENARIO (a TOML file) and write its results to --out."""
    from arfic.report.files import atomic_write_text, write_json, write_timeseries_csv
    from arfic.simulation.scenario import load_scenario

    try:
        sc = load_scenario(scenario)
        res, metrics = sc.run()
    except ConfigError as e:
        _fail(f"{scenario}: {e}")
    write_timeseries_csv(out / "timeseries.csv", res)
    write_json(out / "metrics.json", metrics)
    atomic_write_text(out / "scenario.toml", tomli_w.dumps(res.metadata))
    status = "completed" if res.completed else f"ended early: {res.message}"
    click.echo(f"{sc.name}: {status}; rms velocity error {metrics['rms_velocity_error']:.3g} m/s; "
               f"results in {out}")
    if not res.completed:
        sys.exit(1)


@main.group()
def fuzzy() -> None:
    """The fuzzy impedance system (paper Tables 1, 2)."""


@fuzzy.command("plot")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), required=True)
def fuzzy_plot(out: Path) -> None:
    """Plot the membership functions (Figs 2, 3) and the M, B surfaces."""
    from arfic.fuzzy.plots import write_fuzzy_plots

    for p in write_fuzzy_plots(out):
        click.echo(str(p))


if __name__ == "__main__":
    main()
