"""`--executor dask` on a 2-worker LocalCluster on loopback: the same rows as the local engine."""

from __future__ import annotations

import gc
import json
import sys

import pytest

pytest.importorskip("distributed")

from arfic.sweep import expand, parse_sample, parse_vary, run_plan  # noqa: E402

from .test_sweep import tiny_base  # noqa: E402


def test_dask_local_cluster_matches_the_local_engine(tmp_path):
    plan = expand(
        tiny_base(), parse_vary(["plant_scale.m=0.8,1.2"]), parse_sample(["load.u_L*=uniform(0.9,1.1)"]), n=2, seed=4
    )
    local = run_plan(plan, tmp_path / "local", jobs=1, progress=False)
    dask = run_plan(plan, tmp_path / "dask", jobs=2, executor="dask", progress=False)
    assert json.dumps(dask.rows, sort_keys=True) == json.dumps(local.rows, sort_keys=True)
    assert dask.timings["engine_start_s"] > 0


@pytest.mark.parametrize(("points", "workers"), [(200, 2), (10_000, 64), (24, 2), (7, 2), (1, 1), (0, 3)])
def test_dask_tasks_shrink_towards_the_end(points, workers):
    from arfic.sweep.engine import DASK_POINTS_PER_TASK, dask_task_sizes

    sizes = dask_task_sizes(points, workers)
    assert sum(sizes) == points and all(s >= 1 for s in sizes)
    assert sizes == sorted(sizes, reverse=True) and max(sizes, default=1) <= DASK_POINTS_PER_TASK
    left = points
    for s in sizes:  # never more than half of what is left per worker (rounded up): the last tasks single points
        assert s <= -(-left // (2 * workers))
        left -= s
    assert sizes[-workers:] == [1] * min(workers, len(sizes))
    if points == 200:
        assert sizes[0] == 8 and len(sizes) == 31  # 8 points a task until 32 are left


def test_compiled_code_is_shipped_once_per_cache(tmp_path, monkeypatch):
    from arfic.sweep import warm_up
    from arfic.sweep.ship import install_cache, pack_cache

    warm_up([tiny_base()])  # every loop of a Fig 9 point in this process's cache
    blob = pack_cache()
    assert set(blob) == {"modules", "index"}  # the generated modules and numba's files for them
    assert any(n.startswith("arfic_loop_run_compiled_") for n in blob["modules"])
    assert all(n.endswith(".py") for n in blob["modules"])
    assert all(n.endswith((".nbi", ".nbc")) for n in blob["index"])
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    n = sum(map(len, blob.values()))
    assert install_cache(blob) == n  # an empty cache: every file
    assert install_cache(blob) == 0  # the second worker of the machine: the same bytes are there


#: A fresh process: installs the shipped files, runs a point, prints the signatures it compiled.
_COLD_WORKER = """
import json, pickle, sys
from arfic.sweep.engine import compiled_here, run_point
from arfic.sweep.ship import install_cache
install_cache(pickle.loads(open(sys.argv[1], "rb").read()))
row = run_point(json.loads(open(sys.argv[2]).read()))
print(json.dumps([row["event"], compiled_here()]))
"""


@pytest.mark.parametrize("var", ["NUMBA_CACHE_DIR", "XDG_CACHE_HOME"])
def test_a_cold_process_that_received_the_shipped_code_compiles_nothing(tmp_path, var):
    """With an empty cache of either kind (NUMBA_CACHE_DIR: numba's files away from the modules, in a
    folder named after the modules' path) a worker loads every loop of a point it was shipped."""
    import os
    import pickle
    import subprocess
    import sys

    from arfic.sweep import warm_up
    from arfic.sweep.ship import pack_cache

    point = tiny_base()
    warm_up([point])
    (tmp_path / "blob").write_bytes(pickle.dumps(pack_cache()))
    (tmp_path / "point.json").write_text(json.dumps(point))
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env[var] = str(tmp_path / "cache")
    out = subprocess.run(
        [sys.executable, "-c", _COLD_WORKER, str(tmp_path / "blob"), str(tmp_path / "point.json")],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.splitlines()[-1]) == ["completed", 0], out.stderr


def test_cold_dask_workers_load_the_shipped_code_and_compile_nothing(tmp_path):
    from distributed import LocalCluster

    from arfic.sweep import warm_up
    from arfic.sweep.engine import DaskEngine

    point = tiny_base()
    warm_up([point])
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=40,
        env={"NUMBA_CACHE_DIR": str(tmp_path)},  # empty caches, as in benchmarks.sweep.bench_dask_cold
    ) as cluster:
        with DaskEngine(warm=[point], scheduler=cluster.scheduler_address) as eng:
            rows = dict(eng.map([(0, point, None)]))
            assert sorted(eng.worker_compiles.values()) == [0, 0]
            assert gc.get_freeze_count() > 10_000  # this process's objects out of the collections meanwhile
        assert gc.get_freeze_count() == 0
    assert rows[0]["event"] == "completed"


#: A process started as Dask's nanny starts a worker: 200 allocations of a 1 MB array, page faults
#: before and after the worker plugin's setup; the objects the collector holds frozen at its teardown.
_HEAP = """
import gc, json, resource
import numpy as np
from arfic.sweep.dask_plugin import PointWorker
def faults():
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(200):
        np.ones(1 << 17).sum()
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0
before = faults()
PointWorker().setup(None)
faults()
after = faults()
PointWorker().teardown(None)  # the worker closes: the collector's objects frozen, not traversed at exit
print(json.dumps([before, after, gc.get_freeze_count()]))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_dask_workers_allocate_a_points_arrays_from_the_heap_and_exit_without_collecting():
    """With MALLOC_TRIM_THRESHOLD_ (Dask's default) each 1 MB array is a fresh mmap of 256 pages; after
    PointWorker.setup they come from the heap, faulted in once; its teardown freezes the collector's objects."""
    import os
    import subprocess

    env = {**os.environ, "MALLOC_TRIM_THRESHOLD_": "65536"}
    out = subprocess.run([sys.executable, "-c", _HEAP], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    before, after, frozen = json.loads(out.stdout)
    assert before >= 200 * 200  # 256 pages an array, a few may stay mapped
    assert after < 2000
    assert frozen > 10_000
