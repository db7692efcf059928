"""Quick variants of the hour-long soaks (the full hour runs in ``arfic bench``)."""

from __future__ import annotations

import pytest

from arfic.experiments.soak import SCENARIOS, SOAKS, soak
from arfic.simulation.scenario import load_scenario


@pytest.mark.parametrize("name", SOAKS)
def test_two_minutes_of_the_soak_meet_the_acceptance(name):
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    assert sc.duration == 3600.0 and sc.sensors.profile == "realistic"
    r = soak(sc, duration=120.0)
    assert r["event"] == "completed" and not r["fault"]
    assert not any(r["bound_touched"])
    assert r["drift_ratio"] <= 1.2 and r["u_abs_max"] < r["u_max"]
    lo, hi = r["x_p_range"]
    assert -0.5 < lo and hi < 0.5          # inside the stroke (x_start = 0.5 m, stroke 1 m)
    assert r["met"]
