"""Sweeps: grid expansion, --vary errors, CLI end to end, determinism across worker counts."""

from __future__ import annotations

import csv
import tomllib
from pathlib import Path

import pytest
import tomli_w
from click.testing import CliRunner

from arfic.cli import main
from arfic.errors import ConfigError
from arfic.simulation.sweep import expand_grid, parse_vary, run_sweep

ROOT = Path(__file__).resolve().parents[2]
FIG09 = ROOT / "scenarios" / "paper" / "fig09_arfic.toml"


def tiny_base() -> dict:
    """Fig 9 shortened to a fraction of a second (a smoke test, not the paper's numbers)."""
    data = tomllib.loads(FIG09.read_text(encoding="utf-8"))
    data["duration"] = 0.3
    data["calibration"]["duration"] = 0.3
    data["calibration"]["window"] = 0.1
    data["metrics"]["settle_time"] = 0.1
    return data


def test_parse_vary_types_and_order():
    g = parse_vary(("plant_scale.m=0.7,1.0,1.3", "load.u_L=-1,-2", "controller.kind=arc,'arfic'"))
    assert list(g) == ["plant_scale.m", "load.u_L", "controller.kind"]
    assert g["plant_scale.m"] == [0.7, 1.0, 1.3]
    assert g["load.u_L"] == [-1, -2] and all(isinstance(v, int) for v in g["load.u_L"])
    assert g["controller.kind"] == ["arc", "arfic"]
    assert parse_vary(()) == {}


@pytest.mark.parametrize("bad, key", [
    ("plant_scale.m", "--vary"),
    ("=1,2", "--vary (empty key)"),
    ("plant_scale..m=1", "--vary plant_scale..m"),
    ("plant_scale.m=", "--vary plant_scale.m"),
    ("plant_scale.m=1,,2", "--vary plant_scale.m"),
    ("plant_scale.m=1,nan", "--vary plant_scale.m"),
])
def test_parse_vary_errors_name_the_key(bad, key):
    with pytest.raises(ConfigError) as e:
        parse_vary((bad,))
    assert e.value.field == key


def test_parse_vary_repeated_key():
    with pytest.raises(ConfigError, match="plant_scale.m"):
        parse_vary(("plant_scale.m=1", "plant_scale.m=2"))


def test_expand_grid_sets_dotted_keys_in_copies():
    base = tiny_base()
    pts = expand_grid(base, {"plant_scale.m": [0.7, 1.3], "load.u_L": [-1.0, -2.0, -1.6]})
    assert len(pts) == 6
    assert [v for v, _ in pts][:3] == [{"plant_scale.m": 0.7, "load.u_L": u} for u in (-1.0, -2.0, -1.6)]
    varied, data = pts[4]
    assert data["plant_scale"] == {"m": 1.3}          # table created
    assert data["load"]["u_L"] == -2.0 and data["load"]["kind"] == "cylinder"
    assert "plant_scale" not in base                   # base untouched
    assert isinstance(base["load"]["u_L"], dict)


def test_expand_grid_validates_every_point_first():
    with pytest.raises(ConfigError) as e:
        expand_grid(tiny_base(), {"plant_scale.m": [1.0, -1.0]})
    assert e.value.field == "plant_scale.m" and "sweep point" in str(e.value)
    with pytest.raises(ConfigError) as e:
        expand_grid(tiny_base(), {"plant_scale.bogus": [1.0]})
    assert "plant_scale.bogus" in e.value.field
    with pytest.raises(ConfigError) as e:
        expand_grid(tiny_base(), {"duration.x": [1.0]})     # duration is not a table
    assert e.value.field == "duration.x"


def test_cli_bad_vary_fails_before_running(tmp_path):
    sc = tmp_path / "tiny.toml"
    sc.write_text(tomli_w.dumps(tiny_base()), encoding="utf-8")
    r = CliRunner().invoke(main, ["sweep", str(sc), "--vary", "plant_scale.m=1,-2", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert "plant_scale.m" in r.output
    assert not (tmp_path / "o" / "sweep.csv").exists()


def test_cli_tiny_sweep_writes_csv(tmp_path):
    sc = tmp_path / "tiny.toml"
    sc.write_text(tomli_w.dumps(tiny_base()), encoding="utf-8")
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["sweep", str(sc), "--vary", "plant_scale.m=0.8,1.2", "--jobs", "1",
                                  "--out", str(out)])
    assert r.exit_code == 0, r.output
    with open(out / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [row["run"] for row in rows] == ["0", "1"]
    assert [float(row["plant_scale.m"]) for row in rows] == [0.8, 1.2]
    assert all(row["event"] == "completed" for row in rows)
    assert all(float(row["rms_velocity_error"]) >= 0 for row in rows)
    assert rows[0]["rms_velocity_error"] != rows[1]["rms_velocity_error"]


def test_early_end_is_a_row_not_a_crash():
    base = tiny_base()
    base["duration"] = 10.0
    base["controller"] = {"kind": "open_loop", "schedule": 10.0}   # full valve: runs into the rod-end stop
    base["load"] = {"kind": "none"}
    base["metrics"] = {"settle_time": 0.0, "force_reference": "none"}
    base.pop("calibration")
    rows = run_sweep(expand_grid(base, {"plant_scale.m": [1.0, 1.2]}), jobs=1, progress=False)
    assert len(rows) == 2 and all(r["event"] == "stroke_end" for r in rows)
    assert all("stop" in r["error"] for r in rows)


def test_jobs_1_and_2_identical():
    pts = expand_grid(tiny_base(), {"plant_scale.m": [0.8, 1.2], "load.u_L": [-1.0, -2.0]})
    a = run_sweep(pts, jobs=1, progress=False)
    b = run_sweep(pts, jobs=2, progress=False)
    assert a == b
    assert [r["plant_scale.m"] for r in a] == [0.8, 0.8, 1.2, 1.2]
