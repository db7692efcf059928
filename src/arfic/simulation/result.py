"""The result of a simulation: named signals, the run's parameters, and its end event."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Units of the recorded signals (SI).
SIGNAL_UNITS: dict[str, str] = {
    "t": "s", "x_p": "m", "v": "m/s", "P1": "Pa", "P2": "Pa", "P_L": "Pa", "F_L": "N",
    "u": "V", "u_L": "V", "meas_x_p": "m", "meas_v": "m/s", "meas_P1": "Pa", "meas_P2": "Pa",
    "meas_F_L": "N", "xd_dot": "m/s", "xd_ddot": "m/s^2", "xd_dddot": "m/s^3",
    "xs_dot": "m/s", "xs_ddot": "m/s^2", "xs_dddot": "m/s^3", "theta1": "1/kg",
    "theta2": "N/kg", "theta3": "Pa", "fault": "", "u_raw": "V", "FL_dot": "N/s",
    "m_c": "kg", "b_c": "N*s/m", "z1": "m/s",
}


@dataclass
class SimulationResult:
    """Signals sampled once per control period, with the run's context.

    Attributes
    ----------
    signals : dict of str to ndarray
        Every recorded signal (see :data:`SIGNAL_UNITS` for names and units);
        also reachable as ``result["v"]`` or ``result.v``.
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

    def to_pandas(self):
        """The signals as a :class:`pandas.DataFrame` indexed by time (needs pandas)."""
        import pandas as pd

        df = pd.DataFrame({k: v for k, v in self.signals.items() if k != "t"},
                          index=pd.Index(self.signals["t"], name="t"))
        df.attrs.update({"dt": self.dt, "event": self.event, "seed": self.seed,
                         "units": SIGNAL_UNITS, "metadata": self.metadata})
        return df

    def to_array(self) -> tuple[list[str], np.ndarray]:
        """Column names and a (samples, signals) array."""
        names = list(self.signals)
        return names, np.column_stack([self.signals[n] for n in names])
