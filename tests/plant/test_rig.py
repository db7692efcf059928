"""The rig's parts ([D25], :mod:`arfic.plant.rig`) against independent results: the servo valve
against the analytic second-order step response and scipy's Radau (rtol 1e-10), the delay against a
hand-computed sequence of applied voltages, the end stops against the static penetration F/k and
the undamped mass-spring bound on the impact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arfic.control import OpenLoop
from arfic.core.errors import ConfigError
from arfic.plant.dynamics import X_UV, X_UVD, Actuator, plant_kernels, rhs
from arfic.plant.loads import PrescribedForce
from arfic.plant.params import PlantParams
from arfic.plant.reference import radau_zoh
from arfic.plant.rig import DAQ, N_RIG, RIG, EndStops, ServoValve
from arfic.core.schedule import Schedule
from arfic.simulation import Constant, simulate
from arfic.simulation.scenario import parse_scenario

DT = 1e-3
VALVE = ServoValve(kind="second_order", frequency=100.0, damping=0.7)


def _advance(act: Actuator, x: np.ndarray, u: float, rig: np.ndarray, n_sub: int = 2) -> int:
    p, load, _ = act.packed
    return plant_kernels(type(act.load)).period_advance(x, u, (0.0, 0.0), DT, n_sub, p, load, rig)


def _step_error(n_sub: int) -> float:
    """Largest error of u_v [V] and u̇_v/ω_v over 40 ms after a 1 V step from rest, against the analytic
    1 − e^(−ζωt)(cos ω_d t + ζ/√(1−ζ²) sin ω_d t) and its derivative."""
    act = Actuator(plant=PlantParams(bulk_model="constant"), load=PrescribedForce(), valve=VALVE)
    x, rig = act.initial_state(), DAQ().state()
    assert len(x) == 7 and act.state_names[5:] == ("u_v", "u_v_dot")
    w, z = VALVE.omega, VALVE.damping
    wd = w * math.sqrt(1.0 - z * z)
    worst = 0.0
    for k in range(1, 41):
        assert _advance(act, x, 1.0, rig, n_sub) == 0
        t = k * DT
        exact = 1.0 - math.exp(-z * w * t) * (math.cos(wd * t) + z / math.sqrt(1 - z * z) * math.sin(wd * t))
        rate = math.exp(-z * w * t) * w / math.sqrt(1 - z * z) * math.sin(wd * t)
        worst = max(worst, abs(x[X_UV] - exact), abs(x[X_UVD] - rate) / w)
    return worst


def test_spool_step_response_is_the_analytic_second_order():
    e2, e4 = _step_error(2), _step_error(4)
    assert e2 < 1e-4 and e4 < 6e-6  # measured 6.2e-5 and 3.7e-6 V (h·ω_v = 0.31 at 2 sub-steps)
    assert 14.0 < e2 / e4 < 19.0  # RK4's fourth order: measured 16.8


@pytest.mark.parametrize("f_hz", [30.0, 100.0, 250.0])
def test_spool_frequency_response_is_the_analytic_second_order(f_hz):
    """u = sin(2πft) held over steps of 10 µs; after 10 cycles the spool's amplitude and phase against
    H(jω) = ω_v²/(ω_v² − ω² + 2jζω_vω), with the hold's half-step lag π f T added to the phase."""
    act = Actuator(plant=PlantParams(bulk_model="constant"), load=PrescribedForce(), valve=VALVE)
    p, load, _ = act.packed
    advance = plant_kernels(PrescribedForce).period_advance
    T, x, rig = 1e-5, act.initial_state(), DAQ().state()
    n_cycle = int(round(1.0 / (f_hz * T)))
    t, y = [], []
    for k in range(12 * n_cycle):
        advance(x, math.sin(2 * math.pi * f_hz * k * T), (0.0, 0.0), T, 1, p, load, rig)
        if k >= 10 * n_cycle - 1:
            t.append((k + 1) * T)
            y.append(x[X_UV])
    w = 2 * math.pi * f_hz
    M = np.column_stack([np.sin(w * np.array(t)), np.cos(w * np.array(t))])
    a, b = np.linalg.lstsq(M, np.array(y), rcond=None)[0]
    H = VALVE.omega**2 / complex(VALVE.omega**2 - w * w, 2 * VALVE.damping * VALVE.omega * w)
    assert math.hypot(a, b) == pytest.approx(abs(H), rel=1e-4)
    assert math.atan2(b, a) == pytest.approx(math.atan2(H.imag, H.real) - math.pi * f_hz * T, abs=1e-4)


