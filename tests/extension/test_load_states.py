"""A load with two states of its own (tests/extension/coupled_mass.py, outside src/arfic): integrated with
the plant in the compiled and the Python loop alike, recorded with its units, checked against Radau."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import coupled_mass  # noqa: E402  (registers "coupled_mass")
import p_feedforward  # noqa: E402  (registers "p_ff")

from arfic.core.cache import njit  # noqa: E402
from arfic.core.declare import declared, param, signal, signals  # noqa: E402
from arfic.core.errors import ConfigError  # noqa: E402
from arfic.plant import Actuator  # noqa: E402
from arfic.plant.dynamics import fastest_mode  # noqa: E402
from arfic.plant.loads import register_load  # noqa: E402
from arfic.plant.reference import radau_zoh  # noqa: E402
from arfic.simulation import Sine, simulate  # noqa: E402
from arfic.simulation.simulate import step_limit  # noqa: E402

LOAD = coupled_mass.CoupledMass(mass=50.0, stiffness=2.0e5, damping=200.0)


def _run(compiled: bool, substeps: int = 2):
    return simulate(
        p_feedforward.PFeedForward(),
        Sine(amplitude=0.05, frequency=2.0),
        actuator=Actuator(load=LOAD),
        duration=0.4,
        substeps=substeps,
        compiled=compiled,
    )


@pytest.fixture(scope="module")
def runs():
    return _run(True), _run(False)


def test_the_states_are_the_loads_declaration():
    act = Actuator(load=LOAD)
    assert act.state_names[-2:] == ("x_L", "v_L")
    assert act.initial_state()[-2:].tolist() == [0.0, 0.0]


def test_compiled_and_python_loops_agree_bit_for_bit_with_the_states_recorded(runs):
    a, b = runs
    assert a.completed and b.completed
    assert set(a.signals) == set(b.signals) and {"x_L", "v_L"} <= set(a.signals)
    for name in a.signals:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert a.units["x_L"] == "m" and a.units["v_L"] == "m/s"
    # the load force is the coupling's, and the load mass follows the piston
    F = LOAD.stiffness * (a["x_p"] - a["x_L"]) + LOAD.damping * (a["v"] - a["v_L"])
    np.testing.assert_allclose(a["F_L"], F, rtol=1e-12, atol=1e-9)
    assert np.max(np.abs(a["x_L"])) > 0.5 * np.max(np.abs(a["x_p"])) > 0.0


def _radau_errors(res, n=200):
    """Largest |RK4 − Radau| of x_p, v, x_L, v_L over the first ``n`` periods, Radau holding the run's u."""
    act = Actuator(load=LOAD)
    ref = radau_zoh(act, lambda k, x: float(res["u"][k]), n)
    names = act.state_names
    return {m: float(np.max(np.abs(res[m][:n] - ref[:, names.index(m)]))) for m in ("x_p", "v", "x_L", "v_L")}


def test_motion_agrees_with_radau_at_rk4s_order(runs):
    """Radau (rtol 1e-10) on the run's own valve voltages: the load's states agree to 3e-11 m and 5e-9 m/s
    (measured 2.2e-11, 3.7e-9 at 2 substeps), and halving RK4's step divides every error by about 2^4."""
    e2 = _radau_errors(runs[0])
    e4 = _radau_errors(_run(True, substeps=4))
    assert e2["x_L"] < 3e-11 and e2["v_L"] < 5e-9 and e2["x_p"] < 2e-9 and e2["v"] < 5e-7, e2
    for name in e2:
        assert 10.0 < e2[name] / e4[name] < 25.0, (name, e2[name], e4[name])


def test_the_step_check_sees_the_coupling():
    plant = Actuator().plant
    soft, stiff = (abs(fastest_mode(plant, coupled_mass.CoupledMass(stiffness=k)).rate) for k in (2e5, 1e11))
    assert stiff > 10 * soft  # linear_terms: the coupling's stiffness on the piston
    with pytest.raises(ConfigError, match="the load mass on its coupling"):
        simulate(
            p_feedforward.PFeedForward(),
            Sine(),
            actuator=Actuator(load=coupled_mass.CoupledMass(mass=0.05, stiffness=1e8, damping=0.0)),
            duration=0.01,
        )


@pytest.mark.parametrize("m, k, c", [(0.05, 1e8, 0.0), (1.0, 1e9, 100.0), (50.0, 2e5, 200.0)])
def test_the_checked_mode_is_the_fastest_eigenvalue(m, k, c):
    """The check's fastest mode (the piston's, or the load's own ``state_modes``) against the eigenvalues of
    the finite-difference Jacobian of rhs at the start (numpy.linalg in a test only): within 0.2 %
    (measured 2e-8, 6e-7 and 9e-4)."""
    act = Actuator(load=coupled_mass.CoupledMass(mass=m, stiffness=k, damping=c))
    x0 = act.initial_state()
    J = np.empty((len(x0), len(x0)))
    for j in range(len(x0)):
        h = 1e-7 * max(1.0, abs(x0[j]))
        e = np.zeros(len(x0))
        e[j] = h
        J[:, j] = (act.rhs(0.0, x0 + e, 0.0) - act.rhs(0.0, x0 - e, 0.0)) / (2.0 * h)
    live = [i for i, n in enumerate(act.state_names) if n not in ("P_L", "u_v", "u_v_dot")]  # held entries
    fastest = max(abs(np.linalg.eigvals(J[np.ix_(live, live)])))
    _, mode, _ = step_limit(act, 1e-3)
    assert abs(abs(mode.rate) - fastest) < 2e-3 * fastest, (mode, fastest)


