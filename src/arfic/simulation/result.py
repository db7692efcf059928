"""The result of a simulation: named signals, the run's parameters, and its end event."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arfic.core.declare import Signal, signal, signals
from arfic.core.layout import DIAG, MEAS, OUT, REF
from arfic.plant.dynamics import INPUTS, OUTPUTS, STATE
from arfic.plant.rig import VALVE_STATE

#: The record's own column.
RECORD = signals("RECORD", __name__, "simulation record", signal("t", "s", "Time"))


def _measured(s: Signal) -> Signal:
    return Signal("meas_" + s.name, s.unit, s.doc, s.eq)


def record_signals(diagnostics=DIAG, load_states=None, valve_states: bool = False) -> tuple[Signal, ...]:
    """The signals of the simulation record, one column each in this order, for a controller whose
    diagnostics are ``diagnostics`` (:data:`~arfic.core.layout.DIAG` and the kind's own after them):
    time, the plant state, F_L, u, u_L, the measurement (``meas_NAME``: NAME measured), the
    reference, the diagnostics, with ``valve_states`` the servo valve's (u_v, u_v_dot: a valve with
    spool dynamics, [D25]) and a load's own states (``load_states``, its declared ``states``): the
    state array's entries after the plant's, in its order.  Every name, unit and meaning comes from its
    component's declaration."""
    sigs = _record_signals(diagnostics)
    if valve_states:
        sigs = (*sigs, *VALVE_STATE.signals)
    if load_states is None:
        return sigs
    taken = sorted({s.name for s in sigs} & set(load_states._fields))
    if taken:
        raise TypeError(f"{load_states.owner}: its states {taken} take names of the record's columns")
    return (*sigs, *load_states.signals)


def _record_signals(diagnostics) -> tuple[Signal, ...]:
    return (
        *RECORD.signals,
        *STATE.signals,
        OUTPUTS.signals[OUTPUTS.F_L],
        *OUT.signals,
        INPUTS.signals[INPUTS.u_L],
        *(_measured(s) for s in MEAS.signals if s.name != "t"),
        *REF.signals,
        *diagnostics.signals,
    )


_KNOWN = (*record_signals(), *INPUTS.signals)
#: Units of the signals of a built-in controller's record and of the plant's inputs (SI; ``""`` dimensionless).
SIGNAL_UNITS: dict[str, str] = {s.name: s.stored_unit for s in _KNOWN}
#: What each signal is (the exported units' variable descriptions, arfic.export).
SIGNAL_DOCS: dict[str, str] = {s.name: s.doc for s in _KNOWN}


