"""The runtime against an in-process rig: bit-identical to simulation, no compilation in the loop,
sequence checks, injected faults, a rig that dies, malformed and non-finite measurements."""

import dataclasses
import json
import math
import struct
import zlib
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from numba.core import event

from arfic.rt import logring as lg
from arfic.rt import protocol as pr
from arfic.rt import runtime as rtm
from arfic.rt.rig import RigPlant, SimRig
from arfic.rt.runtime import ControlOptions, run_control
from arfic.rt.transport import FaultyLink, Faults, LoopbackLink, PacketTransport
from arfic.simulation.scenario import load_scenario

FIG09 = Path(__file__).resolve().parents[2] / "src/arfic/experiments/scenarios/fig09_arfic.toml"
URL = "udp://127.0.0.1:9"  # not contacted: the tests hand run_control their transport


def _scenario(tmp_path: Path, profile: str = "ideal") -> Path:
    p = tmp_path / f"fig09_{profile}.toml"
    p.write_text(FIG09.read_text() + f'\n[sensors]\nprofile = "{profile}"\n')
    return p


def _opts(scenario: Path, out: Path, duration: float, **kw) -> ControlOptions:
    return ControlOptions(scenario=scenario, rig=URL, out=out, duration=duration, no_rt=True, **kw)


def _transport(scenario: Path, n: int, *, link_wrap=None, **rig_kw):
    sc = load_scenario(scenario).resolve()
    rig = SimRig(RigPlant(sc, n), sc.dt, **rig_kw)
    link = LoopbackLink(rig)
    return PacketTransport(link_wrap(link) if link_wrap else link, describe="loopback"), rig, sc


def _log(out: Path) -> dict:
    if (out / "log.parquet").exists():
        t = pq.read_table(out / "log.parquet")
    else:
        t = pa.concat_tables([pq.read_table(p) for p in sorted((out / "log").glob("part-*.parquet"))])
    return {n: t.column(n).to_numpy() for n in t.column_names}


def _json(p: Path) -> dict:
    return json.loads(p.read_text())


class _CompileCounter(event.Listener):
    def __init__(self):
        self.n = 0

    def on_start(self, ev):
        self.n += 1

    def on_end(self, ev):
        pass


@pytest.fixture
def loop_compiles(monkeypatch):
    """Counts numba compilations inside control_loop only."""
    counter = _CompileCounter()
    inner = rtm.control_loop

    def counted(*a, **kw):
        with event.install_listener("numba:compile", counter):
            return inner(*a, **kw)

    monkeypatch.setattr(rtm, "control_loop", counted)
    return counter


@pytest.mark.parametrize("profile", ["ideal", "realistic"])
def test_closed_loop_is_bit_identical_to_run(tmp_path, profile, loop_compiles):
    scen = _scenario(tmp_path, profile)
    n = 400
    tr, rig, sc = _transport(scen, n)
    out = tmp_path / "out"
    assert run_control(_opts(scen, out, n * 1e-3, watchdog=100000), transport=tr, say=lambda s: None) == 0
    import dataclasses

    res, _ = dataclasses.replace(sc, duration=n * sc.dt).run()
    log = _log(out)
    used = log["seq"] >= 0  # a late (not real-time) loop may also log periods without a measurement
    assert np.array_equal(log["seq"][used], np.arange(n))
    np.testing.assert_array_equal(log["u"][used], res["u"])
    np.testing.assert_array_equal(log["x_p"][used], res["meas_x_p"])
    np.testing.assert_array_equal(log["theta1"][used], res["theta1"])
    assert loop_compiles.n == 0
    man = _json(out / "manifest.json")
    assert man["status"] == "complete" and not (out / "log").exists()
    assert {f["path"] for f in man["files"]} == {"log.parquet", "timing.json", "metrics.json"}
    timing = _json(out / "timing.json")
    assert timing["periods"] >= n and timing["lost"] == 0 and timing["dropped"] == 0
    for key in ("lateness_us", "rtt_us"):
        assert set(timing[key]) == {"p50", "p99", "p999", "max"}
    for key in ("misses", "overruns", "late_commands", "fifo", "affinity", "mlock"):
        assert key in timing
    meta = pq.read_schema(out / "log.parquet")
    assert meta.field("u").metadata[b"unit"] == b"V" and json.loads(meta.metadata[b"arfic"])["command"] == "control"
    m = _json(out / "metrics.json")
    assert m["rms_velocity_error"] is not None and m["F_Ln_calibrated_in_simulation"] > 0


