"""arfic check: the sampled closed loop's linearisation, Eqs 18 and 26, against simulation."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from arfic.analysis.check import check
from arfic.analysis.closed_loop import PeriodMap, closed_loop_ss, jacobian, steady_point
from arfic.cli import main
from arfic.simulation.scenario import load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[2]
FIG5 = ROOT / "scenarios" / "paper" / "fig05_arc_sine.toml"
FIG9 = ROOT / "scenarios" / "paper" / "fig09_arfic.toml"


def _with_gains(sc, a, b):
    args = dict(sc.controller_args)
    g = args["params"]
    args["params"] = dataclasses.replace(g, k2s1=g.k2s1 * a, k3s1=g.k3s1_value * b)
    return dataclasses.replace(sc, controller_args=args)


@pytest.fixture(scope="module")
def fig5():
    """Fig 5 with the paper's literal law (its Table 5 gains)."""
    sc = load_scenario(FIG5).resolve()
    args = dict(sc.controller_args)
    args["params"] = dataclasses.replace(args["params"], law="paper")
    return dataclasses.replace(sc, controller_args=args)


@pytest.mark.parametrize("profile,law", [("ideal", "paper"), ("realistic", "paper"), ("realistic", "robust")])
def test_linearisation_predicts_the_nonlinear_map(fig5, profile, law):
    """J^n δ against n periods of the nonlinear loop from z* + δ (the Jacobian is the loop's)."""
    args = dict(fig5.controller_args)
    args["params"] = dataclasses.replace(args["params"], law=law)
    sc = dataclasses.replace(fig5, sensors=dataclasses.replace(fig5.sensors, profile=profile), controller_args=args)
    pm = PeriodMap(sc, 0.03, -2.0)
    z = steady_point(pm)
    np.testing.assert_allclose(pm.step(z)[0], z, rtol=0, atol=1e-8 * pm.scale.max())
    J = jacobian(pm, z)
    delta = 1e-4 * pm.scale * np.linspace(1.0, -1.0, pm.n)
    y = z + delta
    for _ in range(30):
        y = pm.step(y)[0]
    lin = np.linalg.matrix_power(J, 30) @ delta
    err = np.abs((y - z) - lin) / pm.scale
    assert err.max() < 1e-3 * np.abs(lin / pm.scale).max()
    # python-control's view of the same loop: poles and the command response
    control = pytest.importorskip("control")
    sys_ = closed_loop_ss(pm, z)
    np.testing.assert_allclose(
        np.sort_complex(control.poles(sys_)), np.sort_complex(np.linalg.eigvals(J)), rtol=1e-9, atol=1e-12
    )
    w = np.array([1.0, 30.0, 300.0])
    H = control.frequency_response(sys_[0, 0], w).complex.ravel()
    zk = np.exp(1j * w * sc.dt)
    want = [np.linalg.solve(zz * np.eye(pm.n) - J, sys_.B[:, 0])[0] for zz in zk]
    np.testing.assert_allclose(H, want, rtol=1e-9)


def test_paper_gains_pass_with_their_numbers(fig5):
    r = check(fig5)
    assert r.passed
    P, g = fig5.plant, fig5.controller_args["params"]
    # Γ2 ≈ 5e-12 makes the regressor terms tiny: k2 ≈ θ1min A1 k2s1, k3 ≈ θ3min k3s1 − 2√(b d)
    assert r.eq18.k_max == pytest.approx(g.theta_min[0] * P.A1 * g.k2s1, rel=1e-3)
    assert 0 < r.eq26.k_max < g.theta_min[2] * g.k3s1_value
    # at the start, where the sine's 0.6 m of travel ends and where the oil columns are softest on the way
    assert [s.v_ref for s in r.stability] == pytest.approx([0.01, 0.03, 0.05] * 3)
    assert [s.x_p for s in r.stability] == pytest.approx([0.0] * 3 + [0.6] * 3 + [0.36] * 3, abs=2e-3)
    assert all(0.99 < s.spectral_radius < 1.0 for s in r.stability)