def test_spool_saturates_the_flows_not_the_state():
    act = Actuator(valve=ServoValve(kind="second_order", saturation=2.0))
    x = act.initial_state()
    x[X_UV] = 5.0
    at_limit = act.initial_state()
    at_limit[X_UV] = 2.0
    dx, dl = rhs(0.0, x, 5.0, act), rhs(0.0, at_limit, 5.0, act)
    assert dx[2] == dl[2] and dx[3] == dl[3]  # the orifices see clip(u_v) = 2 V in both
    assert dx[X_UV] == 0.0 and dx[X_UVD] == 0.0  # the state itself is linear: at u = u_v = 5 V it rests
    assert dl[X_UVD] == pytest.approx(act.valve.omega**2 * 3.0, rel=1e-15)


def test_plant_with_valve_matches_radau():
    """Open-loop voltage steps through the 100 Hz valve: the simulator's RK4 against Radau (rtol 1e-10)."""
    sched = Schedule((0.0, 0.05, 0.12, 0.2), (1.0, -2.0, 3.0, 0.5), "previous", name="u")
    act = Actuator(valve=VALVE)
    n = 300
    ref = radau_zoh(act, lambda k, x: float(sched.values[np.searchsorted(sched.times, k * DT, "right") - 1]), n)
    res = simulate(OpenLoop(sched, dt=DT), Constant(0.0), actuator=act, duration=n * DT, dt=DT, substeps=4)
    err_v = np.max(np.abs(res["v"] - ref[:, 1]))
    err_p = np.max(np.abs(res["P1"] - ref[:, 2]))
    # measured 8.9e-7 m/s, 31 Pa (at 2 sub-steps 5.1e-6 m/s; the plant without the valve 1.7e-6 there)
    assert err_v < 1.5e-6 and err_p < 100.0


def test_ideal_valve_and_no_delay_are_the_old_plant_bit_for_bit():
    act0, act1 = Actuator(), Actuator(valve=ServoValve(kind="ideal"), end_stops=EndStops(kind="event"))
    assert act0.packed[0].tobytes() == act1.packed[0].tobytes() and len(act1.initial_state()) == 5
    ctrl = OpenLoop(Schedule((0.0, 0.1), (1.0, -1.0), "previous", name="u"), dt=DT)
    a = simulate(ctrl, Constant(0.0), duration=0.3)
    b = simulate(ctrl, Constant(0.0), duration=0.3, daq=DAQ(delay=0.0))
    for name in a.signals:
        assert a[name].tobytes() == b[name].tobytes(), name


@pytest.mark.parametrize("delay", [1.0, 1.5, 2.0, 0.25])
def test_delay_applies_the_hand_computed_voltages(delay):
    """Commands c_k = k + 1 V: with d = n + f, period k is driven by c_(k−n−1) for f·T, then c_(k−n)."""
    act = Actuator(load=PrescribedForce())
    p, load, _ = act.packed
    rk4 = plant_kernels(PrescribedForce).rk4_advance
    n, f = int(delay), delay - int(delay)
    x, y, rig = act.initial_state(), act.initial_state(), DAQ(delay=delay).state()

    def c(j):
        return float(j + 1) if j >= 0 else 0.0  # 0 V before the first command

    for k in range(8):
        _advance(act, x, c(k), rig)
        if f > 0:
            rk4(y, c(k - n - 1), (0.0, 0.0), f * DT / 2, 2, p, load)
        rk4(y, c(k - n), (0.0, 0.0), (1.0 - f) * DT / 2, 2, p, load)
        assert x.tobytes() == y.tobytes(), k
        held = [c(k - i) for i in range(n + 1)]
        assert list(rig[N_RIG:]) == held


def test_one_period_delay_is_the_commands_shifted_by_one_period():
    sched = Schedule((0.0, 0.02, 0.05), (2.0, -1.0, 0.5), "previous", name="u")
    late = Schedule((0.0, 0.001, 0.021, 0.051), (0.0, 2.0, -1.0, 0.5), "previous", name="u")
    a = simulate(OpenLoop(sched, dt=DT), Constant(0.0), duration=0.1, daq=DAQ(delay=1.0))
    b = simulate(OpenLoop(late, dt=DT), Constant(0.0), duration=0.1)
    assert a["v"].tobytes() == b["v"].tobytes() and a["P1"].tobytes() == b["P1"].tobytes()