def test_compilation_is_frozen_in_the_loop(fig09_resolved):
    """After warm-up the loop's functions cannot compile: a new argument type raises at once."""
    ctrl = fig09_resolved.make_controller()
    comp = rtm.Compiled(ctrl, fig09_resolved.reference)
    comp.warm()
    ro = np.zeros(6)
    ro.flags.writeable = False  # what np.frombuffer of a packet gives
    rtm.freeze_compilation(comp.dispatchers(), True)
    try:
        with pytest.raises(TypeError):
            comp.kernel(ctrl.params, ctrl.state, ctrl.fuzzy, ro, comp.R, comp.diag)
        comp.kernel(ctrl.params, ctrl.state.copy(), ctrl.fuzzy, comp.meas, comp.R, comp.diag.copy())
    finally:
        rtm.freeze_compilation(comp.dispatchers(), False)


def test_controller_step_copies_read_only_and_strided_inputs(fig09_resolved):
    """Controller.step with np.frombuffer or strided arrays reuses the compiled kernel (no new compile)."""
    ctrl = fig09_resolved.make_controller()
    ctrl.step(np.zeros(6), np.zeros(3))
    counter = _CompileCounter()
    buf = struct.pack("<6d", 0.0, 0.0, 0.02, 3e6, 1e6, 1.8e4)
    with event.install_listener("numba:compile", counter):
        u1 = ctrl.step(np.frombuffer(buf), np.frombuffer(struct.pack("<3d", 0.02, 0, 0)))
        u2 = ctrl.step(np.zeros(12)[::2], np.zeros(6)[::2])
    assert counter.n == 0 and math.isfinite(u1) and math.isfinite(u2)


def test_injected_faults_are_counted_never_fatal(tmp_path, loop_compiles):
    scen = _scenario(tmp_path)
    n = 800
    faults = Faults(drop=0.02, delay=0.02, duplicate=0.05, reorder=0.05, corrupt=0.02, delay_s=3e-4)
    tr, rig, sc = _transport(scen, n, link_wrap=lambda l: FaultyLink(l, recv=faults, seed=3), lockstep=False)
    out = tmp_path / "out"
    code = run_control(_opts(scen, out, n * 1e-3, watchdog=1000), transport=tr, say=lambda s: None)
    assert code in (0, 1)
    t = _json(out / "timing.json")
    inj = tr.link.injected
    assert inj["corrupt"] > 0 and inj["drop"] > 0 and inj["duplicate"] > 0 and inj["reorder"] > 0
    assert t["malformed_by_reason"].get("crc", 0) >= 1
    assert t["dropped"] >= 1 and t["lost"] >= 1
    log = _log(out)
    sent = log["u"][log["seq"] >= 0]
    assert np.all(np.isfinite(sent))
    assert [u for _, u in rig.commands] == list(sent)  # one finite command per measurement used, all on the wire
    assert np.all(np.diff(log["seq"][log["seq"] >= 0]) > 0)  # only ever newer measurements used
    assert loop_compiles.n == 0


def test_rig_killed_mid_run_safe_output_within_watchdog(tmp_path):
    scen = _scenario(tmp_path)
    tr, rig, sc = _transport(scen, 2000, kill_after=150, lockstep=False)
    out = tmp_path / "out"
    code = run_control(_opts(scen, out, 2.0, watchdog=20), transport=tr, say=lambda s: None)
    assert code == 1
    log = _log(out)  # the parts, whole
    assert _json(out / "manifest.json")["status"] == "incomplete"
    used = log["seq"] >= 0
    seqs = log["seq"][used]  # a late loop (no real-time here) may use the newest of several
    assert seqs[-1] == 149 and np.all(np.diff(seqs) > 0)
    last = len(log["u"]) - 1
    assert log["flags"][last] & lg.F_SAFE and log["u"][last] == 0.0
    assert last - np.flatnonzero(used)[-1] <= 21  # the safe output within the watchdog's 20 periods
    assert _json(out / "timing.json")["end"] == "watchdog"


