"""Sweeps: keys and operators, distributions, seeds, yields, result folders, resume, workers."""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
import tomllib
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from click.testing import CliRunner

from arfic.cli import main
from arfic.core.errors import ConfigError
from arfic.io import read_manifest, read_table
from arfic.sweep import (
    LocalEngine,
    ResumeMismatch,
    WarmUpError,
    expand,
    parse_require,
    parse_sample,
    parse_vary,
    run_plan,
    run_point,
    wilson,
    yields,
)
from arfic.sweep import engine as engine_mod
from arfic.sweep.spec import Requirement, draw, point_seed

ROOT = Path(__file__).resolve().parents[2]
FIG09 = ROOT / "scenarios" / "paper" / "fig09_arfic.toml"


def tiny_base(duration: float = 0.3) -> dict:
    """Fig 9 shortened to a fraction of a second (a smoke test, not the paper's numbers); its own
    8 s calibration (a shorter one is not steady, and refused)."""
    data = tomllib.loads(FIG09.read_text(encoding="utf-8"))
    data["duration"] = duration
    data["metrics"]["settle_time"] = 0.1
    return data


def same_rows(a, b) -> bool:
    """Equal rows, NaN equal to NaN (rows read back from Parquet hold new NaN objects)."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


@pytest.fixture
def tiny_file(tmp_path):
    sc = tmp_path / "tiny.toml"
    sc.write_text(tomli_w.dumps(tiny_base()), encoding="utf-8")
    return sc


# ------------------------------------------------------------------ parsing
def test_parse_vary_types_operators_and_order():
    g = parse_vary(
        ("plant_scale.m=0.7,1.0,1.3", "load.u_L*=0.9,1.1", "controller.kind=arc,'arfic'", "load.u_L.values[1]:=-0.5")
    )
    assert [v.key for v in g] == ["plant_scale.m", "load.u_L", "controller.kind", "load.u_L.values[1]"]
    assert [v.op for v in g] == ["=", "*=", "=", ":="]
    assert g[0].values == (0.7, 1.0, 1.3) and g[2].values == ("arc", "arfic")
    assert g[1].column == "load.u_L*"
    assert parse_vary(()) == []


@pytest.mark.parametrize(
    "bad, key",
    [
        ("plant_scale.m", "--vary"),
        ("=1,2", "--vary (empty key)"),
        ("plant_scale..m=1", "--vary plant_scale..m"),
        ("plant_scale.m=", "--vary plant_scale.m"),
        ("plant_scale.m=1,,2", "--vary plant_scale.m"),
        ("plant_scale.m=1,nan", "--vary plant_scale.m"),
        ("load.u_L*=big", "--vary load.u_L"),
        # beyond 64 bits, as a TOML file refuses: 2**64 as a seed ran every point, then could not be stored
        ("seed=18446744073709551616", "--vary seed"),
        ("plant.m=1" + "0" * 400, "--vary plant.m"),  # (an OverflowError converting it to float)
    ],
)
def test_parse_vary_errors_name_the_key(bad, key):
    with pytest.raises(ConfigError) as e:
        parse_vary((bad,))
    assert e.value.field == key


@pytest.mark.parametrize(
    "bad, msg",
    [
        ("plant_scale.m=gauss(1,2)", r"uniform\(a, b\)"),
        ("plant_scale.m=normal(1)", "2 finite numbers"),
        ("plant_scale.m=normal(1,0)", "sigma > 0"),
        ("plant_scale.m=uniform(2,1)", "b > a"),
        ("plant_scale.m=truncnormal(1,0.1,1.2,1.1)", "b > a"),
        ("plant_scale.m=lognormal(0,x)", "numbers"),
    ],
)
def test_parse_sample_errors(bad, msg):
    with pytest.raises(ConfigError, match=msg) as e:
        parse_sample((bad,))
    assert e.value.field == "--sample plant_scale.m"


def test_parse_require():
    r = parse_require(["rms_velocity_error<1e-4", "u_rms >= 0.5"], ["rms_velocity_error", "u_rms"])
    assert r == [Requirement("rms_velocity_error", "<", 1e-4), Requirement("u_rms", ">=", 0.5)]
    with pytest.raises(ConfigError, match="one of"):
        parse_require(["rms<1"], ["rms_velocity_error"])
    with pytest.raises(ConfigError, match="METRIC<NUMBER"):
        parse_require(["rms_velocity_error"], ["rms_velocity_error"])
    assert not r[0].passes({"event": "stroke_end", "rms_velocity_error": 1e-6})  # a failed run fails
    assert not r[0].passes({"event": "completed", "rms_velocity_error": math.nan})
    assert r[0].passes({"event": "completed", "rms_velocity_error": 1e-6})
    assert r[0].passes({"event": "completed", "fault": False, "rms_velocity_error": 1e-6})
    assert not r[0].passes({"event": "completed", "fault": True, "rms_velocity_error": 1e-6})  # held at u_safe


# ------------------------------------------------------------------ distributions and seeds
def _draws(spec: str, n: int = 4000) -> np.ndarray:
    s = parse_sample([f"plant_scale.m={spec}"])
    return draw(s, 7, range(n))[:, 0]


def test_distributions_follow_their_definitions():
    from scipy import stats

    u = _draws("uniform(0.7,1.3)")
    assert u.min() >= 0.7 and u.max() <= 1.3 and stats.kstest((u - 0.7) / 0.6, "uniform").pvalue > 1e-3
    z = _draws("normal(1.0,0.1)")
    assert stats.kstest((z - 1.0) / 0.1, "norm").pvalue > 1e-3
    ln = _draws("lognormal(0.1,0.2)")  # log of it is normal(mu, sigma), as numpy's lognormal
    assert stats.kstest((np.log(ln) - 0.1) / 0.2, "norm").pvalue > 1e-3
    t = _draws("truncnormal(1.0,0.2,0.9,1.3)")
    assert t.min() >= 0.9 and t.max() <= 1.3
    ref = np.random.default_rng(0).normal(1.0, 0.2, 40000)  # rejection sampling, independently
    ref = ref[(ref >= 0.9) & (ref <= 1.3)]
    assert stats.ks_2samp(t, ref).pvalue > 1e-3


def test_quantiles_are_scipy_stats_ppf():
    u = np.linspace(1e-9, 1 - 1e-9, 101)
    for spec in ("uniform(0.7,1.3)", "normal(1.0,0.1)", "lognormal(0.1,0.2)", "truncnormal(1.0,0.2,0.9,1.3)"):
        s = parse_sample([f"plant_scale.m={spec}"])[0]
        assert np.allclose(s.ppf(u), s.frozen().ppf(u), rtol=1e-14, atol=0), spec


def test_seeds_are_spawned_children_and_samples_independent_of_other_keys():
    assert point_seed(5, 3) == int(np.random.SeedSequence(5, spawn_key=(3,)).generate_state(1, np.uint32)[0])
    one = parse_sample(["plant_scale.m=uniform(0,1)"])
    two = parse_sample(["plant_scale.m=uniform(0,1)", "plant_scale.A1=normal(1,0.01)"])
    assert draw(one, 1, range(5))[:, 0].tolist() == draw(two, 1, range(5))[:, 0].tolist()
    assert draw(two, 1, [3])[0].tolist() == draw(two, 1, range(5))[3].tolist()  # a point alone
    plan = expand(
        tiny_base(), parse_vary(["plant_scale.m=0.9,1.1"]), parse_sample(["load.u_L*=uniform(0.9,1.1)"]), n=3, seed=11
    )
    assert len(plan) == 6 and [p["seed"] for p in plan.inputs] == [point_seed(11, i) for i in range(6)]
    assert [s["seed"] for s in plan.scenarios] == [point_seed(11, i) for i in range(6)]
    assert [p["plant_scale.m"] for p in plan.inputs] == [0.9] * 3 + [1.1] * 3
    default_root = expand(tiny_base(), n=2)  # --seed defaults to the scenario's
    assert default_root.seed == 0 and default_root.inputs[1]["seed"] == point_seed(0, 1)


def test_compiled_seeds_and_draws_are_numpys_bit_for_bit():
    from arfic.sweep.seeds import seeds_and_uniforms
    from arfic.sweep.spec import uniforms

    points = np.array([0, 1, 2, 7, 99, 4096, 99_999, 2**31 + 3])
    for root in (0, 1, 11, 2**32 + 5, 2**64 - 1, 2**130 + 7):  # 1 to 5 entropy words
        seeds, u = seeds_and_uniforms(root, points, 3)
        assert seeds.tolist() == [point_seed(root, int(i)) for i in points], root
        want = [[uniforms(root, int(i), k) for k in range(3)] for i in points]
        assert u.tobytes() == np.array(want).tobytes(), root


_EXPAND_COMPILES = """
from numba.core import event
n = [0]
class Count(event.Listener):
    def on_start(self, ev): pass
    def on_end(self, ev): n[0] += 1
