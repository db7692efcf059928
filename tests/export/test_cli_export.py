"""`arfic export c`: a complete result folder whose library builds with its own Makefile; bad input
exits 2 with one line before anything is written."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from arfic.cli import main
from arfic.export.c import FIXED, GENERATED
from arfic.io import verify_manifest

ROOT = Path(__file__).resolve().parents[2]
FIG5 = ROOT / "scenarios" / "paper" / "fig05_arc_sine.toml"


def test_export_c_writes_a_complete_folder(tmp_path):
    out = tmp_path / "c"
    r = CliRunner().invoke(main, ["export", "c", str(FIG5), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "arc controller" in r.output
    assert sorted(p.name for p in out.iterdir()) == sorted(FIXED + GENERATED + ("manifest.json",))
    assert verify_manifest(out) == []
    man = json.loads((out / "manifest.json").read_text())
    assert man["command"] == "export c" and man["controller"]["kind"] == "arc"
    assert man["controller"]["n_state"] == len(
        [ln for ln in (out / "arfic_ctrl_params.c").read_text().split(".s0 = {")[1].splitlines() if "/*" in ln]
    )
    if shutil.which("make") and shutil.which("cc"):
        res = subprocess.run(
            ["make", "-C", str(out), "CFLAGS=-std=c99 -O2 -Wall -Wextra -pedantic -Werror"],
            capture_output=True,
            text=True,
        )
        assert res.returncode == 0, res.stderr
        assert (out / "libarfic_ctrl.a").is_file()
    again = CliRunner().invoke(main, ["export", "c", str(FIG5), "--out", str(out)])  # its own folder: replaced
    assert again.exit_code == 0


@pytest.mark.parametrize(
    "text,needle",
    [
        ("[controller]\nkind = 'nope'\n", "controller.kind"),
        ("[controller]\nkind = 'arc'\n[controller.params]\nlaw = 'fast'\n", "controller.params.law"),
    ],
)
def test_bad_scenario_exits_2_with_one_line(tmp_path, text, needle):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    proc = subprocess.run(
        [sys.executable, "-m", "arfic.cli", "export", "c", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and err[0].startswith("arfic: error:"), proc.stderr
    assert not (tmp_path / "o").exists()


def test_foreign_folder_refused(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep")
    r = CliRunner().invoke(main, ["export", "c", str(FIG5), "--out", str(out)])
    assert r.exit_code == 2 and (out / "notes.txt").read_text() == "keep"


def test_shipped_name_and_extension_kind(tmp_path):
    """`arfic export c` takes a shipped scenario's name, and a kind an extension registers (--import)."""
    r = CliRunner().invoke(main, ["export", "c", "examples/open_loop_valve_steps", "--out", str(tmp_path / "ol")])
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "ol" / "manifest.json").read_text())["controller"]["kernel"] == "open_loop"
    scen = tmp_path / "ext.toml"
    scen.write_text('[controller]\nkind = "p_ff"\n')
    ext = ROOT / "tests" / "extension" / "p_feedforward.py"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "arfic.cli",
            "export",
            "c",
            "--import",
            str(ext),
            str(scen),
            "--out",
            str(tmp_path / "ext"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    man = json.loads((tmp_path / "ext" / "manifest.json").read_text())
    assert man["controller"] == {**man["controller"], "kind": "p_ff", "kernel": "custom"}
    assert "p_ff_step" in (tmp_path / "ext" / "arfic_ctrl.c").read_text()


@pytest.mark.parametrize(
    "text,line",
    [
        ("[valve]\nkind = 'second_order'\n", "valve.kind = 'second_order': must be 'ideal' (a servo valve with spool"),
        ("[end_stops]\nkind = 'contact'\n", "end_stops.kind = 'contact': must be 'event' (contact stops are not"),
        ("[daq]\ndelay = 2\n", "daq.delay = 2.0 periods: must be 0 (an I/O delay is not part of the exported C"),
    ],
)
@pytest.mark.parametrize("command", [["export", "plant"], ["export", "fmu", "--part", "plant"]])
def test_a_rig_section_the_c_plant_lacks_is_refused_naming_the_file(tmp_path, text, line, command):
    # the refusal lacked the "FILE: " the scenario's other errors carry
    sc = tmp_path / "rig.toml"
    sc.write_text(text)
    r = CliRunner().invoke(main, [*command, str(sc), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and r.output.startswith(f"arfic: error: {sc}: {line}"), r.output
    assert len(r.output.strip().splitlines()) == 1 and not (tmp_path / "o").exists()