def _on_stop(stops: EndStops, u: float = 5.0, duration: float = 1.0):
    plant = PlantParams(stroke=0.2, x_start=0.15)
    act = Actuator(plant=plant, load=PrescribedForce(), end_stops=stops)
    ctrl = OpenLoop(Schedule.constant(u, name="u"), model=plant, dt=DT)
    return act, simulate(ctrl, Constant(0.0), actuator=act, duration=duration)


def test_end_stop_holds_the_piston_at_the_static_penetration():
    stops = EndStops(kind="contact")
    act, res = _on_stop(stops)
    p = act.plant
    assert res.completed and res.contact_time is not None and 0.2 < res.contact_time < 0.6
    assert "end stop" in res.message
    k = len(res.t) - 1
    # at rest on the stop: k·δ = the hydraulic and gravity forces (Eq 1 with F_L = 0, v = 0)
    F = p.A1 * res["P1"][k] - p.A2 * res["P2"][k] + p.G
    delta = res["x_p"][k] - p.x_max
    assert abs(res["v"][k]) < 1e-6
    assert delta == pytest.approx(F / stops.stiffness, rel=1e-3)
    # the impact: the penetration never exceeds the undamped bound F/k + √((F/k)² + m v²/k) at the hit speed
    i = int(np.argmax(res["x_p"] > p.x_max))
    v_hit = float(np.max(res["v"][max(i - 3, 0) : i + 1]))
    bound = F / stops.stiffness + math.sqrt((F / stops.stiffness) ** 2 + p.m * v_hit**2 / stops.stiffness)
    assert 0.0 < np.max(res["x_p"]) - p.x_max <= bound


def test_event_stops_still_end_the_run():
    _, res = _on_stop(EndStops(kind="event"))
    assert res.event == "stroke_end" and res.contact_time is None


def test_a_stop_too_stiff_for_the_substeps_is_refused():
    base = {"load": {"kind": "none"}, "controller": {"kind": "pi"}, "reference": {"kind": "constant", "value": 0.02}}
    parse_scenario({**base, "end_stops": {"kind": "contact", "stiffness": 1e9}})
    with pytest.raises(ConfigError) as e:
        parse_scenario({**base, "end_stops": {"kind": "contact", "stiffness": 1e10}})
    assert e.value.field == "substeps" and "at least 3" in e.value.allowed and "K = " in e.value.allowed
    assert "the end stops" in e.value.allowed and "end_stops.stiffness 1e+10 N/m" in e.value.allowed  # the cause named
    with pytest.raises(ConfigError) as e:
        parse_scenario({**base, "valve": {"kind": "second_order", "frequency": 1000.0}})
    assert e.value.field == "substeps" and "servo valve" in e.value.allowed


@pytest.mark.parametrize(
    "section, key, value",
    [
        ("valve", "frequency", -100.0),
        ("valve", "damping", 0.0),
        ("valve", "kind", "third_order"),
        ("end_stops", "stiffness", 0.0),
        ("daq", "delay", 17.0),
        ("daq", "delay", -1.0),
    ],
)
def test_bad_rig_values_name_the_field(section, key, value):
    with pytest.raises(ConfigError) as e:
        parse_scenario({section: {key: value}})
    assert e.value.field == f"{section}.{key}"
    if key != "kind":  # the whole declared range at once, also for a value that fails the sign first
        assert "within [" in e.value.allowed, e.value.allowed


def test_rig_state_layout():
    rig = DAQ(delay=2.5).state()
    assert rig[RIG.contact] == -1.0 and rig[RIG.n_delay] == 2.0 and rig[RIG.frac] == 0.5 and len(rig) == N_RIG + 3


