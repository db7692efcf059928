"""Anti-windup of the ARC integral ∫z1 and of the PI integral."""

from __future__ import annotations

from arfic.control import ARC, PIVelocity
from arfic.control.arc import S_INT
from arfic.control.base import D_U_RAW
from arfic.control.pi import S_PI_INT

MEAS = [0.0, 0.0, 0.0, 8e6, 6e6, 1.8e4]


def test_arc_integral_frozen_when_it_would_deepen_saturation():
    c = ARC(u_max=0.1)
    for k in range(20):                      # far too slow: z1 < 0, u wants far above +u_max
        c.step([k * 1e-3] + MEAS[1:], [0.05, 0.0, 0.0])
        assert c.diag[D_U_RAW] > 0.1
    assert c.state[S_INT] == 0.0
    c = ARC(u_max=0.1)
    c.step(MEAS, [-0.05, 0.0, 0.0])          # too fast (z1 > 0) while u_raw < −u_max: frozen too
    assert c.diag[D_U_RAW] < -0.1 and c.state[S_INT] == 0.0
    c = ARC()
    c.step(MEAS, [0.001, 0.0, 0.0])          # unsaturated: integrates T·z1
    assert c.state[S_INT] == -1e-3 * 0.001


def test_pi_integral_frozen_in_saturation():
    c = PIVelocity(u_max=0.5)
    for k in range(20):
        assert c.step([k * 1e-3] + MEAS[1:], [0.05, 0.0, 0.0]) == 0.5
    assert c.state[S_PI_INT] == 0.0
    c = PIVelocity()
    c.step(MEAS, [0.001, 0.0, 0.0])
    assert c.state[S_PI_INT] > 0.0
