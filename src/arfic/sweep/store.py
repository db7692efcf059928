"""A sweep's rows: one fixed set of typed columns, part files, the finished rows of a folder.

Layout of ``--out DIR`` (the folder itself is an :class:`arfic.io.LongRunFolder`)::

    DIR/results/part-NNNNN.parquet   closed part files, one row per finished point
    DIR/results.parquet              every row, sorted by point (at a complete end; parts removed)
    DIR/timeseries/point-NNNNN.parquet   each point's signals (--keep-timeseries)
    DIR/summary.json, summary.html, summary.png   yields, histograms, scatter plots
    DIR/manifest.json                written at once as incomplete, last as complete

Every row has the same columns with the same types, whatever happened to the
point: ``point``, ``grid``, ``sample``, the inputs, ``seed``, the metrics
(NaN where a metric does not apply or the run did not get that far), ``event``,
``error``, ``attempts`` and ``worker_error``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np


#: Units of the metrics columns (SI).
METRIC_UNITS: dict[str, str] = {
    "settle_time": "s",
    "rms_velocity_error": "m/s",
    "max_velocity_error": "m/s",
    "rms_velocity_error_vs_xd": "m/s",
    "max_velocity_error_vs_xd": "m/s",
    "force_min": "N",
    "force_max": "N",
    "force_reference": "N",
    "peak_force_deviation": "N",
    "rms_force_deviation": "N",
    "force_out_of_band_s": "s",
    "u_min": "V",
    "u_max": "V",
    "u_rms": "V",
    "u_saturated_s": "s",
    "chatter": "V",
    "theta1_final": "1/kg",
    "theta2_final": "N/kg",
    "theta3_final": "Pa",
    "event_time": "s",
    "contact_time": "s",
    "simulated_time": "s",
}
PARTS = "results"
RESULTS = "results.parquet"
_TEXT = ("event", "error", "worker_error")
_INTS = ("point", "grid", "sample", "seed", "attempts")


class Columns:
    """The typed columns of a sweep's rows: ``kinds[name]`` is ``float``, ``int``, ``bool`` or ``str``."""

    def __init__(self, inputs: Mapping[str, Sequence[Any]], metrics_row: Mapping[str, Any]) -> None:
        kinds: dict[str, type] = {"point": int, "grid": int, "sample": int}
        for name, values in inputs.items():
            if all(isinstance(v, bool) for v in values):
                kinds[name] = bool
            elif all(isinstance(v, int) and not isinstance(v, bool) for v in values):
                kinds[name] = int
            elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                kinds[name] = float
            else:
                kinds[name] = str
        kinds["seed"] = int
        for k, v in metrics_row.items():
            if k in kinds or k in _TEXT:
                continue
            kinds[k] = bool if isinstance(v, bool) else str if isinstance(v, str) else float
        for k in _TEXT:
            kinds[k] = str
        kinds["attempts"] = int
        self.kinds = kinds

    @property
    def units(self) -> dict[str, str]:
        return {k: METRIC_UNITS[k] for k in self.kinds if k in METRIC_UNITS}

    def row(self, row: Mapping[str, Any]) -> dict[str, Any]:
        """``row`` with every column, typed: missing or ``None`` numbers NaN (ints -1), text ``""``."""
        out: dict[str, Any] = {}
        for k, kind in self.kinds.items():
            v = row.get(k)
            if kind is float:
                out[k] = float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan
            elif kind is int:
                out[k] = int(v) if isinstance(v, (int, np.integer)) and not isinstance(v, bool) else -1
            elif kind is bool:
                out[k] = bool(v) if v is not None else False
            else:
                out[k] = "" if v is None else str(v)
        return out

    def columns(self, rows: Sequence[Mapping[str, Any]]) -> dict[str, np.ndarray]:
        dtype = {float: np.float64, int: np.int64, bool: np.bool_, str: object}
        return {k: np.array([r[k] for r in rows], dtype=dtype[kind]) for k, kind in self.kinds.items()}


def rows_of(table) -> dict[int, dict[str, Any]]:
    """An :class:`arfic.io.Table`'s rows by point index (Python scalars)."""
    names = list(table.columns)
    if not names:
        return {}
    cols = [table.columns[n].tolist() for n in names]
    return {int(r[names.index("point")]): dict(zip(names, r)) for r in zip(*cols)}


def finished_rows(out: Path) -> dict[int, dict[str, Any]]:
    """Every finished row in the folder ``out`` (results.parquet, else the part files), by point."""
    from arfic.io import read_parts, read_table

    rows: dict[int, dict[str, Any]] = {}
    if (out / RESULTS).exists():
        rows.update(rows_of(read_table(out / RESULTS)))
    rows.update(rows_of(read_parts(out / PARTS)))
    return rows


def write_results(out: Path, cols: Columns, rows: Sequence[Mapping[str, Any]], provenance: Mapping[str, Any]) -> Path:
    """Every row, sorted by point, as ``results.parquet``; the part files are then removed."""
    import shutil

    from arfic.io import write_table

    ordered = sorted(rows, key=lambda r: r["point"])
    path = write_table(out / RESULTS, cols.columns(ordered), cols.units, provenance)
    shutil.rmtree(out / PARTS, ignore_errors=True)
    return path


def write_timeseries(path: Path, res) -> Path:
    """A run's signals as Parquet: one column per signal, its unit in the field metadata."""
    from arfic.io import provenance, write_table

    return write_table(
        path,
        res.signals,
        res.units,
        provenance(seed=res.seed, scenario=res.metadata, event=res.event, message=res.message),
    )