event.register("numba:compile", Count())
from arfic.sweep import expand, parse_sample
expand({"duration": 2.0}, [], parse_sample(["plant_scale.m=uniform(0.9,1.1)"]), n=3, seed=1)
print(n[0])
"""


def test_expanding_in_a_warm_process_compiles_nothing(tmp_path):
    # the seeds' kernel is a cached entry point: a second process loads it (it compiled for 1.8 s of CPU per sweep)
    import subprocess
    import sys

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    runs = [
        subprocess.run([sys.executable, "-c", _EXPAND_COMPILES], capture_output=True, text=True, env=env, timeout=300)
        for _ in range(2)
    ]
    assert [r.returncode for r in runs] == [0, 0], runs[0].stderr[-2000:]
    assert int(runs[0].stdout) > 0 and int(runs[1].stdout) == 0


def test_points_share_the_tables_they_do_not_vary_and_bad_ones_are_refused_every_time():
    from arfic.simulation.scenario import parse_scenario

    a = parse_scenario({**tiny_base(), "plant_scale": {"m": 1.1}, "plant": {"P_s": 2.0e7}})
    b = parse_scenario({**tiny_base(), "plant_scale": {"m": 1.2}, "plant": {"P_s": 2.0e7}})
    c = parse_scenario({**tiny_base(), "plant": {"P_s": 2.1e7}})
    assert a.plant is b.plant and a.sensors is b.sensors and a.controller_args["model"] is b.controller_args["model"]
    assert a.true_plant.m != b.true_plant.m and c.plant.P_s == 2.1e7 and c.plant is not a.plant
    assert parse_scenario({**tiny_base(), "plant": {"P_s": 2}}).plant.P_s == 2.0  # an int: its own table
    for _ in range(2):  # a bad table or controller argument is refused every time, not remembered
        with pytest.raises(ConfigError, match="plant.P_s"):
            parse_scenario({**tiny_base(), "plant": {"P_s": -1.0}})
        with pytest.raises(ConfigError, match="controller.u_max"):
            parse_scenario({**tiny_base(), "controller": {"kind": "arc", "u_max": -1.0}})


def test_a_large_sweep_checks_every_value_and_the_extreme_draws(monkeypatch):
    from arfic.sweep import spec

    monkeypatch.setattr(spec, "FULL_CHECK", 4)
    with pytest.raises(ConfigError) as e:  # 6 grid points > 4: each value once, the last one bad
        expand(tiny_base(), parse_vary(["plant_scale.m=1.0,1.1,1.2,0.9,0.8,-1.0"]))
    assert e.value.field == "plant_scale.m" and "sweep point 5" in str(e.value)
    with pytest.raises(ConfigError, match="sweep point 34:"):  # the one draw of 50 below zero, the smallest
        expand(tiny_base(), [], parse_sample(["plant_scale.m=normal(1,0.7)"]), n=50, seed=3)
    checked = []
    monkeypatch.setattr(spec._Points, "checked", lambda self, n: checked.append(n) or [0])
    plan = expand(
        tiny_base(), parse_vary(["plant_scale.A1=0.9,1.1"]), parse_sample(["plant_scale.m=uniform(0.9,1.1)"]), n=3
    )
    assert checked == [6] and len(plan) == 6 and plan.scenarios[-1] == plan.scenarios[5]
    assert plan.scenarios[4]["plant_scale"] == {"A1": 1.1, "m": plan.inputs[4]["plant_scale.m"]}


# ------------------------------------------------------------------ no silent meaning changes
def test_a_schedule_is_not_silently_replaced():
    with pytest.raises(ConfigError, match=r"holds \{times = \[0.0, 6.0, 13.0\].*load.u_L\*=") as e:
        expand(tiny_base(), parse_vary(["load.u_L=-1,-2"]))
    assert e.value.field == "--vary load.u_L"
    plan = expand(tiny_base(), parse_vary(["load.u_L:=-1.5"]))
    assert plan.scenarios[0]["load"]["u_L"] == -1.5
    assert plan.notices == [
        "--vary load.u_L:= replaces {times = [0.0, 6.0, 13.0], values = [-1.0, -0.7, -1.0]} with a constant"
    ]
    scaled = expand(tiny_base(), parse_vary(["load.u_L*=2"])).scenarios[0]["load"]["u_L"]
    assert scaled == {"times": [0.0, 6.0, 13.0], "values": [-2.0, -1.4, -2.0]}
    one = expand(tiny_base(), parse_vary(["load.u_L.values[1]=-0.5"])).scenarios[0]["load"]["u_L"]
    assert one["values"] == [-1.0, -0.5, -1.0]
    from arfic.plant.params import PlantParams

    default = expand(tiny_base(), parse_vary(["plant_scale.m*=1.2", "plant.m*=0.5"])).scenarios[0]
    assert default["plant_scale"] == {"m": 1.2} and default["plant"]["m"] == 0.5 * PlantParams().m  # defaults
    with pytest.raises(ConfigError, match="existing list entry"):
        expand(tiny_base(), parse_vary(["load.u_L.values[7]=1"]))
    # an entry of a list the scenario leaves at its default: the default list, that entry changed
    gamma = expand(tiny_base(), parse_vary(["controller.params.gamma[0]*=2"])).scenarios[0]["controller"]["params"]
    assert gamma["gamma"] == [2e-18, 5e-12, 1e4]


def test_load_commands_beyond_the_valve_range_are_refused_by_the_sweep():
    # tiny_base's u_L: -1, -0.7, -1 V; the load valve takes [-10, 0] V
    at_bounds = expand(tiny_base(), parse_vary(["load.u_L*=10,0", "load.u_L.values[1]=-10,0"]))
    assert len(at_bounds) == 4
    with pytest.raises(
        ConfigError,
        match=r"load.u_L.values\[0\] = -10.5 V: must be within \[-10, 0\] V .*"
        r"\(sweep point 0: load.u_L\*=10.5",
    ):
        expand(tiny_base(), parse_vary(["load.u_L*=10.5"]))
    with pytest.raises(ConfigError, match=r"load.u_L.values\[\d\] = -1\d.\d+ V: must be within"):
        expand(tiny_base(), (), parse_sample(["load.u_L*=uniform(9,11)"]), n=8, seed=1)
    assert len(expand(tiny_base(), (), parse_sample(["load.u_L*=uniform(9,10)"]), n=8, seed=1)) == 8


def test_every_point_is_validated_before_any_work():
    with pytest.raises(ConfigError) as e:
        expand(tiny_base(), parse_vary(["plant_scale.m=1.0,-1.0"]))
    assert e.value.field == "plant_scale.m" and "sweep point 1" in str(e.value)
    with pytest.raises(ConfigError, match="sweep point"):  # a normal tail below zero
        expand(tiny_base(), [], parse_sample(["plant_scale.m=normal(0,1)"]), n=20)
    with pytest.raises(ConfigError) as e:
        expand(tiny_base(), parse_vary(["duration.x=1"]))
    assert e.value.field == "--vary duration.x"


# ------------------------------------------------------------------ yield
def test_wilson_interval_known_values():
    # Wilson (1927) score interval, z = 1.959964: 8 of 10 -> [0.4902, 0.9433]; 0 of 20 -> [0, 0.1611]
    assert wilson(8, 10) == pytest.approx((0.49016, 0.94332), abs=1e-5)
    assert wilson(0, 20) == pytest.approx((0.0, 0.16113), abs=1e-5)
    from scipy.stats import binomtest

    for k, n in [(0, 1), (1, 1), (3, 7), (50, 200), (199, 200), (1000, 1000)]:
        ci = binomtest(k, n).proportion_ci(method="wilson")
        assert wilson(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)
    rows = [{"event": "completed", "a": v} for v in (1, 2, 3, 4)] + [{"event": "stroke_end", "a": 0}]
    y = yields(rows, [Requirement("a", "<", 3.5), Requirement("a", ">", 1.5)])
    assert [(r["requirement"], r["passed"], r["n"]) for r in y] == [("a<3.5", 3, 5), ("a>1.5", 3, 5), ("all", 2, 5)]


# ------------------------------------------------------------------ result folders
def test_cli_sweep_writes_results_summary_manifest(tiny_file, tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(
        main,
        [
            "sweep",
            str(tiny_file),
            "--vary",
            "plant_scale.m=0.8,1.2",
            "--sample",
            "load.u_L*=uniform(0.9,1.1)",
            "--n",
            "2",
            "--seed",
            "3",
            "--jobs",
            "1",
            "--require",
            "rms_velocity_error<1",
            "--require",
            "u_rms<0",
            "--min-yield",
            "0",
            "--out",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.output
    assert "yield u_rms<0: 0/4 = 0 (95 % Wilson [0, 0.4899])" in r.output
    t = read_table(out / "results.parquet")
    assert list(t["point"]) == [0, 1, 2, 3] and list(t["plant_scale.m"]) == [0.8, 0.8, 1.2, 1.2]
    assert list(t["seed"]) == [point_seed(3, i) for i in range(4)]
    assert all(e == "completed" for e in t["event"]) and t.units["rms_velocity_error"] == "m/s"
    assert len(set(t["rms_velocity_error"])) == 4
    assert t.provenance["sweep"]["n"] == 2
    m = read_manifest(out)
    assert m["status"] == "complete" and m["command"] == "sweep"
    names = {f["path"] for f in m["files"]}
    assert {"results.parquet", "summary.html", "summary.json"} <= names and not (out / "results").exists()
    assert "<img" in (out / "summary.html").read_text()
    # a requirement below --min-yield exits 1; bad input exits 2 with one line, before any work
    r = CliRunner().invoke(
        main,
        [
            "sweep",
            str(tiny_file),
            "--vary",
            "plant_scale.m=0.8,1.2",
            "--sample",
            "load.u_L*=uniform(0.9,1.1)",
            "--n",
            "2",
            "--seed",
            "3",
            "--jobs",
            "1",
            "--require",
            "u_rms<0",
            "--out",
            str(out),
        ],
    )
    assert r.exit_code == 1 and "< --min-yield 1" in r.output
    r = CliRunner().invoke(main, ["sweep", str(tiny_file), "--vary", "load.u_L=-1,-2", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and r.output.count("arfic: error:") == 1 and not (tmp_path / "x").exists()


def test_early_end_is_a_row_not_a_crash(tmp_path):
    base = tiny_base()
    base["duration"] = 10.0
    base["controller"] = {"kind": "open_loop", "schedule": 10.0}  # full valve: runs into the rod-end stop
    base["load"] = {"kind": "none"}
    base["metrics"] = {"settle_time": 0.0, "force_reference": "none"}
    base.pop("calibration")
    res = run_plan(expand(base, parse_vary(["plant_scale.m=1.0,1.2"])), tmp_path / "o", jobs=1, progress=False)
    assert [r["event"] for r in res.rows] == ["stroke_end"] * 2 and all("stop" in r["error"] for r in res.rows)


def test_the_first_end_stop_contact_is_a_column_in_seconds(tmp_path):
    # contact stops ([D25]): the run goes on on the stop; when it met it was only in the manifest of `arfic run`
    base = {
        "duration": 1.0,
        "plant": {"stroke": 0.2, "x_start": 0.15},
        "load": {"kind": "force", "force": 0.0},
        "controller": {"kind": "open_loop", "schedule": 5.0},
        "end_stops": {"kind": "contact"},
        "metrics": {"settle_time": 0.0},
    }
    res = run_plan(expand(base, parse_vary(["controller.schedule=5.0,0.1"])), tmp_path / "o", jobs=1, progress=False)
    assert [r["event"] for r in res.rows] == ["completed"] * 2
    t = read_table(tmp_path / "o" / "results.parquet")
    hit, miss = t["contact_time"]
    assert 0.2 < hit < 0.6 and hit == pytest.approx(round(hit, 3), abs=1e-12) and math.isnan(miss)  # a period
    assert t.units["contact_time"] == "s"
    assert run_point(tiny_base())["contact_time"] is None  # event stops (the default): never a contact


def test_a_point_that_cannot_run_is_a_row_even_as_the_first_of_its_kind(tmp_path):
    # point 0 starts 10 µm from the rod end: its calibration ends at the stop in its first periods, so
    # its warm-up fails too; the next point of the same structure warms the loops up and point 0 becomes
    # a row (plant_scale.m = 0.001 did so until RK4's step was checked: now the sweep is refused up front)
    plan = expand(tiny_base(), parse_vary(["plant.x_start=0.99999,0.1"]))
    res = run_plan(plan, tmp_path / "o", jobs=1, progress=False)
    assert [r["event"] for r in res.rows] == ["config_error", "completed"]
    assert "calibration" in res.rows[0]["error"] and math.isnan(res.rows[0]["rms_velocity_error"])
    # no point can run: one line and exit 1, not a traceback
    r = CliRunner().invoke(
        main, ["sweep", str(FIG09), "--vary", "plant.x_start=0.99999", "--jobs", "1", "--out", str(tmp_path / "x")]
    )
    assert r.exit_code == 1 and r.output.count("arfic: error:") == 1 and "calibration" in r.output, r.output
    assert "Traceback" not in r.output


def test_results_do_not_depend_on_workers_and_a_point_reruns_alone(tmp_path):
    plan = expand(
        tiny_base(), parse_vary(["plant_scale.m=0.8,1.2"]), parse_sample(["load.u_L*=uniform(0.9,1.1)"]), n=2, seed=1
    )
    a = run_plan(plan, tmp_path / "a", jobs=1, progress=False).rows
    b = run_plan(plan, tmp_path / "b", jobs=2, progress=False).rows
    assert same_rows(a, b)
    alone = run_point(plan.scenarios[3], plan.name)
    assert alone["rms_velocity_error"] == a[3]["rms_velocity_error"]


def test_interrupted_sweep_keeps_rows_and_resumes(tmp_path):
    plan = expand(tiny_base(), parse_vary(["plant_scale.m=0.8,0.9,1.0,1.1,1.2"]))
    full = run_plan(plan, tmp_path / "full", jobs=1, progress=False).rows
    out = tmp_path / "o"
    seen = []

    def stop(i, row):
        seen.append(i)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_plan(plan, out, jobs=2, progress=False, flush_s=0.0, on_row=stop)
    m = read_manifest(out)
    assert m["status"] == "incomplete" and "SIGINT" in m["error"]
    kept = read_table(next((out / "results").glob("part-*.parquet")))
    assert len(kept) >= 1 and not (out / "results.parquet").exists()
    res = run_plan(plan, out, jobs=2, progress=False)
    assert res.resumed >= 1 and res.ran == len(plan) - res.resumed
    assert same_rows(res.rows, full) and read_manifest(out)["status"] == "complete"
    assert read_manifest(out)["resume_check_point"] == min(seen)


def test_resume_refuses_rows_it_cannot_reproduce(tmp_path):
    from arfic.io import write_table

    plan = expand(tiny_base(), parse_vary(["plant_scale.m=0.8,1.2"]))
    out = tmp_path / "o"
    run_plan(plan, out, jobs=1, progress=False)
    t = read_table(out / "results.parquet")
    cols = dict(t.columns)
    cols["rms_velocity_error"] = cols["rms_velocity_error"] * 1.001
    write_table(out / "results.parquet", cols, t.units, t.provenance)
    with pytest.raises(ResumeMismatch, match="rerun of point 0 gives rms_velocity_error"):
        run_plan(plan, out, jobs=1, progress=False)


# ------------------------------------------------------------------ workers
def _killing_run_point(marker: str, victim: int):
    real = engine_mod.run_point

    def run(data, name="scenario", timeseries=None):
        if data.get("plant_scale", {}).get("m") == victim and not os.path.exists(marker):
            Path(marker).write_text("killed once")
            os.kill(os.getpid(), signal.SIGKILL)
        return real(data, name, timeseries)

    return run


@pytest.mark.skipif(engine_mod.default_start_method() != "fork", reason="patches the forked workers")
def test_a_dead_workers_point_is_retried_once_and_reported(tmp_path, monkeypatch):
    plan = expand(tiny_base(), parse_vary(["plant_scale.m=0.8,0.9,1.1,1.2"]))
    monkeypatch.setattr(engine_mod, "run_point", _killing_run_point(str(tmp_path / "marker"), 0.9))
    res = run_plan(plan, tmp_path / "o", jobs=2, progress=False)
    assert [r["event"] for r in res.rows] == ["completed"] * 4
    assert [r["attempts"] for r in res.rows] == [1, 2, 1, 1]  # the sibling stopped by the pool is not blamed
    assert res.rows[1]["worker_error"] == "worker died on attempt 1 (killed by SIGKILL); retried"
    assert read_manifest(tmp_path / "o")["worker_restarts"] == 1
    # dying every time: reported in its row, never a traceback

    def always(data, name="scenario", timeseries=None):
        if data.get("plant_scale", {}).get("m") == 0.9:
            os.kill(os.getpid(), signal.SIGKILL)
        return run_point(data, name, timeseries)  # the real one (imported above)

    monkeypatch.setattr(engine_mod, "run_point", always)
    res = run_plan(plan, tmp_path / "p", jobs=2, progress=False)
    assert res.rows[1]["event"] == "worker_died" and "died twice (killed by SIGKILL)" in res.rows[1]["error"]
    assert [r["attempts"] for r in res.rows] == [1, 2, 1, 1]
    assert [r["event"] for i, r in enumerate(res.rows) if i != 1] == ["completed"] * 3


@pytest.mark.skipif(engine_mod.default_start_method() != "fork", reason="patches the forked workers")
def test_the_killed_worker_is_blamed_while_the_broken_pool_reaps_it(tmp_path, monkeypatch):
    # the broken pool's manager thread reaps the workers while map reads their exit codes: widen that race
    # (the manager takes 1 s to store the killed worker's status once it has reaped it, map looks 0.5 s
    # after the break: before the fix, map's own waitpid failed then and the killed worker went unseen)
    real_status, real_dead = os.waitstatus_to_exitcode, LocalEngine._dead_points

    def slow_status(status):
        killed = os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL
        if killed and threading.current_thread() is not threading.main_thread():
            time.sleep(1.0)
        return real_status(status)

    def late_dead_points(self, inflight):
        time.sleep(0.5)
        return real_dead(self, inflight)

    monkeypatch.setattr(os, "waitstatus_to_exitcode", slow_status)
    monkeypatch.setattr(LocalEngine, "_dead_points", late_dead_points)
    monkeypatch.setattr(engine_mod, "run_point", _killing_run_point(str(tmp_path / "marker"), 0.9))
    plan = expand(tiny_base(), parse_vary(["plant_scale.m=0.8,0.9,1.1,1.2"]))
    res = run_plan(plan, tmp_path / "o", jobs=2, progress=False)
    assert [r["attempts"] for r in res.rows] == [1, 2, 1, 1]
    assert res.rows[1]["worker_error"] == "worker died on attempt 1 (killed by SIGKILL); retried"


@pytest.mark.skipif(engine_mod.default_start_method() != "fork", reason="patches the forked workers")
def test_a_worker_dying_while_points_are_submitted(tmp_path, monkeypatch):
    # the first point kills its worker; the third is submitted to the first pool only once it is broken
    real_submit, pools, raised = LocalEngine.submit, [], []

    def late_submit(self, data, index=-1, timeseries=None):
        pools.append(self._ex)
        if index == 2 and self._ex is pools[0]:  # (submitting the second point may find it broken already)
            deadline = time.monotonic() + 10.0
            while not self._ex._broken and time.monotonic() < deadline:
                time.sleep(0.01)
        try:
            return real_submit(self, data, index, timeseries)
        except BrokenProcessPool:
            raised.append(index)
            raise

    monkeypatch.setattr(LocalEngine, "submit", late_submit)
    monkeypatch.setattr(engine_mod, "run_point", _killing_run_point(str(tmp_path / "marker"), 0.8))
    plan = expand(tiny_base(), parse_vary(["plant_scale.m=0.8,0.9,1.1,1.2"]))
    res = run_plan(plan, tmp_path / "o", jobs=2, progress=False)
    assert [r["event"] for r in res.rows] == ["completed"] * 4
    assert raised and [r["attempts"] for r in res.rows] == [2, 1, 1, 1]
    assert res.rows[0]["worker_error"] == "worker died on attempt 1 (killed by SIGKILL); retried"
    assert read_manifest(tmp_path / "o")["worker_restarts"] == 1


@pytest.mark.skipif(engine_mod.default_start_method() != "fork", reason="patches the forked workers")
def test_points_in_tasks_of_several_keep_each_row_and_retry_only_the_dead_point(tmp_path, monkeypatch):
    # 24 points on 2 workers go in tasks of 2 (engine.dask_task_sizes); the second point of a task kills
    # its worker once: the first, finished before, is not run again; the rows are those of --jobs 1
    plan = expand(tiny_base(), [], parse_sample(["plant_scale.m=uniform(0.8,1.2)"]), n=24, seed=3)
    assert engine_mod.dask_task_sizes(24, 2)[:3] == [2, 2, 2]
    victim, ran = plan.inputs[5]["plant_scale.m"], tmp_path / "ran"
    real = engine_mod.run_point

    def run(data, name="scenario", timeseries=None):
        m = data["plant_scale"]["m"]
        with open(ran, "a") as f:
            f.write(f"{m!r}\n")
        if m == victim and not (tmp_path / "marker").exists():
            (tmp_path / "marker").write_text("killed once")
            os.kill(os.getpid(), signal.SIGKILL)
        return real(data, name, timeseries)

    monkeypatch.setattr(engine_mod, "run_point", run)
    res = run_plan(plan, tmp_path / "o", jobs=2, progress=False)
    assert [r["attempts"] for r in res.rows] == [2 if i == 5 else 1 for i in range(24)]
    assert res.rows[5]["worker_error"] == "worker died on attempt 1 (killed by SIGKILL); retried"
    runs = ran.read_text().split()
    assert runs.count(repr(plan.inputs[4]["plant_scale.m"])) == 1  # its task's first point: finished, kept
    assert runs.count(repr(victim)) == 2
    monkeypatch.setattr(engine_mod, "run_point", real)
    alone = run_plan(plan, tmp_path / "p", jobs=1, progress=False).rows
    how = ("attempts", "worker_error")
    assert same_rows(
        [{k: v for k, v in r.items() if k not in how} for r in res.rows],
        [{k: v for k, v in r.items() if k not in how} for r in alone],
    )


def test_a_failing_worker_warm_up_is_loud(monkeypatch):
    def broken(points, name="scenario"):
        raise WarmUpError("no luck")

    monkeypatch.setattr(engine_mod, "warm_up", broken)
    with pytest.raises(WarmUpError, match="no luck"):
        LocalEngine(jobs=2, warm=[tiny_base()], warm_here=False, start_method="fork")


def test_a_closed_engine_leaves_no_pool_thread_to_race_the_exit(monkeypatch):
    # concurrent.futures' exit hook wakes the pool's manager thread through a pipe that the thread
    # closes as it ends: still running after close(), it made 1 SIGTERM exit in 20-30 end with
    # "OSError: [Errno 9] Bad file descriptor" after the one-line message. Here its end is slowed
    # down by 0.3 s, so the test does not depend on who wins the race.
    from concurrent.futures import process

    real = process._ExecutorManagerThread.join_executor_internals

    def slow(self):
        time.sleep(0.3)
        real(self)

    monkeypatch.setattr(process._ExecutorManagerThread, "join_executor_internals", slow)
    eng = LocalEngine(jobs=2, warm=[tiny_base()], warm_here=False)
    thread = eng._ex._executor_manager_thread
    eng.close()
    assert not thread.is_alive()


def test_python_api_warm_engine(tmp_path):
    with LocalEngine(jobs=2, warm=[tiny_base()]) as eng:
        rows = [f.result() for f in [eng.submit(tiny_base(), i) for i in range(3)]]
    assert [r["event"] for r in rows] == ["completed"] * 3 and eng.warm_s > 0


def test_keep_timeseries(tmp_path):
    plan = expand(tiny_base(), parse_vary(["plant_scale.m=0.8,1.2"]))
    run_plan(plan, tmp_path / "o", jobs=2, progress=False, keep_timeseries=True)
    t = read_table(tmp_path / "o" / "timeseries" / "point-00001.parquet")
    assert len(t) == 300 and t.units["v"] == "m/s" and t.provenance["seed"] == point_seed(0, 1)
    assert json.loads(json.dumps(t.provenance))["scenario"]["plant_scale"] == {"m": 1.2}


def test_compiled_loops_release_the_gil():
    from arfic.simulation.simulate import _open_loop_inputs, _run_compiled

    assert _run_compiled.targetoptions.get("nogil") and _open_loop_inputs.targetoptions.get("nogil")


def test_no_more_workers_than_points(tmp_path):
    plan = expand(tiny_base(), parse_vary(["plant_scale.m=1.0,1.1"]))
    run_plan(plan, tmp_path / "o", jobs=8, progress=False)
    assert read_manifest(tmp_path / "o")["jobs"] == 2


def test_a_plan_beyond_max_points_is_refused_before_any_expansion():
    from arfic.sweep.spec import MAX_POINTS

    with pytest.raises(ConfigError, match=f"at most {MAX_POINTS}"):  # 10^8 points took 2.4 GB and a minute
        expand(tiny_base(), [], parse_sample(["plant_scale.m=uniform(0.8,1.2)"]), n=10**8)
    with pytest.raises(ConfigError, match="--vary x --n"):
        expand(tiny_base(), parse_vary(["plant_scale.m=0.9,1.1"]), n=MAX_POINTS // 2 + 1)


def test_a_requirement_on_a_metric_that_applies_to_no_run_says_so(tiny_file, tmp_path):
    # event_time has a value only when a run ended early: here every run completes, so it holds nowhere
    r = CliRunner().invoke(
        main,
        [
            "sweep",
            str(tiny_file),
            "--vary",
            "plant_scale.m=1.0",
            "--jobs",
            "1",
            "--require",
            "event_time<1",
            "--require",
            "u_rms<10",
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert r.exit_code == 1, r.output
    assert "yield event_time<1: 0/1" in r.output and "yield u_rms<10: 1/1" in r.output
    assert "arfic: note: event_time has no value in any completed run" in r.output
    assert "u_rms has no value" not in r.output


def test_points_that_differ_after_the_calibration_share_one_calibration_run():
    from arfic.simulation import scenario as scenario_mod

    scenario_mod._CALIBRATIONS.clear()  # forked workers inherit this process's memo (earlier tests' calibrations)
    plan = expand(tiny_base(), parse_vary(["controller.impedance.m_c=0.5,1.0,2.0,4.0", "plant_scale.m=1.0,1.1"]))
    scenario_mod._CALIBRATIONS.clear()  # forked workers inherit this process's: an earlier test may have run one
    with LocalEngine(jobs=2, warm=[plan.scenarios[0]]) as eng:
        rows = dict(eng.map((i, plan.scenarios[i], None) for i in range(len(plan))))
        stored = sorted(p.name for p in Path(eng.calibrations).glob("*.json"))
    assert len(stored) == 2  # two calibration inputs (the two masses) for the 8 points, each run once
    scenario_mod._CALIBRATIONS.clear()
    for i in (0, 5):  # the same rows as points run alone, without the shared folder
        assert same_rows(
            {k: v for k, v in rows[i].items() if k not in ("attempts", "worker_error")}, run_point(plan.scenarios[i])
        )
