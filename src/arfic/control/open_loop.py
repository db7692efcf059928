"""Open-loop valve-voltage playback (kind ``K_OPEN_LOOP``)."""

from __future__ import annotations

import numpy as np

from arfic.control.arc import common_params
from arfic.control.base import P_FIRST, S_FIRST, CompiledController, K_OPEN_LOOP
from arfic.errors import ConfigError
from arfic.schedule import Schedule


class OpenLoop(CompiledController):
    """Play a valve-voltage schedule u(t) [V], ignoring the measurements.

    Parameters
    ----------
    schedule : Schedule
        Valve voltage versus time, V.
    dt : float
        Control period, s.
    u_max : float
        Valve-voltage limit, V (the schedule is clipped to ±u_max).
    u_safe : float
        Output after a fault (non-finite measurement), V.
    """

    kind = K_OPEN_LOOP

    def __init__(self, schedule: Schedule, *, dt: float = 1e-3, u_max: float = 10.0,
                 u_safe: float = 0.0) -> None:
        if not isinstance(schedule, Schedule):
            raise ConfigError("schedule", schedule, "V", "an arfic.schedule.Schedule of valve voltages")
        self.schedule = schedule
        packed = schedule.pack()
        p = common_params(P_FIRST + packed.size, dt, u_max, u_safe)
        p[P_FIRST:] = packed
        super().__init__(p, np.zeros(S_FIRST))
