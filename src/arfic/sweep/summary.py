"""A sweep's summary: yields with 95 % Wilson intervals, histograms, metric-vs-parameter plots, HTML."""

from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

from arfic.sweep.spec import Requirement
from arfic.sweep.store import METRIC_UNITS

#: Metrics plotted when no requirement names one (those present and finite in some row).
PLOTTED = ("rms_velocity_error", "peak_force_deviation")

#: The two-sided 95 % normal quantile, scipy.special.ndtri(0.975).
Z95 = 1.959963984540054


def wilson(k: int, n: int) -> tuple[float, float]:
    """Wilson score interval (95 %) of a proportion ``k/n`` (Wilson 1927; checked against scipy's binomtest)."""
    if n == 0:
        return (0.0, 1.0)
    z2 = Z95 * Z95
    p = k / n
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z95 / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def yields(rows: Sequence[Mapping[str, Any]], requirements: Sequence[Requirement]) -> list[dict[str, Any]]:
    """Per requirement, then for all of them together: passed, n, yield and its 95 % Wilson interval."""
    out = []
    n = len(rows)
    groups = [(r.text(), [r]) for r in requirements]
    if len(requirements) > 1:
        groups.append(("all", list(requirements)))
    for name, reqs in groups:
        k = sum(all(r.passes(row) for r in reqs) for row in rows)
        lo, hi = wilson(k, n)
        out.append(
            {
                "requirement": name,
                "passed": k,
                "n": n,
                "yield": k / n if n else math.nan,
                "wilson95_low": lo,
                "wilson95_high": hi,
            }
        )
    return out


def finite(v: Any) -> bool:
    """Whether ``v`` is a finite number (not a bool, None or text): a metric that applies."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def import_figure() -> None:
    """Import what :func:`figure` draws with (matplotlib's figure and Agg canvas: 0.6 s of CPU in a fresh
    process); :func:`arfic.sweep.run_plan` does it while the workers run, not after the last point."""
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401


def figure(
    rows: Sequence[Mapping[str, Any]], inputs: Sequence[str], requirements: Sequence[Requirement]
) -> tuple[bytes, str] | None:
    """One PNG (and its caption): per metric a histogram, then the metric against each numeric input.

    The metrics are those the requirements name, else :data:`PLOTTED`; the
    requirement's threshold is the dashed red line.  ``None`` when nothing is finite.
    """
    thresholds = {r.metric: r.threshold for r in requirements}
    metrics = [m for m in (list(dict.fromkeys(thresholds)) or PLOTTED) if any(finite(r.get(m)) for r in rows)]
    xs = [c for c in inputs if len({r.get(c) for r in rows if finite(r.get(c))}) >= 2]
    if not metrics:
        return None
    from matplotlib.figure import Figure  # no pyplot: its import and figure manager are a sweep's fixed cost

    ncol = 1 + len(xs)
    fig = Figure(figsize=(3.4 * ncol, 2.6 * len(metrics)))
    axes = fig.subplots(len(metrics), ncol, squeeze=False)
    for i, m in enumerate(metrics):
        unit = METRIC_UNITS.get(m, "")
        label = f"{m} [{unit}]" if unit else m
        vals = [r[m] for r in rows if finite(r.get(m))]
        ax = axes[i][0]
        ax.hist(vals, bins=min(50, max(5, int(math.sqrt(len(vals))) + 1)), color="#4477aa", histtype="stepfilled")
        ax.set_xlabel(label)
        ax.set_ylabel("points")
        for j, c in enumerate(xs, start=1):
            pts = [(r[c], r[m]) for r in rows if finite(r.get(c)) and finite(r.get(m))]
            axes[i][j].plot([p[0] for p in pts], [p[1] for p in pts], ".", ms=3, color="#228833")
            axes[i][j].set_xlabel(c)
            axes[i][j].set_ylabel(label)
            if m in thresholds:
                axes[i][j].axhline(thresholds[m], color="#cc3311", ls="--", lw=1)
        if m in thresholds:
            ax.axvline(thresholds[m], color="#cc3311", ls="--", lw=1)
    for ax in axes.flat:  # few ticks: laying out tick labels is most of the drawing time
        ax.locator_params(nbins=4)
    fig.subplots_adjust(
        left=0.8 / (3.4 * ncol),
        right=1 - 0.1 / ncol,
        bottom=0.8 / (2.6 * len(metrics)),
        top=1 - 0.15 / len(metrics),
        wspace=0.5,
        hspace=0.45,
    )  # tight_layout costs 0.3 s
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    caption = (
        f"Histograms of {', '.join(metrics)} over {len(rows)} points"
        + (f", and each against {', '.join(xs)}" if xs else "")
        + ("; dashed: the requirement" if thresholds else "")
    )
    return buf.getvalue(), caption


def write_summary(
    out: Path,
    rows: Sequence[Mapping[str, Any]],
    inputs: Sequence[str],
    requirements: Sequence[Requirement],
    info: Mapping[str, Any],
) -> dict[str, Any]:
    """``summary.json``, ``summary.png`` and ``summary.html`` (the figure embedded); returns the summary."""
    from arfic.io.files import atomic_write_bytes, atomic_write_text

    events: dict[str, int] = {}
    for r in rows:
        events[str(r.get("event"))] = events.get(str(r.get("event")), 0) + 1
    summ = {**dict(info), "points": len(rows), "events": events, "yields": yields(rows, requirements)}
    atomic_write_text(out / "summary.json", json.dumps(summ, indent=1, default=str))
    fig = figure(rows, inputs, requirements)
    if fig is not None:
        atomic_write_bytes(out / "summary.png", fig[0])
    esc = html.escape
    parts = [
        f"<!doctype html><meta charset='utf-8'><title>{esc(str(info.get('scenario', 'sweep')))} sweep</title>",
        "<style>body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}"
        "figure{display:inline-block;margin:.5em}img{max-width:100%}</style>",
        f"<h1>Sweep of {esc(str(info.get('scenario', '')))}: {len(rows)} points</h1>",
        f"<p>{esc(', '.join(f'{k}: {v}' for k, v in events.items()))}</p>",
    ]
    if summ["yields"]:
        parts.append(
            "<h2>Yield</h2><table><tr><th>requirement</th><th>passed</th><th>points</th><th>yield</th>"
            "<th>95 % Wilson interval</th></tr>"
        )
        for y in summ["yields"]:
            parts.append(
                f"<tr><td>{esc(y['requirement'])}</td><td>{y['passed']}</td><td>{y['n']}</td>"
                f"<td>{y['yield']:.4g}</td><td>[{y['wilson95_low']:.4g}, {y['wilson95_high']:.4g}]</td></tr>"
            )
        parts.append("</table>")
    if fig is not None:
        parts.append(
            f"<figure><img alt='summary' src='data:image/png;base64,{base64.b64encode(fig[0]).decode()}'>"
            f"<figcaption>{esc(fig[1])}</figcaption></figure>"
        )
    atomic_write_text(out / "summary.html", "\n".join(parts))
    return summ
