"""Running sweep points: in this process, in warm worker processes, or on a Dask cluster.

* :func:`run_point` runs one scenario mapping and returns its row (metrics,
  ``event``, ``error``); a run that ends early or a point that cannot run is a
  row, never an exception.
* :class:`LocalEngine` is a :class:`concurrent.futures.ProcessPoolExecutor`
  whose workers are started once and warmed up before the first point: every
  distinct point structure (:func:`arfic.sweep.spec.structure`) is run for a
  few control periods in this process first (a cold numba cache compiles each
  loop once, here), then in every worker; a failing warm-up raises
  :class:`WarmUpError` with the worker's message.  On Linux the workers are
  forked from the warm parent (they start in milliseconds with the compiled
  code in memory); elsewhere they are spawned and load numba's disk cache.
  No worker outlives this process (``PR_SET_PDEATHSIG`` on Linux and a
  parent watchdog everywhere).  :meth:`LocalEngine.map` retries the point of
  a worker that died (signal, crash, out of memory) once, on a fresh pool, and
  reports it in the row (``attempts``, ``worker_error``).
* :class:`DaskEngine` submits the same :func:`run_point` to a
  ``distributed`` cluster: a :class:`distributed.LocalCluster` on loopback by
  default, or an existing scheduler.
"""

from __future__ import annotations

import copy
import ctypes
import gc
import itertools
import multiprocessing
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import uuid
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import connection
from pathlib import Path
from typing import Any, Collection, Iterable, Iterator, Mapping, Sequence

from arfic.core.errors import ConfigError
from arfic.core.extensions import ensure as ensure_extensions, loaded as loaded_extensions


class WarmUpError(RuntimeError):
    """A worker could not run the sweep's warm-up (the message says where and why)."""


def default_jobs() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


# ------------------------------------------------------------------ one point
def run_point(data: Mapping[str, Any], name: str = "scenario", timeseries: str | None = None) -> dict[str, Any]:
    """Parse and run one scenario mapping: ``{metrics..., "event", "error"}``.

    ``timeseries``: a path to write the run's signals to (Parquet, one column
    per signal, units in the field metadata).
    """
    from arfic.simulation.metrics import outcome_metrics
    from arfic.simulation.scenario import parse_scenario

    try:
        sc = parse_scenario(data, name=name)
        res, metrics = sc.run()
    except ConfigError as e:  # e.g. a calibration run that hits a stroke end
        return {"event": "config_error", "error": str(e)}
    except Exception as e:  # a bug or a numerical failure: a row that says what, not a traceback
        return {"event": "error", "error": f"{type(e).__name__}: {e}"}
    row = {**metrics, **outcome_metrics(res)}
    row["error"] = res.message
    if timeseries is not None:
        from arfic.sweep.store import write_timeseries

        write_timeseries(Path(timeseries), res)
    return row