def test_the_c_export_refuses_a_load_with_states():
    from arfic.export.plant_c import plant_c

    with pytest.raises(ConfigError, match="load.kind"):
        plant_c(coupled_mass.CoupledMass)


def test_states_without_their_kernel_are_refused_at_definition():
    @njit
    def f(xp, v, PL, F_in, A3, lp, q):
        return 0.0

    @njit
    def z(load, t=0.0):
        return 0.0

    with pytest.raises(TypeError, match="state_kernel"):

        @register_load("half_declared")
        @declared(prefix="load.")
        class HalfDeclared:
            k: float = param(1.0, "N/m", "positive", doc="Stiffness")
            force_kernel, input_kernel, params_kernel, chamber = f, z, z, False
            states = signals("HALF", __name__, "load 'half'", signal("y", "m", "A position"))

            def pack(self):
                return np.zeros(2)

            def to_dict(self):
                return {}

            def linear_terms(self, plant):
                return 0.0, 0.0


def test_arfic_run_writes_the_states_with_their_units(tmp_path):
    from click.testing import CliRunner

    from arfic.cli import main
    from arfic.io import read_table

    f = tmp_path / "coupled.toml"
    f.write_text(
        '\nname = "coupled"\nduration = 0.2\n[reference]\nkind = "constant"\nvalue = 0.02\n'
        '[load]\nkind = "coupled_mass"\nmass = 50.0\nstiffness = 2.0e5\ndamping = 200.0\n'
        '[controller]\nkind = "p_ff"\n[metrics]\nsettle_time = 0.1\n'
    )
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["run", str(f), "--out", str(out)])
    assert r.exit_code == 0, r.output
    ts = read_table(out / "timeseries.parquet")
    assert list(ts.columns)[-2:] == ["x_L", "v_L"] and ts.units["x_L"] == "m" and ts.units["v_L"] == "m/s"
    x_L, x_p = ts["x_L"][-1], ts["x_p"][-1]
    assert x_L > 0.0 and abs(x_L - x_p) < 0.05 * x_p  # the load mass follows the piston


@register_load("coupled_mass_without_modes")
@declared(prefix="load.")
class _NoModes:
    """coupled_mass's kernels, without state_modes: the finite-difference fallback checks its states."""

    mass: float = param(0.05, "kg", "positive", doc="Load mass m_L")
    stiffness: float = param(1e8, "N/m", "positive", doc="Coupling stiffness k_c")
    damping: float = param(0.0, "N*s/m", "nonneg", doc="Coupling damping c_c")
    force_kernel, input_kernel, params_kernel, chamber = (
        coupled_mass._force,
        coupled_mass._input,
        coupled_mass._params,
        False,
    )
    states, state_kernel = coupled_mass.COUPLED_STATE, coupled_mass._rates

    def pack(self):
        return np.array([float(self.code), self.mass, self.stiffness, self.damping])

    def to_dict(self):
        return {"kind": "coupled_mass_without_modes"}

    def linear_terms(self, plant):
        return self.stiffness, self.damping


@pytest.mark.parametrize("m, k, c", [(0.05, 1e8, 0.0), (1.0, 1e9, 100.0), (50.0, 2e5, 200.0), (50.0, 2e5, 1e5)])
def test_without_state_modes_the_check_takes_the_states_jacobian(m, k, c):
    """The fallback's |λ| against the held-piston load's analytic one (ω = √(k/m_L), or the overdamped
    faster root): never slower, at most 2 % faster (measured 1.0000, 1.0102, 1.0039, 1.0007)."""
    load = _NoModes(mass=m, stiffness=k, damping=c)
    ((rate, what),) = load.state_modes(Actuator().plant)
    w, z = np.sqrt(k / m), c / (2.0 * np.sqrt(k * m))
    exact = w if z < 1.0 else w * (z + np.sqrt(z * z - 1.0))
    assert 1.0 - 1e-12 <= abs(rate) / exact < 1.02, (abs(rate), exact)
    if m == 0.05:
        with pytest.raises(ConfigError, match="the load's own states"):
            simulate(p_feedforward.PFeedForward(), Sine(), actuator=Actuator(load=load), duration=0.01)


def test_a_valve_with_dynamics_records_its_states_before_the_loads():
    # the record's last columns are the state array's last entries: the spool's (u_v, u_v_dot), then the load's
    from arfic.plant.rig import ServoValve

    act = Actuator(load=LOAD, valve=ServoValve(kind="second_order"))
    a, b = (
        simulate(
            p_feedforward.PFeedForward(), Sine(amplitude=0.05, frequency=2.0), actuator=act, duration=0.1, compiled=c
        )
        for c in (True, False)
    )
    assert list(a.signals)[-4:] == ["u_v", "u_v_dot", "x_L", "v_L"] == list(act.state_names[5:])
    for name in a.signals:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert np.max(np.abs(a["u_v"])) > 0.0 and a["x_L"][0] == 0.0 and np.max(np.abs(a["x_L"])) > 0.0