class _Link:
    """A link wrapped around the real one: ``tamper(buf, n, seq)`` sees each measurement on the way in
    and may change it or queue packets for the next reads; what the controller sends is kept."""

    def __init__(self, inner):
        self.inner = inner
        self.queue = []
        self.sent = []

    def send(self, data):
        self.sent.append(bytes(data))
        self.inner.send(data)

    def recv_into(self, buf, deadline):
        if self.queue:
            d = self.queue.pop(0)
            buf[: len(d)] = d
            return len(d)
        n = self.inner.recv_into(buf, deadline)
        if n == pr.SIZES[pr.MEAS]:
            self.tamper(buf, n, struct.unpack_from("<I", buf, 8)[0])
        return n

    def close(self):
        self.inner.close()


class _Tamper(_Link):
    """A link that corrupts chosen measurements on the way in (with a valid CRC) and adds garbage."""

    def __init__(self, inner, nan_at: int):
        super().__init__(inner)
        self.nan_at = nan_at

    def tamper(self, buf, n, seq):
        if seq == self.nan_at:
            struct.pack_into("<d", buf, pr.MEAS_SIGNALS_OFFSET + 8, math.nan)
            struct.pack_into("<I", buf, n - 4, zlib.crc32(bytes(buf[: n - 4])))
        if seq % 10 == 5:  # garbage after it: short, long, another version, NaN in a HELLO
            good = bytes(buf[:n])
            self.queue += [good[:40], good + b"\0" * 8, good[:4] + b"\x07\x00" + good[6:], b"\xff" * 88]


def test_malformed_and_nonfinite_measurements(tmp_path):
    scen = _scenario(tmp_path)
    holder = {}

    def wrap(link):
        holder["t"] = _Tamper(link, nan_at=120)
        return holder["t"]

    tr, rig, sc = _transport(scen, 300, link_wrap=wrap)
    out = tmp_path / "out"
    code = run_control(_opts(scen, out, 0.3, watchdog=100000), transport=tr, say=lambda s: None)
    assert code == 1  # the controller latched its fault
    t = _json(out / "timing.json")
    assert t["nonfinite_measurements"] == 1 and t["fault"] is True
    assert t["malformed"] == 4 * 30
    assert set(t["malformed_by_reason"]) <= {"size", "version", "magic", "crc"}
    cmds = [pr.decode(d)[1] for d in holder["t"].sent if pr.peek(d)[1] == pr.CMD]
    assert all(math.isfinite(c.u) for c in cmds)
    assert all(c.u == 0.0 and c.flags & pr.CF_FAULT for c in cmds if c.seq >= 120)
    log = _log(out)
    row = np.flatnonzero(log["seq"] == 120)[0]
    assert log["flags"][row] & lg.F_NONFINITE and log["flags"][row] & lg.F_FAULT


class _FromTheFuture(_Link):
    """A link that slips in, after measurement ``at``, a valid measurement numbered ``seq`` (CRC correct)."""

    def __init__(self, inner, at: int, seq: int):
        super().__init__(inner)
        self.at, self.seq = at, seq

    def tamper(self, buf, n, seq):
        if seq == self.at:
            self.queue.append(pr.encode(pr.MEAS, self.seq, *pr.decode(buf, n)[1][1:]))


@pytest.mark.parametrize("seq", [10**9, 1300, 600])
def test_a_measurement_numbered_beyond_the_rigs_clock_is_dropped(tmp_path, seq):
    """One bogus sequence number (1e9, 1.2 s or 0.5 s ahead) is refused, not adopted: it neither ends the
    session early nor silences it, and the period it came in is flagged.  (Fewer than some tens of periods
    ahead cannot be told from a lockstep loop's lag on a loaded machine: not tested here.)"""
    scen = _scenario(tmp_path)
    tr, rig, sc = _transport(scen, 300, link_wrap=lambda l: _FromTheFuture(l, at=100, seq=seq))
    out = tmp_path / "out"
    code = run_control(_opts(scen, out, 0.3, watchdog=100000), transport=tr, say=lambda s: None)
    t = _json(out / "timing.json")
    assert code == 0 and t["end"] == "duration" and t["future_measurements"] == 1
    assert t["lost"] == 0 and t["dropped"] == 0
    log = _log(out)
    seqs = log["seq"][log["seq"] >= 0]
    assert np.array_equal(seqs, np.arange(300))  # every real measurement used, the bogus one never
    flagged = np.flatnonzero(log["flags"].astype(int) & lg.F_FUTURE)
    assert len(flagged) == 1 and log["seq"][flagged[0]] in (100, 101)  # the period it came in