@dataclass
class SimulationResult:
    """Signals sampled once per control period, with the run's context.

    Attributes
    ----------
    signals : dict of str to ndarray
        Every recorded signal (:func:`record_signals`); also reachable as ``result["v"]`` or ``result.v``.
    dt : float
        Control period, s.
    event : {"completed", "stroke_end", "diverged"}
        How the run ended.  A run that ends early keeps the samples up to the
        event and says where in ``message``.
    event_time : float or None
        Time at which the run ended early, s.
    seed : int
        Seed of the sensor noise.
    metadata : dict
        The resolved scenario (parameters, controller, sensors) when run from one.
    parameters : dict
        Every argument of the run as plain data: controller (type and parameter
        objects), reference, plant, load, disturbance, sensors, duration, dt,
        substeps, seed.
    periods : int or None
        Control periods simulated (also when the signals were streamed elsewhere).
    units : dict of str to str
        The unit of every recorded signal, from the declarations (``""``: dimensionless).
    contact_time : float or None
        Start of the first period in which the piston met a contact end stop, s ([D25]); the run
        goes on on the stop (``message`` says so too).
    """

    signals: dict[str, np.ndarray]
    dt: float
    event: str = "completed"
    event_time: float | None = None
    message: str = ""
    seed: int = 0
    metadata: dict[str, Any] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    periods: int | None = None
    units: dict[str, str] = field(default_factory=lambda: dict(SIGNAL_UNITS))
    contact_time: float | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    def __getattr__(self, name: str) -> np.ndarray:
        signals = self.__dict__.get("signals", {})
        if name in signals:
            return signals[name]
        raise AttributeError(name)

    @property
    def t(self) -> np.ndarray:
        return self.signals["t"]

    @property
    def completed(self) -> bool:
        return self.event == "completed"

    def __repr__(self) -> str:
        n = len(self.signals.get("t", ())) if self.signals else (self.periods or 0)
        span = f"{n * self.dt:.6g} s" if n else "no samples"
        end = "completed" if self.completed else f"{self.event} at t = {self.event_time:.6g} s"
        ctrl = self.parameters.get("controller", {}).get("type", "")
        name = self.metadata.get("name", "")
        what = ", ".join(x for x in (name, ctrl) if x)
        return (
            f"<SimulationResult{' ' + what if what else ''}: {span} at {1 / self.dt:.6g} Hz, {end}, "
            f"seed {self.seed}, {len(self.signals)} signals>"
        )

    def _repr_html_(self) -> str:
        """A short table for notebooks: the run, then each signal's unit and range."""
        import html

        rows = []
        for k, v in self.signals.items():
            if k == "t" or len(v) == 0:
                continue
            finite = v[np.isfinite(v)]
            rng = f"{finite.min():.4g} … {finite.max():.4g}" if len(finite) else "no finite value"
            rows.append(
                f"<tr><td><code>{html.escape(k)}</code></td><td>{html.escape(self.units.get(k, ''))}"
                f"</td><td>{rng}</td></tr>"
            )
        head = html.escape(repr(self))
        msg = f"<p>{html.escape(self.message)}</p>" if self.message else ""
        return (
            f"<div><p><b>{head}</b></p>{msg}<details><summary>signals</summary><table>"
            f"<tr><th>signal</th><th>unit</th><th>range</th></tr>{''.join(rows)}</table></details></div>"
        )

    def plot(self, *names: str, ax=None, **kwargs):
        """Plot signals against time (default ``v``, ``xd_dot``, ``u``, ``F_L``), one axis per unit.

        Returns the matplotlib axes.  Uses pyplot's current figure when ``ax``
        is not given (the notebook's backend, untouched); ``kwargs`` go to
        ``Axes.plot``.
        """
        names = names or tuple(n for n in ("v", "xd_dot", "u", "F_L") if n in self.signals)
        for n in names:
            if n not in self.signals:
                raise KeyError(f"no signal {n!r}; recorded: {', '.join(self.signals)}")
        groups: dict[str, list[str]] = {}
        for n in names:
            groups.setdefault(self.units.get(n, ""), []).append(n)
        if ax is None:
            import matplotlib.pyplot as plt

            fig, axes = plt.subplots(len(groups), 1, sharex=True, squeeze=False, figsize=(7, 1.9 * len(groups) + 0.6))
            axes = list(axes[:, 0])
        else:
            axes = list(np.atleast_1d(ax))
            if len(axes) != len(groups):
                raise ValueError(f"{len(groups)} units ({', '.join(groups)}) need {len(groups)} axes, got {len(axes)}")
        t = self.signals["t"]
        for a, (unit, members) in zip(axes, groups.items()):
            for n in members:
                a.plot(t, self.signals[n], label=n, **kwargs)
            a.set_ylabel(f"[{unit}]" if unit else "[-]")
            a.legend(loc="best", fontsize="small")
            a.grid(True, alpha=0.3)
        axes[-1].set_xlabel("t [s]")
        return axes[0] if len(axes) == 1 else axes

    def to_pandas(self):
        """The signals as a :class:`pandas.DataFrame` indexed by time (needs pandas: the ``pandas`` extra)."""
        from arfic.core.errors import need

        pd = need("pandas", "pandas")

        df = pd.DataFrame(
            {k: v for k, v in self.signals.items() if k != "t"}, index=pd.Index(self.signals["t"], name="t")
        )
        df.attrs.update(
            {"dt": self.dt, "event": self.event, "seed": self.seed, "units": self.units, "metadata": self.metadata}
        )
        return df

    def to_array(self) -> tuple[list[str], np.ndarray]:
        """Column names and a (samples, signals) array."""
        names = list(self.signals)
        return names, np.column_stack([self.signals[n] for n in names])