def warm_scenario(data: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` shortened to 20 control periods (calibration too, metrics over the whole run).

    It takes the same code paths as the full point (the calibration ARC loop,
    the controller's loop, the metrics), so running it compiles or loads every
    loop the point needs.
    """
    short = copy.deepcopy(dict(data))
    rate = float(short.get("control_rate", 1000.0))
    short["duration"] = 20.0 / rate
    cal = short.get("calibration")
    if isinstance(cal, dict):
        cal["duration"], cal["window"] = 20.0 / rate, 5.0 / rate
    metrics = short.setdefault("metrics", {})
    if isinstance(metrics, dict):
        metrics["settle_time"] = 0.0
    return short


def warm_up(points: Sequence[Mapping[str, Any]], name: str = "scenario") -> tuple[float, list[dict[str, Any]]]:
    """Run each of ``points`` shortened (:func:`warm_scenario`); returns ``(wall time [s], metrics rows)``.

    Raises
    ------
    WarmUpError
        A warm-up run failed (the message names the point's controller and why).
    """
    from arfic.simulation.metrics import outcome_metrics
    from arfic.simulation.scenario import parse_scenario

    t0 = time.perf_counter()
    rows = []
    for data in points:
        try:
            sc = parse_scenario(warm_scenario(data), name=name)
            res, metrics = sc.run(resolved=sc.resolve(check=False))  # 20 periods: no steady force to check
        except Exception as e:
            kind = (data.get("controller") or {}).get("kind", "arfic") if isinstance(data, Mapping) else "?"
            raise WarmUpError(
                f"the warm-up run (20 control periods of a {kind} point) failed: {type(e).__name__}: {e}"
            ) from e
        rows.append({**metrics, **outcome_metrics(res), "error": res.message})
    return time.perf_counter() - t0, rows


def _share_calibrations(folder: str | None) -> None:
    """Points that share a calibration input share its run among this machine's workers ([D30])."""
    from arfic.simulation.scenario import share_calibrations

    share_calibrations(folder)


_COMPILES = [0]  # compiles seen by the listener installed below


def _count_compiles() -> None:
    """Count numba's ``numba:compile`` events in this process (a cache load is not one)."""
    from numba.core import event

    class Counter(event.Listener):
        def on_start(self, ev) -> None:
            pass

        def on_end(self, ev) -> None:
            _COMPILES[0] += 1

    event.register("numba:compile", Counter())


_count_compiles()


def compiled_here() -> int:
    """Signatures numba compiled (not loaded from its cache) in this process since arfic.sweep was imported."""
    return _COMPILES[0]


# ------------------------------------------------------------------ workers
_SLOTS = None  # worker: shared array [pid, point] per slot
_SLOT = -1
_ROWS = None  # worker: (the write end of the engine's row pipe, its lock)
_COMPILED_BEFORE = 0  # worker: compiled_here() inherited from the parent (fork)


def _die_with_parent(parent: int) -> None:
    """End this worker when its parent ends (Linux: at once; elsewhere: within 0.2 s)."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover - no prctl
            pass
    if os.getppid() != parent:
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(0.2)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="arfic-parent-watchdog", daemon=True).start()


def _init_worker(
    parent: int,
    warm: list,
    name: str,
    slots,
    counter,
    barrier,
    errors,
    info,
    extensions: tuple[str, ...] = (),
    calibrations: str | None = None,
    rows=None,
) -> None:
    global _SLOTS, _SLOT, _COMPILED_BEFORE, _ROWS
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides what an interrupt does
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent(parent)
    try:
        import numba

        numba.set_num_threads(1)  # one process per core already
    except Exception:  # pragma: no cover - best effort only
        pass
    with counter.get_lock():
        _SLOT = counter.value
        counter.value += 1
    _SLOTS, _ROWS = slots, rows
    if _SLOT < len(slots) // 2:
        slots[2 * _SLOT], slots[2 * _SLOT + 1] = os.getpid(), -1
    try:
        _COMPILED_BEFORE = compiled_here()
        ensure_extensions(extensions)  # a spawned worker imports the parent's --import modules
        warm_up(warm, name)
        _share_calibrations(calibrations)  # after the warm-up: its 20-period calibrations are not shared
    except BaseException as e:
        errors.put(f"worker {os.getpid()}: {e}")
        barrier.abort()
        raise
    info.put((os.getpid(), compiled_here() - _COMPILED_BEFORE))
    barrier.wait()


def _worker_run(index: int, data: dict, name: str, timeseries: str | None) -> dict[str, Any]:
    if _SLOTS is not None and 0 <= _SLOT < len(_SLOTS) // 2:
        _SLOTS[2 * _SLOT + 1] = index
    try:
        return run_point(data, name, timeseries)
    finally:
        if _SLOTS is not None and 0 <= _SLOT < len(_SLOTS) // 2:
            _SLOTS[2 * _SLOT + 1] = -1


def _worker_run_points(batch: Sequence[tuple[int, dict, str | None]], name: str) -> int:
    """Run the ``(index, data, timeseries)`` points of one task in turn, each row sent to the parent through
    the engine's row pipe as soon as the point ends (so it is written and survives an interrupt as a
    point of its own task does); returns how many ran."""
    conn, lock = _ROWS
    for index, data, timeseries in batch:
        row = _worker_run(index, data, name, timeseries)
        with lock:
            conn.send((index, row))
    return len(batch)


def _ping() -> int:
    return os.getpid()


def default_start_method() -> str:
    """``fork`` on Linux (workers start warm, in milliseconds), else ``spawn``."""
    return "fork" if sys.platform.startswith("linux") else "spawn"


class LocalEngine:
    """Warm worker processes on this machine (see the module docstring).

    Parameters
    ----------
    jobs : int, optional
        Worker processes (default: all cores).
    warm : sequence of mappings
        One point per distinct structure the sweep will run (warmed up in this
        process, unless ``warm_here`` is false because it already was, and in
        every worker, before the constructor returns).
    start_method : {"fork", "spawn", "forkserver"}, optional
        How workers start (default :func:`default_start_method`).
    extensions : sequence of str, optional
        Extension modules every worker imports before its warm-up (default: the ones this process
        imported, :func:`arfic.core.extensions.loaded`).

    Use as a context manager; :meth:`submit` returns a
    :class:`concurrent.futures.Future` of the point's row.
    """

    def __init__(
        self,
        jobs: int | None = None,
        warm: Sequence[Mapping[str, Any]] = (),
        name: str = "scenario",
        start_method: str | None = None,
        warm_here: bool = True,
        warm_timeout: float = 600.0,
        extensions: Sequence[str] | None = None,
    ) -> None:
        jobs = default_jobs() if jobs is None else jobs
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise ConfigError("--jobs", jobs, "", "an integer >= 1")
        method = start_method or default_start_method()
        if method not in multiprocessing.get_all_start_methods():
            raise ConfigError("start_method", method, "", f"one of {multiprocessing.get_all_start_methods()}")
        self.jobs, self.name, self.method, self.warm_timeout = jobs, name, method, warm_timeout
        self.warm = [copy.deepcopy(dict(w)) for w in warm]
        self.extensions = loaded_extensions() if extensions is None else tuple(extensions)
        self.ctx = multiprocessing.get_context(method)
        #: the workers' shared calibrations (:func:`arfic.simulation.scenario.share_calibrations`)
        self.calibrations = tempfile.mkdtemp(prefix="arfic-calibrations-")
        # compiles (cold cache) or loads each loop once, here, before any worker starts
        self.warm_s, self.warm_rows = warm_up(self.warm, name) if warm_here else (0.0, [])
        self.start_s = 0.0
        self.restarts = 0
        self._ex: ProcessPoolExecutor | None = None
        self._start()

    # pool ----------------------------------------------------------------
    def _start(self) -> None:
        t0 = time.perf_counter()
        self._slots = self.ctx.Array("q", [-1] * (2 * self.jobs), lock=False)
        counter = self.ctx.Value("i", 0)
        barrier = self.ctx.Barrier(self.jobs + 1)
        errors, info = self.ctx.Queue(), self.ctx.Queue()
        self._close_rows()
        # the rows of tasks of several points, one message per point as it ends (map); the workers hold the
        # write end, so reading gives EOF once every worker of this pool has ended
        self._rows, writer = self.ctx.Pipe(duplex=False)
        self._rows_eof = False
        self._ex = ProcessPoolExecutor(
            max_workers=self.jobs,
            mp_context=self.ctx,
            initializer=_init_worker,
            initargs=(
                os.getpid(),
                self.warm,
                self.name,
                self._slots,
                counter,
                barrier,
                errors,
                info,
                self.extensions,
                self.calibrations,
                (writer, self.ctx.Lock()),
            ),
        )
        pings = []
        try:
            for _ in range(self.jobs):
                pings.append(self._ex.submit(_ping))  # launches the workers
        except BrokenProcessPool:
            pass  # a worker's warm-up failed already: the barrier is broken and its message waits
        try:
            barrier.wait(timeout=self.warm_timeout)
        except threading.BrokenBarrierError:
            try:
                msg = errors.get(timeout=5.0)
            except Exception:
                msg = f"a worker did not finish its warm-up within {self.warm_timeout:g} s"
            self._kill()
            raise WarmUpError(msg) from None
        for p in pings:
            p.result()
        writer.close()  # every worker is started (a pool that loses one breaks; it never starts another)
        #: signatures each worker compiled itself (0: it got every loop from the parent or the cache)
        self.worker_compiles = dict(info.get(timeout=5.0) for _ in range(self.jobs))
        self._procs = dict(getattr(self._ex, "_processes", {}) or {})
        self.start_s += time.perf_counter() - t0

    def _kill(self) -> None:
        """Stop every worker now (pending points are dropped)."""
        ex, self._ex = self._ex, None
        if ex is None:
            return
        procs = list((getattr(ex, "_processes", None) or {}).values())
        manager = getattr(ex, "_executor_manager_thread", None)  # shutdown() forgets it
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            try:
                p.kill()
            except Exception:
                pass
        for p in procs:
            p.join(timeout=5.0)
        # the pool's manager thread closes the pipe that concurrent.futures' exit hook writes to:
        # ended before the interpreter exits, it cannot race that hook (EBADF after SIGTERM)
        if manager is not None:
            manager.join(timeout=5.0)

    def _close_rows(self) -> None:
        rows, self._rows = getattr(self, "_rows", None), None
        if rows is not None:
            rows.close()

    def close(self) -> None:
        """Stop the workers (running points are abandoned)."""
        self._kill()
        self._close_rows()
        shutil.rmtree(self.calibrations, ignore_errors=True)

    def __enter__(self) -> "LocalEngine":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # running ------------------------------------------------------------
    def submit(self, data: Mapping[str, Any], index: int = -1, timeseries: str | None = None) -> Future:
        """Run one point in a worker; a Future of its row."""
        if self._ex is None:
            raise RuntimeError("the engine is closed")
        return self._ex.submit(_worker_run, index, dict(data), self.name, timeseries)

    def call(self, fn, *args) -> Future:
        """Run ``fn(*args)`` (picklable, importable) in a warm worker; a Future of its value.

        A worker that dies makes the Future raise ``BrokenProcessPool``; :meth:`restart`
        then gives a fresh warm pool (:meth:`map` does both by itself).
        """
        if self._ex is None:
            raise RuntimeError("the engine is closed")
        return self._ex.submit(fn, *args)

    def restart(self) -> None:
        """Stop every worker and start a fresh, warm pool (pending work is dropped)."""
        self._kill()
        self.restarts += 1
        self._start()

    def _dead_points(self, points: Collection[int]) -> list[tuple[int, int]]:
        """``(point, exit code)`` of each point running on a worker that died by itself (not stopped by the pool)."""
        # The broken pool's manager thread terminates the other workers and reaps them all meanwhile; an exit
        # code read before it is done can be None (Popen.poll gives None to the thread that loses the waitpid
        # race), which would hide the culprit: wait for it, then read the final codes and slots.
        manager = getattr(self._ex, "_executor_manager_thread", None)
        if manager is not None:
            manager.join(timeout=10.0)
        running = {int(self._slots[2 * s]): int(self._slots[2 * s + 1]) for s in range(self.jobs)}
        dead, culprit = [], False
        self._procs.update(getattr(self._ex, "_processes", {}) or {})
        for pid, p in self._procs.items():
            p.join(timeout=2.0)
            code = p.exitcode
            if code is not None and code not in (0, -signal.SIGTERM):
                culprit = True
                if running.get(pid, -1) >= 0:
                    dead.append((running[pid], code))
        if not culprit:  # a worker ended by SIGTERM, like those the pool stops: every running point is a suspect
            dead = [(i, -signal.SIGTERM) for i in running.values() if i >= 0 and i in points]
        return dead

    def _read_rows(self, block: bool = False) -> list[tuple[int, dict[str, Any]]]:
        """The rows in the row pipe now (``block``: at least one, the pipe has it)."""
        got: list[tuple[int, dict[str, Any]]] = []
        while not self._rows_eof and self._rows.poll(None if block and not got else 0):
            try:
                got.append(self._rows.recv())
            except (EOFError, OSError):  # every worker ended (one maybe in the middle of a row: lost, run again)
                self._rows_eof = True
        return got

    def map(
        self, items: Iterable[tuple[int, dict, str | None]], total: int | None = None
    ) -> Iterator[tuple[int, dict[str, Any]]]:
        """Run ``(index, scenario mapping, timeseries path or None)`` items; yields ``(index, row)``.

        Rows come back as they finish.  With ``total`` (how many items there are) the points go in
        tasks of several (:func:`dask_task_sizes`: up to 8, shrinking to 1 towards the end), each row
        sent back as its point ends ([D36]); without, a task per point.  A point whose worker dies is
        retried once on a fresh pool, alone; a second death is its row (``event`` =
        ``"worker_died"``); the points of its task that had not run go again without counting.
        Closing the generator (or an exception in the caller, e.g. KeyboardInterrupt) stops the workers.
        """
        source = iter(items)  # taken as points are sent: a point's scenario is built when it goes out
        sizes = iter(dask_task_sizes(total, self.jobs)) if total else iter(())
        queue: list[list[tuple[int, dict, str | None]]] = []  # tasks to send again (retries alone), the next last
        task: list[tuple[int, dict, str | None]] = []  # the next task's points
        attempts: dict[int, int] = {}
        notes: dict[int, str] = {}
        inflight: dict[Future, set[int]] = {}  # each task's points whose rows have not come back
        owner: dict[int, set[int]] = {}  # a point's entry of inflight
        by_index = {}
        limit = 2 * self.jobs
        wake = _Wake()  # a task that ends wakes the wait below, as a row does

        def take() -> None:
            if not task:
                task.extend(queue.pop() if queue else itertools.islice(source, next(sizes, 1)))

        def finished(got) -> Iterator[tuple[int, dict[str, Any]]]:
            for idx, row in got:
                left = owner.pop(idx, None)
                if left is None:
                    continue
                left.discard(idx)
                row = dict(row)
                row["attempts"] = attempts[idx]
                row["worker_error"] = notes.get(idx, "")
                by_index.pop(idx, None)
                yield idx, row

        try:
            take()
            while task or inflight:
                broken = False
                while task and len(inflight) < limit:
                    try:
                        if len(task) == 1:
                            idx, data, ts = task[0]
                            fut = self.submit(data, idx, ts)
                        else:
                            fut = self._ex.submit(_worker_run_points, list(task), self.name)
                    except BrokenProcessPool:  # a worker died while points were being submitted
                        broken = True
                        break
                    inflight[fut] = left = {item[0] for item in task}
                    for item in task:
                        by_index[item[0]] = item
                        attempts[item[0]] = attempts.get(item[0], 0) + 1
                        owner[item[0]] = left
                    task.clear()
                    take()
                    fut.add_done_callback(wake.set)
                connection.wait([wake.r] if self._rows_eof else [self._rows, wake.r], timeout=1.0)
                wake.clear()
                yield from finished(self._read_rows())
                for f in [f for f in inflight if f.done()]:
                    try:
                        row = f.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    left = inflight.pop(f)
                    if isinstance(row, dict):  # a task of one point: its row
                        yield from finished([(next(iter(left)), row)])
                    while left and not self._rows_eof:  # a task sends its rows before it ends: they are in the pipe
                        yield from finished(self._read_rows(block=True))
                if broken:
                    # every worker has ended once _dead_points returns: read the rows they sent
                    dead = dict(self._dead_points(set().union(*inflight.values())))
                    yield from finished(self._read_rows())
                    lost = sorted(set().union(*inflight.values()))
                    inflight.clear()
                    owner.clear()
                    self._kill()
                    self.restarts += 1
                    retry = []
                    for idx in lost:
                        if idx in dead:
                            why = _signal_text(dead[idx])
                            if attempts[idx] >= 2:
                                yield (
                                    idx,
                                    {
                                        "event": "worker_died",
                                        "attempts": attempts[idx],
                                        "error": f"the worker running this point died twice ({why})",
                                        "worker_error": f"{notes.get(idx, '')}; {why}".lstrip("; "),
                                    },
                                )
                                by_index.pop(idx, None)
                                continue
                            notes[idx] = f"worker died on attempt {attempts[idx]} ({why}); retried"
                        else:
                            attempts[idx] -= 1  # not its fault: run again without counting
                        retry.append(by_index[idx])
                    if task:  # the task the broken pool refused goes after the retries
                        queue.append(list(task))
                        task.clear()
                    queue.extend([item] for item in retry[::-1])
                    take()
                    if task:
                        self._start()
        finally:
            for f in inflight:
                f.cancel()
            wake.close()


class _Wake:
    """A pipe that wakes :func:`multiprocessing.connection.wait` from another thread (a Future's callback)."""

    def __init__(self) -> None:
        self.r, self._w = os.pipe()
        os.set_blocking(self.r, False)
        os.set_blocking(self._w, False)
        self._lock = threading.Lock()

    def set(self, _future: Any = None) -> None:
        with self._lock:  # never a write to a closed (or reused) descriptor
            if self._w >= 0:
                try:
                    os.write(self._w, b".")
                except BlockingIOError:  # full: awake already
                    pass

    def clear(self) -> None:
        try:
            os.read(self.r, 4096)
        except BlockingIOError:
            pass

    def close(self) -> None:
        with self._lock:
            os.close(self._w)
            self._w = -1
        os.close(self.r)


def _signal_text(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


# ------------------------------------------------------------------ dask
def _dask_warm(warm: list, name: str, extensions: tuple[str, ...] = (), calibrations: str | None = None):
    """Runs on every Dask worker (``Client.run``): ``(warm-up wall time [s], signatures it compiled)``."""
    before = compiled_here()
    ensure_extensions(extensions)
    wall = warm_up(warm, name)[0]
    _share_calibrations(calibrations)
    return wall, compiled_here() - before


def check_dask(scheduler: str | None) -> None:
    """Refuse ``--executor dask`` before any work: distributed missing, or ``scheduler`` unreachable."""
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError(
            "--executor", "dask", "", "installed with the 'dask' extra (pip install -e '.[dask]' in a checkout)"
        ) from None
    if scheduler is not None:
        try:
            Client(scheduler, timeout="10s").close()
        except (OSError, TimeoutError) as e:
            raise ConfigError("--scheduler", scheduler, "", f"a reachable Dask scheduler ({e})") from None


def check_executor(executor: str, scheduler: str | None) -> None:
    """Refuse ``--executor``/``--scheduler`` before any work: a scheduler without Dask, an address that is
    not one, or (:func:`check_dask`) Dask missing or the scheduler unreachable."""
    if scheduler is not None and executor != "dask":
        raise ConfigError("--scheduler", scheduler, "", "given with --executor dask")
    if scheduler is not None and not scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
        raise ConfigError("--scheduler", scheduler, "", "a Dask scheduler address such as tcp://HOST:8786")
    if executor == "dask":
        check_dask(scheduler)


class DaskEngine:
    """Points on a Dask cluster: a loopback :class:`distributed.LocalCluster` or ``scheduler``.

    Every worker runs the warm-up (``Client.run``) before the first point, so
    a worker that cannot run arfic fails loudly.  ``start_s`` is the time to
    start (or connect to) the cluster and warm it up.  With ``ship_cache`` every worker, also one
    that joins later, first receives this process's compiled code (:mod:`arfic.sweep.ship`, a
    worker plugin) and loads its loops instead of compiling them; ``worker_compiles`` gives the
    signatures each worker's warm-up compiled.  Every worker also gets
    :class:`arfic.sweep.dask_plugin.PointWorker` (glibc's heap as a plain process has it, a quick
    exit); while the engine runs, this process's objects stay out of the collector's full collections
    (``gc.freeze``).  ``extensions`` (default:
    :func:`arfic.core.extensions.loaded`) go with the warm-up and with every task, so a
    worker that joins later imports them too; a ``.py`` path must be readable there.
    """

    def __init__(
        self,
        jobs: int | None = None,
        warm: Sequence[Mapping[str, Any]] = (),
        name: str = "scenario",
        scheduler: str | None = None,
        extensions: Sequence[str] | None = None,
        ship_cache: bool = True,
    ) -> None:
        check_dask(None)
        import dask
        from distributed import Client, LocalCluster

        self.name = name
        self.warm = [copy.deepcopy(dict(w)) for w in warm]
        self.extensions = loaded_extensions() if extensions is None else tuple(extensions)
        #: each machine's shared calibrations: a folder of this name in its temporary directory
        self.calibrations = os.path.join(tempfile.gettempdir(), f"arfic-calibrations-{uuid.uuid4().hex[:16]}")
        t0 = time.perf_counter()
        # one retry of a task whose worker died; no statistical profiler sampling every worker thread;
        # the event loops' tick and system and memory monitors at 1-2 s instead of 20-500 ms (their CPU in
        # a 200-point map on 2 workers: 0.45-0.78 s -> 0.26-0.32 s, beside 8.5 s of points)
        dask.config.set(
            {
                "distributed.scheduler.allowed-failures": 1,
                "distributed.worker.profile.enabled": False,
                "distributed.admin.tick.interval": "1s",
                "distributed.admin.system-monitor.interval": "2s",
                "distributed.worker.memory.monitor-interval": "1s",
            }
        )
        self.cluster = None
        if scheduler is None:
            jobs = default_jobs() if jobs is None else jobs
            self.cluster = LocalCluster(
                n_workers=jobs,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                silence_logs=40,
            )
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as e:
                raise ConfigError("--scheduler", scheduler, "", f"a reachable Dask scheduler ({e})") from None
        self.jobs = len(self.client.scheduler_info()["workers"])
        try:
            from arfic.sweep.dask_plugin import PointWorker, ShipCache

            self.client.register_plugin(PointWorker(), name=PointWorker.name)
            if ship_cache:
                from arfic.sweep.ship import pack_cache

                blob = pack_cache()
                if blob:
                    self.client.register_plugin(ShipCache(blob), name=ShipCache.name)
            warmed = self.client.run(_dask_warm, self.warm, name, self.extensions, self.calibrations)
        except Exception as e:
            self.close()
            raise WarmUpError(f"a Dask worker failed its warm-up: {e}") from e
        self.worker_compiles = {w: c for w, (_, c) in warmed.items()}
        # the client's, scheduler's and nannies' messages allocate enough to start full collections of
        # every object here (numba's, the loops'): 0.28 s each; left out of them until close()
        gc.freeze()
        self.start_s = time.perf_counter() - t0
        self.warm_s = 0.0
        self.restarts = 0

    def close(self) -> None:
        try:
            try:
                self.client.run(shutil.rmtree, self.calibrations, True)  # each machine's shared calibrations
            except Exception:  # noqa: BLE001 - a worker gone already: its temporary folder stays
                pass
            self.client.close()
        finally:
            gc.unfreeze()
            if self.cluster is not None:
                self.cluster.close()

    def __enter__(self) -> "DaskEngine":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def call(self, fn, *args):
        """Run ``fn(*args)`` on a worker; a ``distributed`` Future (``.result()`` as in :meth:`LocalEngine.call`)."""
        return self.client.submit(fn, *args, pure=False)

    def map(
        self, items: Iterable[tuple[int, dict, str | None]], total: int | None = None
    ) -> Iterator[tuple[int, dict[str, Any]]]:
        """As :meth:`LocalEngine.map` (``total`` is not needed: the items are listed), in tasks of a few
        points each; a task whose worker died twice gives each of its points a row that says so (KilledWorker).

        A task per point costs the scheduler (on the same cores, on a small machine) about as much as
        a short point: Dask's advice is tasks of 100 ms or more.  The points go in tasks of
        :func:`dask_task_sizes`.
        """
        from distributed import as_completed
        from distributed.client import FutureCancelledError

        items = list(items)
        futs = {}
        tag = uuid.uuid4().hex[:12]
        j = 0
        for size in dask_task_sizes(len(items), self.jobs):
            batch = items[j : j + size]
            j += size
            key = f"arfic-points-{batch[0][0]}-{tag}"
            fut = self.client.submit(
                run_points, batch, self.name, self.extensions, self.calibrations, pure=False, key=key
            )
            futs[fut] = [i for i, _, _ in batch]
        try:
            for f in as_completed(futs):
                try:
                    rows = list(f.result())
                except FutureCancelledError:
                    continue
                except Exception as e:  # KilledWorker: its worker died on every attempt
                    dead = {
                        "event": "worker_died",
                        "attempts": 2,
                        "error": f"{type(e).__name__}: {e}",
                        "worker_error": type(e).__name__,
                    }
                    rows = [(idx, dict(dead)) for idx in futs[f]]
                for idx, row in rows:
                    row.setdefault("attempts", 1)
                    row.setdefault("worker_error", "")
                    yield idx, row
        finally:
            self.client.cancel([f for f in futs if not f.done()])


DASK_POINTS_PER_TASK = 8


def dask_task_sizes(points: int, workers: int) -> list[int]:
    """The points of each Dask task, in the order submitted: up to :data:`DASK_POINTS_PER_TASK`, fewer when
    there are not 8 tasks per worker, and shrinking towards 1 over the last tasks (each at most half
    of what is left per worker: guided self-scheduling), so the workers end within about a point of
    each other rather than a whole task (tasks of 8 at 200 points on 2 workers: 13 on one, 12 on the other)."""
    w = max(1, workers)
    first = max(1, min(DASK_POINTS_PER_TASK, -(-points // (8 * w))))
    sizes, left = [], points
    while left > 0:
        sizes.append(max(1, min(first, -(-left // (2 * w)))))
        left -= sizes[-1]
    return sizes


def run_points(
    batch: Sequence[tuple[int, Mapping[str, Any], str | None]],
    name: str,
    extensions: Sequence[str] = (),
    calibrations: str | None = None,
) -> list[tuple[int, dict[str, Any]]]:
    """:func:`run_point` of each ``(index, data, timeseries)`` of ``batch`` (one Dask task), after
    importing ``extensions`` (a worker that joined after the warm-up has not) and sharing the
    machine's ``calibrations`` folder."""
    ensure_extensions(extensions)
    _share_calibrations(calibrations)
    return [(idx, run_point(data, name, ts)) for idx, data, ts in batch]
