"""Golden results: digests of every shipped scenario's metrics and full record.

``python tests/golden/golden.py`` (``make golden``) runs every scenario in ``scenarios/*.toml`` and
every run of the paper's experiments (what ``arfic reproduce`` simulates: each experiment file over
sensor profiles × plants, with the ARC counterparts of the comparisons) and writes
``golden.json`` (metrics, per-column statistics, column names) and ``golden.npz`` (each column's
values at :data:`N_SAMPLES` fixed rows).  ``test_golden.py`` reruns them and compares.

A digest, not a hash of bytes: a refactor that reorders floating-point operations may move a value
by a few ulps, so values compare within :data:`RTOL` of the larger magnitude plus :data:`RTOL`
of the column's largest magnitude (a value crossing zero is judged on its column's scale).
A commit that changes results on purpose regenerates the files and says why in its message.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
RTOL = 1e-12
N_SAMPLES = 256


def _scenario_runs():
    from arfic.simulation.scenario import load_scenario

    for path in sorted((ROOT / "scenarios").glob("*.toml")):
        res, metrics = load_scenario(path).run()
        yield f"scenarios/{path.stem}", metrics, res


def _paper_runs():
    from arfic.experiments import paper

    for exp, sensors, plant in paper.plan(paper.load_experiments()):
        for r in paper.run_variant(exp, sensors, plant):
            yield f"paper/{r.experiment}/{r.controller}/{r.sensors}/{r.plant}", r.metrics, r.result


def runs():
    """``(key, metrics, SimulationResult)`` for every golden run."""
    yield from _scenario_runs()
    yield from _paper_runs()


def sample_rows(n: int) -> np.ndarray:
    """:data:`N_SAMPLES` fixed rows of an ``n``-row record: evenly spaced plus seeded random, with the last."""
    even = np.linspace(0, n - 1, N_SAMPLES // 2).round().astype(np.int64)
    rand = np.random.default_rng(12345).integers(0, n, N_SAMPLES - N_SAMPLES // 2)
    return np.unique(np.concatenate([even, rand, [n - 1]]))


def _plain(v):
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else repr(v)
    return v


def digest(metrics: dict, res) -> tuple[dict, dict[str, np.ndarray]]:
    """The JSON part and the array part of one run's digest."""
    names = list(res.signals)
    n = len(res.signals["t"])
    rows = sample_rows(n)
    stats = {}
    for name in names:
        col = np.asarray(res.signals[name], dtype=np.float64)
        fin = col[np.isfinite(col)]
        stats[name] = {
            "nan": int(np.count_nonzero(np.isnan(col))),
            "min": _plain(fin.min()) if fin.size else None,
            "max": _plain(fin.max()) if fin.size else None,
            "mean": _plain(fin.mean()) if fin.size else None,
            "std": _plain(fin.std()) if fin.size else None,
            "absmax": _plain(np.abs(fin).max()) if fin.size else None,
        }
    info = {"rows": n, "event": res.event, "columns": names, "stats": stats,
            "metrics": {k: _plain(v) for k, v in metrics.items()}}
    arrays = {"rows": rows, "samples": np.stack([np.asarray(res.signals[c], dtype=np.float64)[rows] for c in names])}
    return info, arrays


def close(a: float, b: float, scale: float = 0.0, rtol: float = RTOL) -> bool:
    """``a`` and ``b`` agree within ``rtol`` of the larger magnitude plus ``rtol·scale``."""
    if isinstance(a, str) or isinstance(b, str) or a is None or b is None:
        return a == b
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= rtol * (max(abs(a), abs(b)) + abs(scale))


def main(argv: list[str]) -> int:
    info, arrays = {}, {}
    for key, metrics, res in runs():
        i, a = digest(metrics, res)
        info[key] = i
        for k, v in a.items():
            arrays[f"{key}|{k}"] = v
        print(f"{key}: {i['rows']} rows, {i['event']}", flush=True)
    (HERE / "golden.json").write_text(json.dumps(info, indent=1, sort_keys=True) + "\n")
    np.savez_compressed(HERE / "golden.npz", **arrays)
    print(f"wrote {len(info)} runs to {HERE / 'golden.json'} and golden.npz")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
