"""Result files, written whole or not at all.

Each file is written to a temporary file in the target folder and moved into
place with :func:`os.replace` (atomic on POSIX and Windows), so a crash or an
interrupted run never leaves a truncated ``timeseries.csv`` or ``metrics.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from arfic.io.files import (  # noqa: F401  (re-exported: the writers moved to arfic.io.files)
    atomic_write, atomic_write_bytes, atomic_write_text, format_cell, write_json,
)
from arfic.simulation.result import SIGNAL_UNITS, SimulationResult


def write_timeseries_csv(path: str | Path, res: SimulationResult, fmt: str = "%.10g") -> Path:
    """All signals as CSV; the header names each column with its unit, e.g. ``v[m/s]``."""
    names, data = res.to_array()
    header = ",".join(f"{n}[{SIGNAL_UNITS[n]}]" if SIGNAL_UNITS.get(n) else n for n in names)

    def write(f):
        f.write(header + "\n")
        np.savetxt(f, data, fmt=fmt, delimiter=",")

    return atomic_write(path, write)