class _Renumber(_Link):
    """Every measurement from ``at`` on renumbered ``by`` ahead, status bits ``status`` added (CRC correct)."""

    def __init__(self, inner, at: int, by: int = 0, status: int = 0, once: bool = False):
        super().__init__(inner)
        self.at, self.by, self.status, self.once = at, by, status, once

    def tamper(self, buf, n, seq):
        if seq >= self.at and not (self.once and seq > self.at):
            f = pr.decode(buf, n)[1]
            d = pr.encode(pr.MEAS, seq + self.by, f.status | self.status, *f[2:])
            buf[:n] = d


def _ends_by_the_watchdog_row_by_row(out: Path, last_used: int, watchdog: int) -> dict:
    """The log after the last measurement used: one empty row per period by the loop's clock, then the safe one.

    ``last_used``: the last measurement the rig made usable; a stall of this (shared, not real-time) machine
    as long as the watchdog may trip it earlier, by the same rules.
    """
    log = _log(out)
    used = np.flatnonzero(log["seq"] >= 0)
    assert log["seq"][used[-1]] <= last_used
    gap = np.arange(used[-1] + 1, len(log["seq"]) - 1)
    assert 1 <= len(gap) <= watchdog
    assert np.all(log["flags"][gap].astype(int) & lg.F_NO_MEAS)
    np.testing.assert_allclose(np.diff(log["deadline"][gap]), 1e-3, atol=1e-9)  # s: one row per period
    assert log["deadline"][gap[0]] - log["deadline"][used[-1]] == pytest.approx(1e-3, abs=5e-5)  # after a nudge
    assert log["flags"][-1].astype(int) & lg.F_SAFE and log["u"][-1] == 0.0
    # the watchdog's periods in a row, or (the loop itself stalled: fewer rows) as many periods by its clock
    since = log["deadline"][-1] - log["deadline"][used[-1]]  # s (the safe row's is the time it was sent)
    assert len(gap) == watchdog or since >= (watchdog + 1) * 1e-3 - 5e-5
    t = _json(out / "timing.json")
    assert t["end"] == "watchdog" and t["empty_periods"] == len(gap)
    return {"log": log, "timing": t}


def test_a_rig_whose_numbering_jumps_ahead_is_refused_and_trips_the_watchdog(tmp_path):
    """A rig numbering 500 ahead from measurement 100 on: each is refused, the loop sees silence, its watchdog
    trips after 20 periods by its own clock, every one logged; the safe output goes out (exit 1)."""
    scen = _scenario(tmp_path)
    tr, rig, sc = _transport(scen, 300, link_wrap=lambda l: _Renumber(l, at=100, by=500))
    out = tmp_path / "out"
    assert run_control(_opts(scen, out, 0.3, watchdog=60), transport=tr, say=lambda s: None) == 1
    r = _ends_by_the_watchdog_row_by_row(out, 99, 60)
    assert r["timing"]["future_measurements"] >= 1
    assert r["log"]["flags"][np.flatnonzero(r["log"]["seq"] == 99)[0] + 1].astype(int) & lg.F_FUTURE
    assert all(seq <= 99 for seq, _ in rig.commands if _ != 0.0)  # no command answered a refused measurement


def test_silence_trips_the_watchdog_period_by_period(tmp_path):
    """A rig that stops sending after measurement 120 (silence of any cause)."""
    scen = _scenario(tmp_path)
    tr, rig, sc = _transport(scen, 2000, kill_after=121, lockstep=False)
    out = tmp_path / "out"
    assert run_control(_opts(scen, out, 2.0, watchdog=15), transport=tr, say=lambda s: None) == 1
    _ends_by_the_watchdog_row_by_row(out, 120, 15)
    regular, safe = rig.commands[:-4], rig.commands[-4:]  # on the watchdog: u_safe for the periods the rig may be in
    assert len(regular) <= 121 and all(u == 0.0 for _, u in safe)


def test_an_early_last_measurement_is_refused(tmp_path):
    """ST_LAST at measurement 150 of a 300-period session: refused (counted, flagged), not a success."""
    scen = _scenario(tmp_path)
    tr, rig, sc = _transport(scen, 300, link_wrap=lambda l: _Renumber(l, at=150, status=pr.ST_LAST, once=True))
    out = tmp_path / "out"
    assert run_control(_opts(scen, out, 0.3, watchdog=60), transport=tr, say=lambda s: None) == 1
    r = _ends_by_the_watchdog_row_by_row(out, 149, 60)  # the lockstep rig waits for command 150, which never comes
    assert r["timing"]["early_last_refused"] == 1
    assert _json(out / "manifest.json")["status"] == "incomplete"