@pytest.mark.parametrize(
    "command, text, needle",
    [
        (["run"], "[valve]\nkind = 'second_order'\nfrequency = -5.0\n", "valve.frequency = -5.0 Hz"),
        (["run"], "[daq]\ndelay = 20\n", "daq.delay = 20.0 periods: must be within [0, 16]"),
        (["export", "plant"], "[valve]\nkind = 'second_order'\n", "valve.kind"),
        (["export", "plant"], "[daq]\ndelay = 1.0\n", "daq.delay"),
        (["export", "fmu", "--part", "plant"], "[end_stops]\nkind = 'contact'\n", "end_stops.kind"),
    ],
)
def test_bad_or_unexported_rig_exits_2_with_one_line(tmp_path, command, text, needle):
    import subprocess
    import sys

    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    proc = subprocess.run(
        [sys.executable, "-m", "arfic.cli", *command, str(bad), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and err[0].startswith("arfic: error:"), proc.stderr
    assert not (tmp_path / "o").exists()


def test_five_state_tools_refuse_spool_dynamics():
    from arfic.plant.iosys import operating_point

    with pytest.raises(ConfigError) as e:
        operating_point(0.02, -2.0, Actuator(valve=VALVE))
    assert e.value.field == "valve.kind"
    with pytest.raises(ValueError, match="7 entries"):
        rhs(0.0, np.zeros(5), 0.0, Actuator(valve=VALVE))


def test_a_run_on_a_contact_stop_says_when_it_met_it(tmp_path):
    import json

    from click.testing import CliRunner

    from arfic.cli import main

    sc = tmp_path / "stop.toml"
    sc.write_text(
        "duration = 1.5\n[plant]\nstroke = 0.2\nx_start = 0.15\n[load]\nkind = 'none'\n"
        "[controller]\nkind = 'open_loop'\n[controller.schedule]\ntimes = [0.0]\nvalues = [5.0]\n"
        "[end_stops]\nkind = 'contact'\n"
    )
    r = CliRunner().invoke(main, ["run", str(sc), "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    assert "completed (the piston met an end stop in the period starting at t = 0.3" in r.output
    manifest = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert 0.3 < manifest["end_stop_contact_s"] < 0.4


def test_a_valve_with_dynamics_records_its_spool_states():
    # u_v and u_v_dot were not recordable; they are columns of the record when the valve has dynamics, and only then
    ctrl = OpenLoop(Schedule.constant(1.0, name="u"), dt=DT)
    act = Actuator(plant=PlantParams(bulk_model="constant"), load=PrescribedForce(), valve=VALVE)
    runs = [simulate(ctrl, Constant(0.0), actuator=act, duration=0.05, compiled=c) for c in (True, False)]
    x, rig = act.initial_state(), DAQ().state()
    want = []
    for _ in range(50):  # the record samples each period's start
        want.append(x[[X_UV, X_UVD]].copy())
        assert _advance(act, x, 1.0, rig) == 0
    for res in runs:
        assert list(res.signals)[-2:] == ["u_v", "u_v_dot"] and (res.units["u_v"], res.units["u_v_dot"]) == ("V", "V/s")
        np.testing.assert_array_equal(np.stack([res["u_v"], res["u_v_dot"]], axis=1), np.array(want))
    assert 0.99 < runs[0]["u_v"][-1] < 1.01  # settled on the 1 V command (ζ = 0.7, 100 Hz: within 1 % by 10 ms)
    plain = simulate(ctrl, Constant(0.0), actuator=Actuator(load=PrescribedForce()), duration=0.05)
    assert "u_v" not in plain.signals and "u_v_dot" not in plain.signals


def test_arfic_run_records_the_spool_states_with_their_units(tmp_path):
    from click.testing import CliRunner

    from arfic.cli import main
    from arfic.io import read_table

    sc = tmp_path / "valve.toml"
    sc.write_text("duration = 2.0\n[valve]\nkind = 'second_order'\n")
    r = CliRunner().invoke(main, ["run", str(sc), "--out", str(tmp_path / "o"), "--record", "u,u_v,u_v_dot"])
    assert r.exit_code == 0, r.output
    t = read_table(tmp_path / "o" / "timeseries.parquet")
    assert list(t.columns) == ["t", "u", "u_v", "u_v_dot"] and t.units["u_v"] == "V" and t.units["u_v_dot"] == "V/s"
    assert t["u_v"][0] == 0.0  # the spool starts centred, then follows the command (3.2e-5 V after 1 s)
    assert np.max(np.abs(t["u_v"] - t["u"])[t["t"] >= 1.0]) < 1e-4
    sc.write_text("duration = 2.0\n")
    r = CliRunner().invoke(main, ["run", str(sc), "--out", str(tmp_path / "p"), "--record", "u_v"])
    assert r.exit_code == 2 and "--record = 'u_v': must be signal names from: t, x_p" in r.output, r.output
