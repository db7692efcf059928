"""The simulator's boundary: the RK4 step checked against the plant's fastest linear mode."""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

from arfic.control import ARC
from arfic.errors import ConfigError
from arfic.plant.dynamics import Actuator
from arfic.plant.loads import SpringDamper
from arfic.simulation import Constant, simulate
from arfic.simulation.simulate import rk4_limit


def _gain(z: complex) -> float:
    return abs(1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24)  # RK4's amplification of one step


def test_rk4_limit_is_the_edge_of_the_stability_region():
    assert rk4_limit(-1.0) == pytest.approx(2.7853, abs=1e-4)
    assert rk4_limit(1j) == pytest.approx(2 * math.sqrt(2), abs=1e-9)
    for deg in np.linspace(90.0, 180.0, 91):
        d = cmath.exp(1j * math.radians(deg))
        r = rk4_limit(d)
        assert 2.6155 < r < 2.961  # widest at 98°: 2.9601
        assert all(_gain(f * r * d) <= 1.0 for f in np.linspace(0.0, 0.999, 200)) and _gain(1.001 * r * d) > 1.0


def test_a_step_rk4_cannot_take_is_refused_and_the_step_it_names_works():
    # ARC into a 1e10 N/m contact: h·|λ| = 3.79 at 2 substeps "completed" with F_L up to 1 MN, v ±1.6 m/s
    act = Actuator(load=SpringDamper(1e10, 2e3, 0.02))
    with pytest.raises(ConfigError, match=r"substeps = 2: must be at least 3 at dt = 0.001 s: .* h·\|λ\| = 3.79 "
                                          r"for the oscillation of the mass .* \|λ\| = 7571 rad/s"):
        simulate(ARC(), Constant(0.01), actuator=act, duration=4.0)
    r3, r6 = (simulate(ARC(), Constant(0.01), actuator=act, duration=4.0, substeps=n) for n in (3, 6))
    assert r3.completed and r6.completed
    stall = act.plant.A1 * act.plant.P_s + act.plant.G  # N, the most the drive can push at rest
    assert np.max(r3.F_L) <= stall * (1 + 1e-9) and np.max(np.abs(r3.v)) < 0.012  # m/s: 0.0110 measured
    # 3 substeps against 6: 2.6 kN apart at the kink of the contact's onset (2.4 % of the stall force), then equal
    assert np.max(np.abs(r3.F_L - r6.F_L)) < 0.05 * stall and abs(r3.F_L[-1] - r6.F_L[-1]) < 1e-3
