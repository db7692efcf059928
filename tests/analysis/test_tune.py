"""arfic tune: CMA-ES over gains, check-constrained, resumable after an interruption."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("cma")

from arfic.analysis.tune import CHECK_FAIL_COST, evaluate, tune  # noqa: E402
from arfic.cli import main  # noqa: E402
from arfic.core.errors import ConfigError  # noqa: E402
from arfic.io import read_table  # noqa: E402

SHORT = {
    "name": "short_arc",
    "duration": 1.5,
    "reference": {"kind": "constant", "value": 0.03},
    "load": {"kind": "cylinder", "u_L": -2.0},
    "controller": {"kind": "arc", "params": {"law": "paper"}},
    "metrics": {"settle_time": 0.5},
}


def test_unstable_gains_are_refused_by_the_check_not_simulated():
    r = evaluate([SHORT], {"k2s1": 1.86e7 * 6}, seeds=[0])
    assert r["J"] >= 2 * CHECK_FAIL_COST and r["check_failures"] >= 1 and np.isnan(r["e_rms"])
    ok = evaluate([SHORT], {"k2s1": 1.86e7}, seeds=[0])
    assert ok["J"] < CHECK_FAIL_COST and ok["check_failures"] == 0


def test_tune_resumes_and_writes_its_results(tmp_path):
    gains = {"k2s1": 1.86e7, "k3s1": 5e-7}
    kw = dict(seeds=(0,), generations=2, popsize=3, jobs=1, progress=lambda m: None)
    whole = tune([SHORT], gains, tmp_path / "whole", **kw)

    calls = []

    def stop_after_first(msg):
        calls.append(msg)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune([SHORT], gains, tmp_path / "cut", **{**kw, "progress": stop_after_first})
    man = json.loads((tmp_path / "cut" / "manifest.json").read_text())
    assert man["status"] == "incomplete"
    assert len(read_table(next((tmp_path / "cut" / "history").glob("part-*.parquet")))) == 4  # start + 3
    resumed = tune([SHORT], gains, tmp_path / "cut", **kw)
    assert resumed["J_tuned"] == whole["J_tuned"] and resumed["gains"] == whole["gains"]
    assert resumed["evaluations"] == whole["evaluations"] == 7
    for f in ("scenario.toml", "history.parquet", "tune.json", "convergence.png", "tuned/short_arc.toml"):
        assert (tmp_path / "cut" / f).is_file(), f
    assert json.loads((tmp_path / "cut" / "manifest.json").read_text())["status"] == "complete"
    assert resumed["J_tuned"] <= resumed["J_start"]
    history = read_table(tmp_path / "whole" / "history.parquet")
    again = tune([SHORT], gains, tmp_path / "whole", **kw)  # a finished search, rerun: replayed, the same
    assert again["J_tuned"] == whole["J_tuned"] and again["gains"] == whole["gains"]
    kept = read_table(tmp_path / "whole" / "history.parquet")
    assert list(kept.columns) == list(history.columns)
    assert all(np.array_equal(np.asarray(kept[k]), np.asarray(history[k]), equal_nan=True) for k in history.columns)


#: A short tune's result as written on an AMD EPYC (no AVX-512) with numpy's CPU choices pinned ([D39],
#: tests/conftest.py). Unpinned (OpenBLAS's FMA kernels, OPENBLAS_CORETYPE=Haswell) the same tune ends
#: elsewhere in the last bits: J 0x1.0d0413fb80648p-3, k1 0x1.9fae0a7ba2ef5p+4 (CMA-ES samples and
#: decomposes its covariance through BLAS).
TUNE_6 = {
    "J": "0x1.0d0413fb80c74p-3",
    "k1": "0x1.9fae0a7ba2ec8p+4",
    "k2s1": "0x1.ed870c18d40edp+23",
    "k3s1": "0x1.4ea5e9bc9e99dp-21",
}


def test_a_tune_gives_the_same_bits_on_any_cpu(tmp_path):
    gains = {"k1": 56.0, "k2s1": 1.86e7, "k3s1": 5e-7}
    r = tune([SHORT], gains, tmp_path / "t", seeds=(0,), generations=6, popsize=4, jobs=1, progress=lambda m: None)
    got = {"J": r["J_tuned"].hex(), **{k: float(v["tuned"]).hex() for k, v in r["gains"].items()}}
    assert got == TUNE_6
    assert json.loads((tmp_path / "t" / "manifest.json").read_text())["numerics"]["pinned"]


def test_cli_tune_bad_input(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text('[controller]\nkind = "arc"\n')
    r = CliRunner().invoke(main, ["tune", str(sc), "--gains", "k1,G", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and r.output.count("arfic: error:") == 1 and "--gains" in r.output
    sc.write_text('[controller]\nkind = "pi"\n')
    r = CliRunner().invoke(main, ["tune", str(sc), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "ARC-based" in r.output
    pi = tmp_path / "pi.toml"
    pi.write_text('[controller]\nkind = "pi"\n')
    sc.write_text('[controller]\nkind = "arc"\n')
    r = CliRunner().invoke(main, ["tune", str(sc), str(pi), "--out", str(tmp_path / "o")])  # every scenario's gains
    assert r.exit_code == 2 and r.output.count("arfic: error:") == 1 and f"{pi}: controller.kind" in r.output, r.output
    bad = tmp_path / "at_the_end.toml"  # 10 µm from the rod end: the calibration hits the stop at once
    bad.write_text('[controller]\nkind = "arc"\n[plant]\nx_start = 0.99999\n')
    r = CliRunner().invoke(main, ["tune", str(bad), "--jobs", "1", "--out", str(tmp_path / "o")])
    assert r.exit_code == 1 and r.output.count("arfic: error:") == 1 and "calibration" in r.output, r.output
    assert "Traceback" not in r.output
    r = CliRunner().invoke(main, ["tune", str(sc), "--scheduler", "tcp://127.0.0.1:1", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "--scheduler" in r.output and "--executor dask" in r.output


def test_fuzzy_ranges_are_tunable_by_their_path():
    from arfic.analysis.tune import parse_gains, with_gains
    from arfic.simulation.scenario import parse_scenario

    arfic = {**SHORT, "controller": {"kind": "arfic", "params": {"law": "paper"}, "impedance": {"F_Ln": 18000.0}}}
    sc = parse_scenario(arfic)
    got = parse_gains("k1,impedance.scaling.b_max,impedance.b_c", sc)
    assert got == {"k1": sc.controller_args["params"].k1, "impedance.scaling.b_max": 1.0e6, "impedance.b_c": 5.5e5}
    data = with_gains(arfic, {"k1": 60.0, "impedance.scaling.b_max": 5e5})
    assert arfic["controller"].get("impedance") == {"F_Ln": 18000.0}  # the source is not changed
    built = parse_scenario(data)
    assert built.controller_args["params"].k1 == 60.0 and built.controller_args["impedance"].scaling.b_max == 5e5
    for bad in ("impedance.scaling.nope", "impedance.mode", "scaling.b_max", "impedance._check"):
        with pytest.raises(Exception, match="--gains"):
            parse_gains(bad, sc)
    # F_Ln is measured in advance ([D12]), and J's force term is the deviation from it: tuning it moves
    # the target (and a calibrated F_Ln would start from the 17950 N placeholder, not the calibration)
    with pytest.raises(ConfigError, match="--gains = 'impedance.F_Ln'.*measured"):
        parse_gains("k1,impedance.F_Ln", sc)


def _dies_once(marker, sources, values, seeds, corners):
    """_work, but the first call kills its worker (SIGKILL), as an out-of-memory kill would."""
    import os
    import signal

    from arfic.analysis import tune as t

    try:
        with open(marker, "x"):
            pass
    except FileExistsError:
        return t.evaluate(sources, values, seeds, corners=corners)
    os.kill(os.getpid(), signal.SIGKILL)


def test_candidates_run_on_the_sweep_engine_whatever_the_workers(tmp_path, monkeypatch):
    """jobs = 1 and 2 give the same search; a worker killed mid-generation costs a retry, not the run."""
    import functools

    from arfic.analysis import tune as t

    gains = {"k2s1": 1.86e7, "k3s1": 5e-7}
    kw = dict(seeds=(0,), generations=1, popsize=3, progress=lambda m: None)
    one = tune([SHORT], gains, tmp_path / "one", jobs=1, **kw)
    two = tune([SHORT], gains, tmp_path / "two", jobs=2, **kw)
    assert (one["workers"], two["workers"]) == (1, 2)
    assert two["gains"] == one["gains"] and two["J_tuned"] == one["J_tuned"] and two["J_start"] == one["J_start"]
    monkeypatch.setattr(t, "_work", functools.partial(_dies_once, str(tmp_path / "died")))
    again = tune([SHORT], gains, tmp_path / "killed", jobs=2, **kw)
    assert (tmp_path / "died").exists()
    assert again["gains"] == one["gains"] and again["J_tuned"] == one["J_tuned"]


def test_candidates_run_on_a_dask_cluster_too(tmp_path):
    pytest.importorskip("distributed")
    gains = {"k2s1": 1.86e7, "k3s1": 5e-7}
    kw = dict(seeds=(0,), generations=1, popsize=3, progress=lambda m: None)
    local = tune([SHORT], gains, tmp_path / "local", jobs=1, **kw)
    dask = tune([SHORT], gains, tmp_path / "dask", jobs=2, executor="dask", **kw)
    assert dask["executor"] == "dask" and dask["workers"] == 2
    assert dask["gains"] == local["gains"] and dask["J_tuned"] == local["J_tuned"]


def _kills_its_worker(sources, values, seeds, corners):
    import os
    import signal

    from arfic.analysis import tune as t

    if values["k2s1"] > 2e7:
        os.kill(os.getpid(), signal.SIGKILL)
    return t.evaluate(sources, values, seeds, corners=corners)


def test_only_the_candidate_that_kills_its_worker_is_blamed(monkeypatch):
    from arfic.analysis import tune as t
    from arfic.sweep.engine import LocalEngine

    monkeypatch.setattr(t, "_work", _kills_its_worker)
    tasks = [([SHORT], {"k2s1": k2}, [0], False) for k2 in (1.8e7, 2.5e7, 1.7e7, 1.9e7)]
    with LocalEngine(jobs=2, warm=[SHORT]) as eng:
        got = t._evaluate_all(eng, tasks)
    assert [("error" in r) for r in got] == [False, True, False, False]
    assert "also when it ran alone" in got[1]["error"] and got[1]["J"] == t.EARLY_END_COST
    assert got[0]["J"] == t.evaluate([SHORT], {"k2s1": 1.8e7}, [0])["J"]


def test_a_candidate_calibrates_once_and_costs_what_check_and_run_give(monkeypatch):
    """One calibration per scenario and candidate (the check and the runs share it), and the same J as the
    check and the runs done on their own."""
    import dataclasses

    from arfic.analysis.check import check
    from arfic.analysis.tune import cost_terms, with_gains
    from arfic.simulation.scenario import Scenario, parse_scenario

    calibrated = dict(SHORT, calibration={"start_at_nominal_force": True})
    gains = {"k2s1": 1.5e7}
    sc = parse_scenario(with_gains(calibrated, gains)).resolve()
    assert check(sc).passed
    want = [cost_terms(dataclasses.replace(sc, seed=s).run()[1]) for s in (0, 1)]
    calls = []
    real = Scenario.calibrate_nominal_force
    monkeypatch.setattr(Scenario, "calibrate_nominal_force", lambda self, *a: calls.append(1) or real(self, *a))
    got = evaluate([calibrated], gains, seeds=[0, 1])
    assert len(calls) == 1
    for k in ("J", "e_rms", "chatter", "u_rms", "F_rms"):
        assert got[k] == float(np.mean([w[k] for w in want])), k
