"""Recording a streamed run: chosen signals, decimated, written chunk by chunk.

:class:`SeriesRecorder` is a ``sink`` for :func:`~arfic.simulation.simulate.simulate_chunks`
(and ``Scenario.run(sink=...)``): each chunk's periods ``k`` with ``k % every == 0``
go to one Parquet file (CSV on request) as a row group, so memory stays one
chunk whatever the duration.  The metrics are computed from every period
elsewhere, whatever the decimation.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from arfic.core.errors import ConfigError
from arfic.io.tables import TableStream
from arfic.control.base import diagnostics_of
from arfic.core.declare import Signal
from arfic.core.registry import CONTROLLERS
from arfic.plant.loads import load_states
from arfic.simulation.result import record_signals
from arfic.simulation.simulate import COLUMNS, PERIOD_RTOL


def kind_signals(kind: str, load=None, valve=None) -> tuple[Signal, ...]:
    """The record's signals for controller kind ``kind`` (its declared diagnostics included), with
    ``valve`` (a :class:`~arfic.plant.rig.ServoValve`) with spool dynamics its two states and, with ``load``
    (a load model), the load's own states."""
    return record_signals(
        diagnostics_of(CONTROLLERS[kind]),
        None if load is None else load_states(type(load)),
        valve is not None and valve.on,
    )


def record_names(names: str | Iterable[str] | None, columns: Iterable[str] = COLUMNS) -> list[str]:
    """The ``columns`` to record: ``None`` (all), or names given as ``"v,u,F_L"``; ``t`` always first."""
    columns = tuple(columns)
    if names is None:
        return list(columns)
    items = [n.strip() for n in names.split(",")] if isinstance(names, str) else [str(n) for n in names]
    items = [n for n in items if n]
    for n in items:
        if n not in columns:
            raise ConfigError("--record", n, "", f"signal names from: {', '.join(columns)}")
    if not items:
        raise ConfigError("--record", names, "", f"one or more signal names from: {', '.join(columns)}")
    return ["t"] + [n for n in dict.fromkeys(items) if n != "t"]


def record_stride(every: float | None, dt: float) -> int:
    """Periods between two recorded samples for ``every`` seconds (a whole multiple of ``dt``)."""
    if every is None:
        return 1
    if not (math.isfinite(every) and every > 0):
        raise ConfigError("--record-every", every, "s", "a finite time > 0")
    k = round(every / dt)
    if k < 1 or abs(k * dt - every) > PERIOD_RTOL * max(every, dt):
        raise ConfigError("--record-every", every, "s", f"a whole multiple of the control period {dt:g} s")
    return int(k)


class SeriesRecorder:
    """Write the signals ``names`` every ``every``-th period to ``path`` as the run streams.

    Use as a ``with`` block around the run: on an exception the unfinished file
    is removed; at the end the file is closed (:attr:`rows` samples).  ``signals``: those of the
    run's record, in order (:func:`~arfic.simulation.result.record_signals`; a built-in controller's
    by default, :func:`kind_signals` for a kind's), whose declared units the file gets.
    """

    def __init__(
        self,
        path: str | Path,
        names: Iterable[str] | None = None,
        every: int = 1,
        provenance: Mapping | None = None,
        *,
        csv: bool = False,
        signals: Iterable[Signal] | None = None,
    ) -> None:
        sigs = tuple(record_signals() if signals is None else signals)
        columns = [s.name for s in sigs]
        units = {s.name: s.stored_unit for s in sigs}
        self.names = record_names(names if names is None or isinstance(names, str) else list(names), columns)
        self.index = [columns.index(n) for n in self.names]
        self.every = int(every)
        self.stream = TableStream(path, {n: units[n] for n in self.names}, provenance, csv=csv)

    @property
    def rows(self) -> int:
        return self.stream.rows

    def __call__(self, k0: int, rec: np.ndarray) -> None:
        j0 = (-k0) % self.every
        if j0 >= rec.shape[1]:
            return
        self.stream.write({n: rec[i, j0 :: self.every] for n, i in zip(self.names, self.index)})

    def __enter__(self) -> "SeriesRecorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.stream.__exit__(exc_type, exc, tb)
        return False