def test_check_agrees_with_simulation_across_the_stability_boundary(fig5):
    """Independent finding: k2s1 × 5 and k3s1 × 6 unstable at 1 kHz, × 4 and × 5.5 stable."""
    base = None
    for a, b in [(1, 1), (4, 1), (5, 1), (1, 5.5), (1, 6), (3, 3)]:
        sc = _with_gains(fig5, a, b)
        res, m = sc.run()
        rms = m["rms_velocity_error"]
        base = rms if (a, b) == (1, 1) else base
        sim_stable = res.completed and m["u_saturated_s"] <= 1.0 and rms is not None and rms <= 10 * base
        assert check(sc).passed == sim_stable, (a, b)
        assert sim_stable == ((a, b) in [(1, 1), (4, 1), (1, 5.5)]), (a, b)


def test_gain_conditions_fail_for_fast_adaptation_and_arfic_is_checked(fig5):
    args = dict(fig5.controller_args)
    args["params"] = dataclasses.replace(args["params"], gamma=(1e-18, 1e-2, 1e4))
    r = check(dataclasses.replace(fig5, controller_args=args))
    # Γ2 φ2 needs a large C_θ3 in Eq 18, which Eq 26 pays for through ∂α2/∂θ̂2: no k2, k3 > 0 together
    assert min(r.eq18.k_max, r.eq26.k_max) < 0 and not r.passed
    r9 = check(load_scenario(FIG9))
    assert r9.passed and r9.controller == "arfic" and len(r9.stability) == 6  # 2 loads at x_p = 0, 0.4 and 0.364 m


