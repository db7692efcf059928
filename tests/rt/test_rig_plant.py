"""The rig's plant steps exactly like the simulator: same sensor draws, RK4 sub-steps, hold."""

import numpy as np
import pytest

from arfic.rt import rig as rigmod
from arfic.rt.rig import RigPlant
from arfic.simulation.references import reference_eval


@pytest.mark.parametrize("profile, duration", [("ideal", 1.0), ("realistic", 4.5)])
def test_stepwise_plant_is_bit_identical_to_simulate(fig09, short, profile, duration, monkeypatch):
    monkeypatch.setattr(rigmod, "_CHUNK", 1024)  # several noise chunks in the run
    sc = short(fig09, duration, profile).resolve()
    res, _ = sc.run()
    ctrl = sc.make_controller()
    ctrl.reset()
    n = len(res.t)
    plant = RigPlant(sc, n)
    ref, R = sc.reference.pack(), np.zeros(3)
    u, xp = np.empty(n), np.empty(n)
    for k in range(n):
        meas = plant.measure()
        xp[k] = meas[1]
        reference_eval(ref, k * sc.dt, R)
        u[k] = ctrl.step(meas, R)
        assert plant.advance(u[k]) == 0
    np.testing.assert_array_equal(u, res["u"])
    np.testing.assert_array_equal(xp, res["meas_x_p"])
    assert np.all(np.isfinite(plant.x))
    assert profile == "ideal" or np.std(np.diff(xp)) > 0
