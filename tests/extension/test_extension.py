"""A user's controller and load model, each one file outside src/arfic, join through the registries:
compiled and Python paths, simulate() and a scenario file; an edit to the file rebuilds its loop."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import p_feedforward  # noqa: E402  (registers "p_ff")
import preloaded_spring  # noqa: E402  (registers "preloaded_spring")

from arfic.plant import Actuator  # noqa: E402
from arfic.core.registry import CONTROLLERS, LOADS  # noqa: E402
from arfic.simulation import Constant, simulate  # noqa: E402
from arfic.simulation.scenario import load_scenario  # noqa: E402


def _run(compiled: bool):
    act = Actuator(load=preloaded_spring.PreloadedSpring(preload=4e3, stiffness=1e5))
    return simulate(p_feedforward.PFeedForward(), Constant(0.02), actuator=act, duration=0.5, compiled=compiled)


def test_registered_everywhere():
    assert CONTROLLERS["p_ff"] is p_feedforward.PFeedForward
    assert LOADS["preloaded_spring"] is preloaded_spring.PreloadedSpring


def test_compiled_and_python_paths_agree_and_follow_the_model():
    a, b = _run(True), _run(False)
    assert a.completed and b.completed
    for name in a.signals:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    x = a["x_p"]
    np.testing.assert_allclose(a["F_L"], np.maximum(0.0, 4e3 + 1e5 * x), rtol=1e-12)
    assert abs(a["v"][-1] - 0.02) < 2e-3  # P with feed-forward: a small steady error
    assert np.all(np.isnan(a["u_L"]))  # a load without a valve command


def test_scenario_file(tmp_path):
    f = tmp_path / "ext.toml"
    f.write_text(
        textwrap.dedent("""
        name = "ext"
        duration = 1.0
        [reference]
        kind = "constant"
        value = 0.02
        [load]
        kind = "preloaded_spring"
        preload = 3000.0
        [controller]
        kind = "p_ff"
        [controller.params]
        kp = 30.0
        [metrics]
        settle_time = 0.5
    """)
    )
    sc = load_scenario(f)
    assert sc.controller_args["params"].kp == 30.0 and sc.load.preload == 3000.0
    res, m = sc.run()
    assert res.completed and m["rms_velocity_error"] < 5e-3  # P control: a steady error of a few mm/s
    assert sc.resolved()["load"]["kind"] == "preloaded_spring"
    bad = tmp_path / "bad.toml"
    bad.write_text('[controller]\nkind = "p_ff"\n[controller.params]\nkp = -1.0\n')
    with pytest.raises(Exception, match="controller.params.kp"):
        load_scenario(bad)


CHILD = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, sys.argv[1])
    import p_feedforward, preloaded_spring
    from arfic.plant import Actuator
    from arfic.simulation import Constant, simulate
    from arfic.simulation.simulate import compiled_loop
    act = Actuator(load=preloaded_spring.PreloadedSpring())
    r = simulate(p_feedforward.PFeedForward(), Constant(0.02), actuator=act, duration=0.05)
    loop = compiled_loop(p_feedforward.PFeedForward.kernel, preloaded_spring.PreloadedSpring)
    print(json.dumps({"u": float(r["u"][10]), "hits": sum(loop.stats.cache_hits.values())}))
""")


def test_editing_the_file_rebuilds_its_loop(tmp_path):
    for f in ("p_feedforward.py", "preloaded_spring.py"):
        shutil.copy(HERE / f, tmp_path / f)
    (tmp_path / "child.py").write_text(CHILD)

    def run():
        p = subprocess.run(
            [sys.executable, str(tmp_path / "child.py"), str(tmp_path)],
            capture_output=True,
            text=True,
            timeout=600,
            env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")},  # not a cache an earlier run left
        )
        assert p.returncode == 0, p.stderr
        return json.loads(p.stdout.strip().splitlines()[-1])

    first = run()
    assert first["hits"] == 0  # compiled here, in the test's own cache
    again = run()
    assert again["hits"] == 1 and again["u"] == first["u"]  # served from the disk cache
    src = tmp_path / "p_feedforward.py"
    src.write_text(src.read_text().replace("GAIN = 1.0", "GAIN = 2.0"))
    # Python's own .pyc is keyed on the source's whole-second mtime and size, both unchanged by an
    # edit of the same length within the second: move the mtime on, as any later edit would.
    st = src.stat()
    os.utime(src, ns=(st.st_atime_ns, st.st_mtime_ns + 2_000_000_000))
    edited = run()
    assert edited["hits"] == 0, "the stale loop was served"
    assert edited["u"] != first["u"]