def test_cli_check(tmp_path):
    out = tmp_path / "chk"
    r = CliRunner().invoke(main, ["check", str(FIG5), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "Eq 18" in r.output and "Eq 26" in r.output and "check: pass" in r.output
    data = json.loads((out / "check.json").read_text())
    assert data["passed"] and data["eq26"]["holds"]
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    # k2s1 = 3e8: simulated 4 s, the valve chatters ±10 V.  9.3e7 failed the check with the observers tuned for
    # the realistic profile; with the ideal sensors' 250 Hz motion observer [D24] it passes and simulates stably.
    text = FIG5.read_text().replace(
        'kind = "arc"              # Tables 4 and 5 (ARCParams defaults)',
        'kind = "arc"\n[controller.params]\nk2s1 = 3e8',
    )
    bad = tmp_path / "x5.toml"
    bad.write_text(text)
    r = CliRunner().invoke(main, ["check", str(bad)])
    assert r.exit_code == 1 and "check: FAIL" in r.output
    bad.write_text(text.replace("k2s1 = 3e8", "k2s1 = -1.0"))
    r = CliRunner().invoke(main, ["check", str(bad)])
    assert r.exit_code == 2 and r.output.count("arfic: error:") == 1 and "k2s1" in r.output
    r = CliRunner().invoke(main, ["check", str(ROOT / "scenarios" / "open_loop_valve_steps.toml")])
    assert r.exit_code == 2 and "feedback controller" in r.output


def test_v3_log_matches_the_simulators_run(fig5):
    """z2 = z1 + k1 ∫z1 rebuilt from simulate()'s record; V3 = ½ z2² + ½ z3² decays after the start."""
    from arfic.analysis.check import lyapunov_log

    sc = dataclasses.replace(fig5, duration=2.0)
    log = lyapunov_log(sc)
    res, _ = sc.run()
    z1 = res["z1"]
    k1, dt = sc.controller_args["params"].k1, sc.dt
    integ = np.concatenate([[0.0], np.cumsum(z1)[:-1] * dt])  # ∫z1 before each step (no saturation here)
    np.testing.assert_allclose(log["z2"], z1 + k1 * integ, rtol=1e-9, atol=1e-12)
    V3 = log["V3"]
    assert np.all(np.isfinite(V3)) and np.all(V3 >= 0)
    assert np.median(V3[-500:]) < 1e-3 * np.max(V3[:100])
    r = CliRunner().invoke(main, ["check", str(FIG5), "--v3"])
    assert r.exit_code == 2 and "--out" in r.output


def test_the_report_gives_the_unit_of_the_load_input():
    # "load -1" (a load-valve voltage) and "load 15000" (a force) were printed alike, without a unit
    import tomllib

    data = tomllib.loads(FIG9.read_text())
    r = check(parse_scenario(data))
    assert "sampled loop at v_ref = 0.02 m/s, load u_L = -1 V:" in "\n".join(r.lines())
    assert r.to_dict()["load_input_unit"] == "V"
    data["load"] = {"kind": "force", "force": 15000.0}
    r = check(parse_scenario(data))
    assert "sampled loop at v_ref = 0.02 m/s, load force 15000 N:" in "\n".join(r.lines())
    assert r.to_dict()["load_input_unit"] == "N"


def _margins_one_lambda_at_a_time(K2, K3, a, b, d):
    """The scan of _margins as first written, one λ at a time: the oracle of the vectorised one."""
    import math

    best = None
    for lam in np.linspace(0.0, 0.999, 1000):
        num = lam * a + (1.0 - lam) * b
        c = np.zeros(3)
        k2, k3 = K2, K3
        for l in range(3):
            if num[l] == 0.0:
                continue
            if d[l] == 0.0:
                c[l] = np.inf
                continue
            c[l] = math.sqrt(num[l] / ((1.0 - lam) * d[l]))
            k2 -= a[l] / c[l]
            k3 -= c[l] * d[l] + b[l] / c[l]
        if best is None or min(k2, k3) > min(best[0], best[1]):
            best = (k2, k3, c)
    return best


def test_margins_are_bit_identical_to_the_scan_one_lambda_at_a_time():
    from arfic.analysis.check import _margins

    rng = np.random.default_rng(3)
    cases = [(46.0, 6.5, np.array([1e-3, 2.0, 0.0]), np.array([0.5, 0.0, 3e-4]), np.array([2e-2, 0.0, 0.0]))]
    for _ in range(200):
        a, b, d = (rng.lognormal(0.0, 3.0, 3) * (rng.random(3) < 0.8) for _ in range(3))
        cases.append((float(rng.normal(20, 30)), float(rng.normal(5, 10)), a, b, d))
    for K2, K3, a, b, d in cases:
        got, want = _margins(K2, K3, a, b, d), _margins_one_lambda_at_a_time(K2, K3, a, b, d)
        assert got[0] == want[0] and got[1] == want[1], (K2, K3, a, b, d)
        assert np.array_equal(got[2], want[2])


@pytest.mark.parametrize("profile,law", [("ideal", "paper"), ("realistic", "robust")])
def test_the_compiled_period_map_is_the_python_one_bit_for_bit(fig5, profile, law):
    """step_many (one compiled call for a batch, what jacobian and steady_point use) against step."""
    args = dict(fig5.controller_args)
    args["params"] = dataclasses.replace(args["params"], law=law)
    sc = dataclasses.replace(fig5, sensors=dataclasses.replace(fig5.sensors, profile=profile), controller_args=args)
    for pm in (PeriodMap(sc, 0.03, -2.0), PeriodMap(load_scenario(FIG9).resolve(), 0.02, -1.0)):
        assert pm._maps() is not None  # the affine maps were read and reproduce _unpack and _pack
        Z = pm.guess() * (1.0 + 1e-3 * np.random.default_rng(3).standard_normal((12, pm.n)))
        phi, u = pm.step_many(Z)
        rows = [pm.step(z) for z in Z]
        assert phi.tobytes() == np.array([r[0] for r in rows]).tobytes()
        assert u.tobytes() == np.array([r[1] for r in rows]).tobytes()


def test_a_steady_point_at_vacuum_is_a_failed_point_not_a_traceback():
    # ideal sensors, the paper's law, k2s1 and k3s1 at 0.3x on the 30 %-off plant: at u_L = -1 V and
    # x_p = 0.364 m Newton's steady point has a chamber at vacuum, where a perturbed period divides by zero
    # (a ZeroDivisionError out of `arfic check` before)
    import tomllib

    from arfic.analysis.closed_loop import discrete_stability
    from arfic.core.errors import ConfigError

    data = tomllib.loads((ROOT / "scenarios" / "paper" / "examples" / "arfic_realistic_perturbed.toml").read_text())
    data["sensors"] = {"profile": "ideal"}
    data["controller"]["params"] = {"law": "paper", "k2s1": 0.3 * 1.86e7, "k3s1": 0.3 * 5e-7}
    sc = parse_scenario(data).resolve()
    pm = PeriodMap(sc, 0.02, -1.0, x_p=0.364)
    z = steady_point(pm)
    with pytest.raises(ZeroDivisionError):
        jacobian(pm, z)
    with pytest.raises(ConfigError, match="chamber at vacuum"):
        discrete_stability(pm)
