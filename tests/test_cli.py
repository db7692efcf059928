"""The command line: results written whole, bad input exits 2 with one line."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from arfic.cli import main

ROOT = Path(__file__).resolve().parents[1]
FIG9 = ROOT / "scenarios" / "paper" / "fig09_arfic.toml"


def test_run_writes_a_complete_result_folder(tmp_path):
    from arfic.io import read_table, verify_manifest

    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["run", str(FIG9), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == [
        "manifest.json",
        "metrics.json",
        "scenario.toml",
        "timeseries.parquet",
    ]
    assert r.output.strip().splitlines()[-1] == (
        f"wrote metrics.json, scenario.toml, timeseries.parquet, manifest.json to {out.absolute()}"
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["event"] == "completed" and metrics["rms_velocity_error"] < 1e-3
    assert metrics["provenance"]["seed"] == 0 and metrics["provenance"]["arfic_version"]
    resolved = tomllib.loads((out / "scenario.toml").read_text())
    assert isinstance(resolved["controller"]["impedance"]["F_Ln"], float)
    assert resolved["controller"]["params"]["k1"] == 56.0  # defaults filled in
    ts = read_table(out / "timeseries.parquet")
    assert list(ts.columns)[:3] == ["t", "x_p", "v"] and ts.units["v"] == "m/s"
    assert len(ts) == int(round(resolved["duration"] * resolved["control_rate"]))
    assert ts.provenance["scenario"] == resolved
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["scenario_digest"] == ts.provenance["scenario_digest"]
    assert set(manifest["timings"]) >= {"load_s", "resolve_s", "simulate_and_record_s", "total_s"}
    assert verify_manifest(out) == []
    # The resolved scenario reproduces the run, and the series equal simulate()'s in memory.
    r2 = CliRunner().invoke(main, ["run", str(out / "scenario.toml"), "--out", str(tmp_path / "again")])
    assert r2.exit_code == 0
    again = json.loads((tmp_path / "again" / "metrics.json").read_text())
    assert {k: v for k, v in again.items() if k != "provenance"} == {
        k: v for k, v in metrics.items() if k != "provenance"
    }
    from arfic.simulation.scenario import load_scenario

    res, whole = load_scenario(FIG9).run()
    for name in res.signals:
        np.testing.assert_array_equal(ts[name], res[name], err_msg=name)
    assert whole["rms_velocity_error"] == pytest.approx(metrics["rms_velocity_error"], rel=1e-14)


def test_run_record_subset_decimated_csv_and_refusals(tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(
        main, ["run", str(FIG9), "--out", str(out), "--record", "v,u", "--record-every", "0.01", "--csv"]
    )
    assert r.exit_code == 0, r.output
    lines = (out / "timeseries.csv").read_text().splitlines()
    assert lines[0] == "t[s],v[m/s],u[V]" and len(lines) == 1 + 2000  # 20 s every 10 ms
    assert lines[2].split(",")[0] == "0.01"
    full = json.loads((out / "metrics.json").read_text())
    r = CliRunner().invoke(main, ["run", str(FIG9), "--out", str(out)])  # its own folder: replaced
    assert r.exit_code == 0 and (out / "timeseries.parquet").exists() and not (out / "timeseries.csv").exists()
    # metrics come from every period, whatever the recording
    assert json.loads((out / "metrics.json").read_text())["rms_velocity_error"] == full["rms_velocity_error"]
    for args, needle in (
        (["--record", "v,speed"], "--record = 'speed'"),
        (["--record-every", "0.0015"], "a whole multiple of the control period"),
        (["--record-every", "-1"], "--record-every = -1.0 s"),
    ):
        r = CliRunner().invoke(main, ["run", str(FIG9), "--out", str(tmp_path / "o2"), *args])
        assert r.exit_code == 2 and needle in r.output and len(r.output.strip().splitlines()) == 1, r.output
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    r = CliRunner().invoke(main, ["run", str(FIG9), "--out", str(other)])
    assert r.exit_code == 2 and "--force" in r.output and (other / "notes.txt").exists()


@pytest.mark.parametrize(
    "text,needle",
    [
        ("duration = -1\n", "duration = -1 s"),
        ("[controller]\nkind = 'arc'\n[controller.params]\nk2s1 = 'big'\n", "controller.params.k2s1"),
        ("[load]\nkind = 'cylinder'\ncommand = -1\n", "load.command"),
    ],
)
def test_invalid_scenario_exits_2_with_one_line(tmp_path, text, needle):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    proc = subprocess.run(
        [sys.executable, "-m", "arfic.cli", "run", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()  # nothing written before validation passes


def test_interrupted_write_leaves_no_partial_file(tmp_path, monkeypatch):
    from arfic.report import files

    target = tmp_path / "metrics.json"
    target.write_text('{"old": true}\n')

    def boom(f):
        f.write('{"half": ')
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        files.atomic_write(target, boom)
    assert target.read_text() == '{"old": true}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


def test_fuzzy_plot_command(tmp_path):
    from arfic.io import verify_manifest

    out = tmp_path / "fz"
    r = CliRunner().invoke(main, ["fuzzy", "plot", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert {p.suffix for p in out.iterdir()} == {".png", ".svg", ".json"} and verify_manifest(out) == []
    assert r.output.strip().splitlines()[-1].startswith("wrote fig02_input_membership.png, ")
    assert r.output.strip().endswith(f", manifest.json to {out.absolute()}")
    assert json.loads((out / "manifest.json").read_text())["command"] == "fuzzy plot"


def test_reproduce_replaces_the_output_of_a_version_before_the_manifest(tmp_path):
    from arfic.io import FolderError, ResultFolder
    from arfic.report.reproduce import earlier_output

    old = tmp_path / "results"
    old.mkdir()
    for name in ("fig02.png", "fig09_ideal.svg", "fuzzy_surfaces.png", "metrics.csv", "metrics.md", "report.html"):
        (old / name).write_text("old")
    assert ResultFolder(old, command="reproduce", earlier=earlier_output).mode == "earlier"
    with pytest.raises(FolderError, match="--force"):  # only arfic reproduce's own outputs
        ResultFolder(old, command="run", earlier=None)
    (old / "notes.txt").write_text("mine")
    with pytest.raises(FolderError, match="no manifest.json"):
        ResultFolder(old, command="reproduce", earlier=earlier_output)
    (old / "notes.txt").unlink()
    (old / "sub").mkdir()
    assert not earlier_output(old) and not earlier_output(tmp_path / "missing")


@pytest.mark.parametrize("suffix", [".fll", ".fis"])
def test_fuzzy_export_and_eval_round_trip(tmp_path, suffix):
    from arfic.fuzzy import paper_impedance_system

    path = tmp_path / f"paper{suffix}"
    assert CliRunner().invoke(main, ["fuzzy", "export", str(path)]).exit_code == 0
    r = CliRunner().invoke(main, ["fuzzy", "eval", str(path), "0.3", "0.6"])
    assert r.exit_code == 0, r.output
    got = [float(line.split("=")[1]) for line in r.output.splitlines() if "=" in line and "flags" not in line]
    assert got == list(paper_impedance_system().evaluate(0.3, 0.6))  # exact, via 17-digit text
    bad = CliRunner().invoke(main, ["fuzzy", "eval", str(path), "0.3"])
    assert bad.exit_code == 2


@pytest.mark.parametrize(
    "content,needle",
    [
        (b"\xad\xff\x00binary", "UTF-8"),
        (b"duration = 1e300\n", "at most 1e+07 control periods"),
        (b"duration = 2.0\n[metrics]\nsettle_time = 100.0\n", "metrics.settle_time = 100.0 s"),
        (b"control_rate = 10.0\n", "control_rate = 10.0 Hz: must be at least 81.8 Hz at substeps = 2"),  # RK4 unstable
        (b"[calibration]\nduration = 0.0001\nwindow = 0.0001\n", "calibration.duration = 0.0001 s"),
    ],
)
def test_more_bad_input_exits_2_with_one_line(tmp_path, content, needle):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(content)
    r = CliRunner().invoke(main, ["run", str(bad), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert needle in r.output and len(r.output.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_unwritable_out_fails_before_any_work(tmp_path):
    (tmp_path / "afile").write_text("x")
    r = CliRunner().invoke(main, ["run", str(FIG9), "--out", str(tmp_path / "afile" / "sub")])
    assert r.exit_code == 2 and "cannot create the folder" in r.output


def test_empty_disturbance_table_means_none(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text('duration = 2.0\n[disturbance]\n[controller]\nkind = "arc"\n')
    r = CliRunner().invoke(main, ["run", str(sc), "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output


def test_a_fault_latched_by_implausible_samples_is_not_called_non_finite(tmp_path):
    # a velocity of 5 m/s for 10 ms is out of the plausible range (about ±1.07 m/s): n_bad = 3 latch;
    # the warning said "non-finite input or output"
    sc = tmp_path / "s.toml"
    sc.write_text(
        'duration = 2.0\n[load]\nkind = "none"\n[controller]\nkind = "arc"\n'
        '[[faults]]\nchannel = "v"\nkind = "spike"\ntime = 1.0\nduration = 0.01\nvalue = 5.0\n'
    )
    r = CliRunner().invoke(main, ["run", str(sc), "--out", str(tmp_path / "o")])
    assert r.exit_code == 1, r.output
    assert (
        "arfic: warning: the controller latched a fault (an implausible or non-finite measurement, or a "
        "non-finite reference or output): its output went to u_safe"
    ) in r.output


def test_sweep_with_a_failing_point_exits_1_and_says_so(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text(
        'duration = 20.0\n[reference]\nkind = "constant"\nvalue = 0.02\n'
        '[load]\nkind = "none"\n[controller]\nkind = "arc"\n'
    )
    r = CliRunner().invoke(
        main, ["sweep", str(sc), "--vary", "reference.value=0.02,0.2", "--jobs", "1", "--out", str(tmp_path / "o")]
    )
    assert r.exit_code == 1, r.output
    assert "1 of 2 runs did not complete (stroke_end)" in r.output
    assert (tmp_path / "o" / "results.parquet").exists()


@pytest.mark.parametrize("sig,code,word", [("SIGTERM", 143, "terminated"), ("SIGINT", 130, "interrupted")])
def test_signal_during_run_leaves_the_previous_folder_untouched(tmp_path, sig, code, word):
    import os
    import signal
    import time

    sc = tmp_path / "s.toml"
    out = tmp_path / "out"
    sc.write_text('duration = 0.5\n[controller]\nkind = "arc"\n[metrics]\nsettle_time = 0.1\n')
    assert CliRunner().invoke(main, ["run", str(sc), "--out", str(out)]).exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    sc.write_text(
        'duration = 5000.0\n[controller]\nkind = "arc"\n[load]\nkind = "none"\n'
        '[reference]\nkind = "constant"\nvalue = 0.0\n'
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "arfic.cli", "run", str(sc), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120

    def streaming():  # the series is being written inside the temporary folder: the loop runs
        return any(
            q.name.startswith(".timeseries") for p in tmp_path.iterdir() if p.name.endswith(".tmp") for q in p.iterdir()
        )

    while not streaming() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, proc.communicate()
    os.kill(proc.pid, getattr(signal, sig))
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("arfic: error:") and word in lines[0], err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "s.toml"]


@pytest.mark.parametrize(
    "args", [["fuzzy", "plot"], ["run", str(FIG9)], ["control", str(FIG9), "--rig", "udp://127.0.0.1:9"]]
)
def test_an_empty_out_is_refused_not_taken_as_the_current_folder(tmp_path, monkeypatch, args):
    # `--out "$OUT" --force` with OUT unset replaced the current folder as a whole (its files deleted)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "keep").write_text("x")
    r = CliRunner().invoke(main, [*args, "--out", "", "--force"])
    assert r.exit_code == 2, r.output
    assert "Invalid value for '--out': an empty path" in r.output
    assert [p.name for p in tmp_path.iterdir()] == ["keep"]


@pytest.mark.parametrize("args", [["fuzzy", "plot"], ["run", str(FIG9)]])
@pytest.mark.parametrize("out", [".", "..", "HOME", "/", "sub/../.."])
def test_an_out_that_holds_the_current_folder_is_refused(tmp_path, monkeypatch, args, out):
    # `--out . --force` replaced the current folder as a whole (`..`, the home folder and `/` would too)
    cwd = tmp_path / "home" / "work"
    cwd.mkdir(parents=True)
    (cwd / "keep").write_text("x")
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    r = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "home") if out == "HOME" else out, "--force"])
    assert r.exit_code == 2, r.output
    line = r.output.strip().splitlines()[-1]
    assert line.startswith("arfic: error: Invalid value for '--out':") and "would replace" in line, r.output
    assert [p.name for p in cwd.iterdir()] == ["keep"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["home"]


def test_a_key_of_another_kind_is_a_one_line_note(tmp_path):
    # the note came as a Python warning: "/…/arfic/cli.py:140: UserWarning: …" and the source line
    sc = tmp_path / "s.toml"
    sc.write_text('duration = 2.0\n[load]\nkind = "none"\n[controller]\nkind = "arc"\n[controller.impedance]\n')
    r = CliRunner().invoke(main, ["run", str(sc), "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    assert "arfic: note: s: controller.impedance does not apply to controller.kind = 'arc': ignored\n" in r.output
    assert "UserWarning" not in r.output and "parse_scenario(" not in r.output


def test_shipped_scenarios_run_by_name_and_are_listed(tmp_path):
    from arfic.core.options import shipped_scenario, shipped_scenarios

    table = shipped_scenarios()
    assert {"paper/fig09_arfic", "paper/fig05_arc_sine", "examples/pi_trapezoid_realistic"} <= set(table)
    assert shipped_scenario("paper/fig09") == shipped_scenario("fig09_arfic.toml") == table["paper/fig09_arfic"]
    assert shipped_scenario("nothing") is None
    # one copy: the checkout's scenarios/ links to the packaged files
    assert (ROOT / "scenarios" / "pi_trapezoid_realistic.toml").resolve() == table["examples/pi_trapezoid_realistic"]
    assert FIG9.resolve() == table["paper/fig09_arfic"]
    r = CliRunner().invoke(main, ["scenarios", "list"])
    assert r.exit_code == 0 and "paper/fig09_arfic" in r.output and "(paper Fig 9)" in r.output
    r = CliRunner().invoke(main, ["check", "soak", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "several shipped scenarios" in r.stderr and not (tmp_path / "o").exists()


def test_version_names_the_commit():
    from arfic.io.provenance import git_commit

    r = CliRunner().invoke(main, ["--version"])
    commit, _ = git_commit()
    assert r.exit_code == 0 and r.output.startswith("arfic ") and f"(commit {commit}" in r.output


def test_a_reader_that_leaves_early_gets_no_error_line():
    """`arfic scenarios list | head -1` printed `arfic: error: Broken pipe`."""
    p = subprocess.Popen(
        [sys.executable, "-m", "arfic.cli", "scenarios", "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    p.stdout.close()  # the reader is gone before the command writes
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 141 and err == "", err


@pytest.mark.parametrize(
    "key,text,value,core",
    [
        (
            "valve.frequency",
            "-100.0",
            "-100",
            "valve.frequency = -100.0 Hz: must be a finite number within [1, 2000] Hz",
        ),
        ("valve.frequency", "'x'", "x", "valve.frequency = 'x': must be a number, in Hz"),
        ("valve.damping", "-1.0", "-1", "valve.damping = -1.0: must be a finite number within [0.05, 5] (a spool"),
        ("plant_scale.m", "-0.7", "-0.7", "plant_scale.m = -0.7: must be a number > 0"),
    ],
)
def test_sweep_and_run_name_a_bad_value_alike(tmp_path, key, text, value, core):
    # run's message for the value in the file; a sweep's is the same, then the point (the unit followed the
    # point's parenthesis: "must be a number (sweep point 0: ...), in Hz"; an empty unit left two spaces)
    section, field = key.split(".")
    bad = tmp_path / "bad.toml"
    bad.write_text(f"duration = 2.0\n[{section}]\n{field} = {text}\n")
    r = CliRunner().invoke(main, ["run", str(bad), "--out", str(tmp_path / "o")])
    (line,) = r.output.strip().splitlines()
    assert r.exit_code == 2 and line.startswith(f"arfic: error: {bad}: {core}"), line
    ok = tmp_path / "ok.toml"
    ok.write_text("duration = 2.0\n")
    r = CliRunner().invoke(main, ["sweep", str(ok), "--vary", f"{key}={value}", "--out", str(tmp_path / "s")])
    (line,) = r.output.strip().splitlines()
    assert r.exit_code == 2 and line.startswith(f"arfic: error: {ok}: {core}"), line
    shown = repr(value) if value == "x" else value
    assert re.search(rf" \(sweep point 0: {re.escape(key)}={re.escape(shown)}, seed=\d+\)$", line), line


def test_metrics_json_has_the_first_end_stop_contact(tmp_path):
    # contact stops ([D25]) end no run: metrics.json says when the piston first met one (null: never), as the
    # manifest's end_stop_contact_s did alone
    sc = tmp_path / "stop.toml"
    sc.write_text(
        "duration = 2.0\n[plant]\nstroke = 0.2\nx_start = 0.15\n[load]\nkind = 'force'\nforce = 0.0\n"
        "[controller]\nkind = 'open_loop'\nschedule = 5.0\n[end_stops]\nkind = 'contact'\n"
    )
    r = CliRunner().invoke(main, ["run", str(sc), "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    man = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert 0.2 < m["contact_time"] < 0.6 and m["contact_time"] == man["end_stop_contact_s"]
    sc.write_text(sc.read_text().replace("schedule = 5.0", "schedule = 0.1"))
    r = CliRunner().invoke(main, ["run", str(sc), "--out", str(tmp_path / "o")])
    assert r.exit_code == 0 and json.loads((tmp_path / "o" / "metrics.json").read_text())["contact_time"] is None


def test_help_lists_the_exit_statuses_and_the_readme_agrees():
    # run's and sweep's --help said nothing about 1 (an early end, a fault, a missed yield) against 2 (bad input)
    for command, one in (
        ("run", "ended early (a stroke end, a diverged state)"),
        ("sweep", "a yield below --min-yield"),
    ):
        r = CliRunner().invoke(main, [command, "--help"])
        text = " ".join(r.output.split())
        assert r.exit_code == 0 and "Exit status: 0 " in text and one in text, r.output
        for code in (" 1 ", " 2 bad input", " 130 interrupted (SIGINT); 143: terminated (SIGTERM)"):
            assert code in text, (command, code)
    readme = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())
    assert (
        "`arfic run` exits 0 when the run completed, 1 when it ended early (a stroke end, a diverged state), "
        "the controller latched a fault or writing failed, 2 on bad input, 130/143 after SIGINT/SIGTERM"
    ) in readme
    sweeps = " ".join((ROOT / "docs" / "sweeps.md").read_text(encoding="utf-8").split())
    assert "2 for bad input before any work (and a resumed folder whose rows no longer reproduce); 130/143" in sweeps


def test_a_calibration_that_fails_names_the_file(tmp_path):
    # F_Ln's calibration run ends at the rod end in its first periods: exit 2, one line that starts with the file
    # (the refusal came without it, unlike the scenario's other errors)
    sc = tmp_path / "cal.toml"
    sc.write_text(FIG9.read_text().replace("seed = 0\n", "seed = 0\n[plant]\nx_start = 0.99999\n", 1))
    for command in (["run"], ["export", "c"], ["export", "plant"]):
        r = CliRunner().invoke(main, [*command, str(sc), "--out", str(tmp_path / "o")])
        (line,) = r.output.strip().splitlines()
        assert r.exit_code == 2 and line.startswith(f"arfic: error: {sc}: calibration = "), (command, line)
        assert "ended early: the piston reached the rod-end stop" in line and not (tmp_path / "o").exists()