class _TimedRig:
    """Measurement k at T0 + k·T of a constant state, the first ``lost`` of them lost on the way."""

    def __init__(self, n: int, lost: int, T: float = 1e-3):
        from collections import Counter

        self.n, self.k, self.T = n, lost, T
        self.stats, self.bye = Counter(), None

    def open(self, period_s, timeout):
        from arfic.rt.transport import RigInfo

        return RigInfo(period_s=self.T, periods=self.n, scenario="", rig_version=pr.VERSION)

    def start(self):
        from arfic.rt.transport import clock

        self.T0 = clock() + 0.02

    def recv_measurement(self, deadline):
        from arfic.rt.transport import clock

        while True:
            if self.k <= self.n and clock() >= self.T0 + self.k * self.T:
                k, self.k = self.k, self.k + 1
                return pr.Measurement(
                    k, pr.ST_LAST if k == self.n else 0, k * self.T, 0.1, 0.02, 5e6, 4e6, 1.6e4, 0.0, k - 1, 0, 0
                )
            if clock() >= deadline:
                return None

    def send_command(self, seq, t, u, flags):
        pass

    def close(self, reason=0):
        pass


def test_the_clock_is_anchored_on_the_first_measurements_own_number(tmp_path):
    """Measurement 0 lost: measurement 1's arrival is its own deadline plus the guard, not measurement 0's
    (which put every deadline one period late: the first ~50 commands missed the rig's half period)."""
    scen = _scenario(tmp_path)
    out = tmp_path / "out"
    # SCHED_FIFO where granted: the fake rig paces by the wall clock, so on a loaded machine a loop
    # without it misses half its periods and the session ends degraded, which is not what this tests
    opts = dataclasses.replace(_opts(scen, out, 0.1, watchdog=1000), no_rt=False)
    assert run_control(opts, transport=_TimedRig(100, lost=1), say=lambda s: None) == 0
    log = _log(out)
    first = np.flatnonzero(log["seq"] >= 0)[0]
    assert log["seq"][first] == 1 and log["deadline"][first] == pytest.approx(1e-3, abs=1e-12)
    assert log["arrival"][first] == pytest.approx(opts.guard_s, abs=1e-9)  # s


def test_a_session_of_no_whole_number_of_periods_is_refused_by_control_and_rig(tmp_path):
    from arfic.rt.rig import run_rig

    sc = _scenario(tmp_path)
    with pytest.raises(
        rtm.Refusal,
        match=r"^--duration 2.0005 s: must be a whole number of control periods of "
        r"0.001 s, e.g. 2 s or 2.001 s$",
    ):
        rtm.check_options(_opts(sc, tmp_path / "out", 2.0005))
    with pytest.raises(rtm.Refusal, match=r"^--duration 2.0005 s: must be a whole number"):
        run_rig(str(sc), "127.0.0.1:0", duration=2.0005, no_rt=True)
    assert rtm.check_options(_opts(sc, tmp_path / "out", 0.3)).dt == 1e-3  # a decimal duration passes


def test_insecure_is_a_warning_recorded_in_timing_and_manifest(tmp_path, capsys):
    scen = _scenario(tmp_path)
    remote = "udp://192.0.2.7:9"  # TEST-NET-1: never contacted, the tests hand run_control their transport
    with pytest.raises(rtm.Refusal, match="not a loopback address.*--key FILE.*--insecure"):
        rtm.check_options(ControlOptions(scenario=scen, rig=remote, out=tmp_path / "o0", duration=0.1, no_rt=True))
    tr, rig, sc = _transport(scen, 100)
    out = tmp_path / "out"
    o = ControlOptions(scenario=scen, rig=remote, out=out, duration=0.1, no_rt=True, watchdog=100000, insecure=True)
    assert run_control(o, transport=tr, say=lambda s: None) == 0
    err = capsys.readouterr().err
    assert "arfic: warning: --insecure: the session with udp://192.0.2.7:9 is not authenticated" in err
    t, man = _json(out / "timing.json"), _json(out / "manifest.json")
    assert t["insecure"] is True and t["authenticated"] is False
    assert man["insecure"] is True and man["authenticated"] is False
