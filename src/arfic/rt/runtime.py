"""``arfic control``: the scenario's controller at its control rate against a rig.

Order of work (everything that can be refused is refused first, exit 2):

1. the rig URL, the options, the scenario and ``--out``;
2. the handshake (protocol version, control period) within ``--connect-timeout``;
3. ``F_Ln = "calibrate"`` calibrated in simulation (said so), the controller
   built, every compiled function called once with the exact argument types of
   the loop, then compilation disabled for the loop (a new type would raise,
   never compile for seconds while the valve holds its last command);
4. the log writer process, then real-time set-up (SCHED_FIFO, CPU affinity,
   mlockall unless ``--no-rt``; a refusal is recorded and the loop runs degraded);
5. the loop, garbage collection frozen, one measurement per period:

   * absolute deadlines ``D_j = anchor + j·T``, the anchor set by the arrival of
     the first measurement (minus a guard, and its number of periods) and nudged towards later arrivals, so the
     loop is paced by the rig and checks itself against its own clock;
   * wait: sleep until ``spin`` before ``D_j``, then spin; wake-up lateness
     ``= woken − D_j``; then receive until ``D_{j+1}``;
   * sequence checks: packets with a sequence number not above the last one
     used (stale, duplicate, out of order) are dropped, of several queued the
     newest is used; skipped numbers count as lost; a number more than
     :data:`FUTURE_PERIODS` ahead of the loop's clock, or ``ST_LAST`` before the
     agreed length, is refused and counted;
   * the controller's compiled step, the command sent, the period's row
     written to the shared-memory log ring;
   * watchdog: ``watchdog`` periods in a row without a timely measurement, or
     ``watchdog + 1`` periods by the loop's own clock since the last one used →
     the safe output is sent, and the run stops (exit 1);

6. ``timing.json``, ``metrics.json``, ``log.parquet`` (a clean end only), and
   ``manifest.json`` last.
"""

from __future__ import annotations

import gc
import math
import os
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from arfic.control.base import CTRL_P, CTRL_S, N_MEAS, N_REF, diagnostics_of
from arfic.core.errors import ConfigError, message
from arfic.rt import logring as lg
from arfic.rt import protocol as pr
from arfic.rt.osrt import default_cpu, not_requested, release_realtime, setup_realtime
from arfic.rt.transport import (
    FaultyLink,
    Faults,
    HandshakeError,
    LinkError,
    PacketTransport,
    UDPLink,
    clock,
    parse_url,
)

MISS_S = 100e-6
#: A measurement numbered more than this many periods ahead of the period of its arrival by the loop's own
#: clock is refused, never adopted (``future_measurements``, flag F_FUTURE): the rig cannot be ahead of it.
FUTURE_PERIODS = 10
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}


class Refusal(Exception):
    """Bad input, refused before any work: exit 2, one line."""


@dataclass
class ControlOptions:
    scenario: Path
    rig: str
    out: Path
    duration: float | None = None
    connect_timeout: float = 5.0
    no_rt: bool = False
    watchdog: int = 20
    cpu: int | None = None
    faults: str | None = None
    force: bool = False
    spin_s: float = 3.0e-4
    guard_s: float = 5.0e-5
    key: Path | None = None
    insecure: bool = False
    argv: list = field(default_factory=list)


def load_key_option(path) -> bytes | None:
    """``--key FILE``: the key, or None without the option.  Raises Refusal (a file others may read, ...)."""
    if path is None:
        return None
    from arfic.rt.auth import KeyFileError, read_key

    try:
        return read_key(Path(path))
    except KeyFileError as e:
        raise Refusal(f"--key {e}") from None


def _percentiles(x_s: np.ndarray) -> dict:
    x = x_s[np.isfinite(x_s)] * 1e6
    if not x.size:
        return {"p50": None, "p99": None, "p999": None, "max": None}
    p = np.percentile(x, [50, 99, 99.9])
    return {"p50": float(p[0]), "p99": float(p[1]), "p999": float(p[2]), "max": float(x.max())}


def check_options(o: ControlOptions):
    """Everything checkable without the rig; returns the parsed scenario.  Raises Refusal."""
    from arfic.simulation.scenario import load_scenario

    from arfic.rt.transport import is_loopback

    try:
        host, _ = parse_url(o.rig)
    except ValueError as e:
        raise Refusal(f"--rig {e}") from None
    load_key_option(o.key)
    if o.key is None and not o.insecure and not is_loopback(host):
        raise Refusal(
            f"--rig {o.rig}: {host} is not a loopback address; a rig on another host needs --key FILE "
            f"(the rig's key), or --insecure to drive it unauthenticated"
        )
    if not (math.isfinite(o.connect_timeout) and o.connect_timeout > 0):
        raise Refusal(f"--connect-timeout {o.connect_timeout!r} s: must be a finite number > 0")
    if o.duration is not None and not (math.isfinite(o.duration) and o.duration > 0):
        raise Refusal(f"--duration {o.duration!r} s: must be a finite number > 0")
    if not 1 <= o.watchdog <= 100000:
        raise Refusal(f"--watchdog {o.watchdog!r} periods: must be an integer in [1, 100000]")
    if o.cpu is not None and o.cpu not in os.sched_getaffinity(0):
        raise Refusal(f"--cpu {o.cpu}: must be one of the CPUs this process may use {sorted(os.sched_getaffinity(0))}")
    if o.faults:
        try:
            Faults.parse(o.faults)
        except ValueError as e:
            raise Refusal(f"--faults {e}") from None
    try:
        sc = load_scenario(o.scenario)
    except ConfigError as e:
        raise Refusal(f"{o.scenario}: {e}") from None
    if o.duration is not None:
        from arfic.simulation.simulate import whole_periods

        try:
            whole_periods("--duration", o.duration, sc.dt)
        except ConfigError as e:
            raise Refusal(f"--duration {o.duration!r} s: must be {e.allowed}") from None
    _check_out(o.out, o.force)
    return sc


def _check_out(out: Path, force: bool) -> None:
    """``--out``: created, or an earlier ``arfic control`` folder (replaced), else needs --force."""
    if out.exists() and not out.is_dir():
        raise Refusal(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        from arfic.io import read_manifest

        m = read_manifest(out)
        if m is None or m.get("command") != "control":
            what = (
                "a folder that arfic did not write" if m is None else f"a folder written by `arfic {m.get('command')}`"
            )
            raise Refusal(f"--out {out}: {what}; choose another folder or pass --force to replace it")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise Refusal(f"--out {out}: cannot create the folder ({e.strerror})") from None
    if not os.access(out, os.W_OK):
        raise Refusal(f"--out {out}: the folder is not writable")


def _clear_out(out: Path) -> None:
    for p in out.iterdir():
        if p.is_dir():
            shutil.rmtree(p)
        else:
            p.unlink()


class Compiled:
    """The controller's compiled step and the reference, warmed for the loop's exact types."""

    def __init__(self, ctrl, reference) -> None:
        from arfic.control.shell import step_for
        from arfic.simulation.references import reference_eval

        self.kernel, self.ref_eval = step_for(type(ctrl).kernel), reference_eval
        self.ctrl = ctrl
        self.ref = reference.pack()
        self.meas = np.zeros(N_MEAS)
        self.R = np.zeros(N_REF)
        self.diag = ctrl.diag

    def warm(self) -> None:
        """One call of each with the loop's argument types; the controller state is untouched."""
        c = self.ctrl
        self.ref_eval(self.ref, 0.0, self.R.copy())
        self.kernel(c.params, c.state.copy(), c.fuzzy, self.meas.copy(), self.R.copy(), self.diag.copy())

    def dispatchers(self):
        return (self.kernel, self.ref_eval)


def freeze_compilation(dispatchers, frozen: bool) -> None:
    """Forbid (or allow again) numba compiling a new specialisation of these functions."""
    for d in dispatchers:
        d.disable_compile(frozen)


#: A session that reached its end (the rig's agreed length: ``done``, or --duration: ``duration``) is a
#: success only within these limits, as fractions of its periods: rows that used a measurement at least;
#: measurements lost, commands the rig reported late and periods of the rig's watchdog (valve centred)
#: at most.  Otherwise its end is ``degraded``: exit 1, one line naming the first limit exceeded.
DONE_LIMITS = {"used": 0.9, "lost": 0.1, "late_commands": 0.1, "rig_watchdog": 0.02}
_LIMIT_LABELS = {
    "lost": "measurements lost",
    "late_commands": "commands late at the rig",
    "rig_watchdog": "periods of the rig's watchdog",
}


def degraded(res: "LoopResult", n: int) -> str | None:
    """Why a session that reached its end after ``n`` periods is not a success (:data:`DONE_LIMITS`), else None."""
    lim = DONE_LIMITS
    if res.used < lim["used"] * n:
        return f"only {res.used} of {n} periods used a measurement (at least {lim['used']:.0%} needed)"
    for what, got in (("lost", res.lost), ("late_commands", res.rig_late_commands), ("rig_watchdog", res.rig_watchdog)):
        if got > lim[what] * n:
            return f"{got} {_LIMIT_LABELS[what]} in {n} periods (at most {lim[what]:.0%} allowed)"
    return None


@dataclass
class LoopResult:
    reason: str = "done"  # done | degraded | duration | watchdog | rig_stopped | event | signal | no_start
    periods: int = 0
    used: int = 0
    lost: int = 0
    dropped: int = 0
    future: int = 0
    early_last: int = 0
    late_measurements: int = 0
    empty_periods: int = 0
    nonfinite: int = 0
    rig_late_commands: int = 0
    rig_watchdog: int = 0
    rig_rejected: int = 0
    resent_commands: int = 0  # commands sent again for a measurement the rig resent (lockstep)
    last_seq: int = -1
    signal: int | None = None
    message: str = ""


def control_loop(
    tr,
    comp: Compiled,
    dt: float,
    n_max: int,
    ring: lg.LogRing,
    *,
    watchdog: int,
    spin_s: float,
    guard_s: float,
    stop: list,
    start_timeout: float = 2.0,
    n_agreed: int = 0,
) -> LoopResult:
    """The real-time loop (see the module docstring).  ``stop[0]`` set by a signal handler ends it.

    ``n_agreed``: the session's length agreed in the handshake; a measurement marked ``ST_LAST`` (without
    ``ST_EVENT``) numbered otherwise is refused (0: none agreed, every such one is refused).
    """
    res = LoopResult()
    T = dt
    half = 0.5 * T
    kern, ref_eval = comp.kernel, comp.ref_eval
    params, state, fuzzy, diag = comp.ctrl.params, comp.ctrl.state, comp.ctrl.fuzzy, comp.diag
    u_safe = float(params[CTRL_P.u_safe])
    meas, R, ref = comp.meas, comp.R, comp.ref
    recv, send = tr.recv_measurement, tr.send_command
    rows, header, cap = ring.rows, ring.header, ring.capacity
    isfinite = math.isfinite
    C_RTT = lg.C["rtt"]
    # the ring's columns (lg.log_columns): TIMING first (row[0] … row[6]), then these
    C_MEAS, C_REF, C_U, C_UA, C_FLAGS, C_DIAG = (lg.C[n] for n in ("t", "xd_dot", "u", "u_applied", "flags", "xs_dot"))
    ST_LAST, ST_HELD, ST_WD, ST_EVENT, ST_RESENT = pr.ST_LAST, pr.ST_HELD, pr.ST_WATCHDOG, pr.ST_EVENT, pr.ST_RESENT
    t_arr = 0.0
    nan = math.nan
    ahead = FUTURE_PERIODS

    tr.start()
    t_start = clock()
    t_give_up = t_start + start_timeout
    m0 = None
    while clock() < t_give_up and tr.bye is None:  # spin: measurement 0's arrival sets the anchor
        m = recv(0.0)
        if m is None:
            continue
        if m.seq > (clock() - t_start) / T + ahead:  # the rig cannot be ahead of our START
            res.future += 1
        elif m.status & ST_LAST and not m.status & ST_EVENT and m.seq != n_agreed:
            res.early_last += 1
        else:
            m0 = m
            break
    if m0 is None:
        res.reason = "no_start"
        res.message = "the rig accepted the handshake but sent no measurement"
        return res
    t_arr = clock()
    # the deadline of measurement 0 (lost, if the first to arrive is a later one); that of k is anchor + k·T
    anchor = anchor0 = t_arr - guard_s - m0.seq * T
    sleep = time.sleep
    j = 0  # periods (log rows)
    last_seq = -1  # the last measurement used
    expect = 0  # the measurement due next
    last_cmd_seq, last_cmd_row, last_cf = -1, -1, 0
    u = u_safe
    bad_in_row = 0
    t_heard = t_arr  # when the last measurement used came: the watchdog also counts silence by the clock
    wd_s = (watchdog + 1) * T
    first = m0
    while True:
        if stop[0]:
            res.reason, res.signal = "signal", stop[0]
            break
        D = anchor + expect * T
        window_end = D + T
        best = first
        first = None
        lateness = 0.0
        early = True
        dropped = 0
        flags = 0
        if best is None:
            rem = D - spin_s - clock()
            if rem > 0:
                sleep(rem)
            now = clock()
            early = now < D
            noted = not early
            if not early:
                lateness = now - D
                if window_end <= now:  # a period behind: an empty row still waits one period (rows follow the clock)
                    window_end = now + T
            while True:  # spin on the transport until a new measurement or the window's end
                m = recv(0.0)
                if m is not None:
                    t_arr = clock()
                    horizon = (t_arr - anchor) / T + ahead
                    while m is not None:  # drain: keep the newest above the last used
                        if m.seq > horizon:
                            res.future += 1
                            flags |= lg.F_FUTURE
                        elif m.status & ST_LAST and not m.status & ST_EVENT and m.seq != n_agreed:
                            res.early_last += 1
                            flags |= lg.F_EARLY_LAST
                        elif m.status & ST_RESENT and m.seq == last_cmd_seq >= 0:  # our command was lost
                            send(last_cmd_seq, m.t, u, last_cf)
                            res.resent_commands += 1
                        elif m.seq <= last_seq or (best is not None and m.seq <= best.seq):
                            dropped += 1
                        else:
                            if best is not None:
                                dropped += 1
                            best = m
                        m = recv(0.0)
                    if best is not None:
                        break
                now = clock()
                if not noted and now >= D:
                    lateness = now - D
                    noted = True
                if now >= window_end or tr.bye is not None:
                    break
        res.dropped += dropped
        if lateness > MISS_S:
            flags |= lg.F_MISS
        if lateness > T:
            flags |= lg.F_OVERRUN
        r = j % cap
        row = rows[r]
        if best is None:
            res.empty_periods += 1
            bad_in_row += 1
            flags |= lg.F_NO_MEAS
            row[:] = nan
            row[0], row[2], row[3], row[C_FLAGS] = j, (anchor - anchor0) + expect * T, lateness, flags
            header[0] = j + 1
            j += 1
            expect += 1
            if tr.bye is not None:
                res.reason = "rig_stopped"
                res.message = f"the rig ended the session: {pr.BYE_REASONS.get(tr.bye, tr.bye)}"
                break
            if bad_in_row >= watchdog or clock() - t_heard >= wd_s:
                res.reason = "watchdog"
                break
            continue
        seq = best.seq
        expect = seq + 1
        D = anchor + seq * T
        if seq > last_seq + 1:
            res.lost += seq - last_seq - 1
        last_seq = seq
        st = best.status
        if best.applied_seq == last_cmd_seq and last_cmd_seq >= 0:
            rows[last_cmd_row, C_RTT] = best.rtt_ns * 1e-9
        res.rig_late_commands = best.late_commands
        res.rig_rejected = best.rejected
        if st & ST_HELD:
            flags |= lg.F_RIG_HELD
        if st & ST_WD:
            flags |= lg.F_RIG_WATCHDOG
            res.rig_watchdog += 1
        arrival = t_arr - D
        if st & ST_LAST:
            res.reason = "event" if st & pr.ST_EVENT else "done"
            break
        late = arrival > half
        if late:
            flags |= lg.F_LATE_MEAS
            res.late_measurements += 1
            bad_in_row += 1
        else:
            bad_in_row = 0
        t_heard = t_arr
        meas[0], meas[1], meas[2], meas[3], meas[4], meas[5] = best.t, best.x_p, best.v, best.P1, best.P2, best.F_L
        if not (
            isfinite(best.t)
            and isfinite(best.x_p)
            and isfinite(best.v)
            and isfinite(best.P1)
            and isfinite(best.P2)
            and isfinite(best.F_L)
        ):
            flags |= lg.F_NONFINITE
            res.nonfinite += 1
        ref_eval(ref, seq * T, R)
        u = kern(params, state, fuzzy, meas, R, diag)
        if not isfinite(u):  # the kernel never returns one; a command on the wire is always a number
            u = u_safe
        if state[CTRL_S.fault] != 0.0:
            flags |= lg.F_FAULT
        last_cf = pr.CF_FAULT if flags & lg.F_FAULT else 0
        send(seq, best.t, u, last_cf)
        t_sent = clock()
        res.used += 1
        row[0], row[1], row[2], row[3], row[4], row[5], row[6] = (
            j,
            seq,
            (anchor - anchor0) + seq * T,  # D less anchor0, without the rounding of the clock's seconds since boot
            lateness,
            arrival,
            t_sent - t_arr,
            nan,
        )
        row[C_MEAS:C_REF] = meas
        row[C_REF:C_U] = R
        row[C_U], row[C_UA], row[C_FLAGS] = u, best.u_applied, flags
        row[C_DIAG:] = diag  # DIAG and the controller kind's own diagnostics
        last_cmd_seq, last_cmd_row = seq, r
        header[0] = j + 1
        j += 1
        if bad_in_row >= watchdog or clock() - t_heard >= wd_s:
            res.reason = "watchdog"
            break
        if seq + 1 >= n_max:  # the last measurement of --duration (a silent rig ends by the watchdog)
            res.reason = "duration"
            break
        # Follow the rig's clock: nudge the anchor towards arrivals one guard after their deadline
        # (only from arrivals the loop was already waiting for, whose times are exact).
        if early and -spin_s < arrival < half:
            anchor += (arrival - guard_s) * (1.0 / 64.0)
    res.periods = j
    res.last_seq = last_seq
    if res.reason in ("done", "duration"):
        why = degraded(res, n_agreed if res.reason == "done" else n_max)
        if why:
            res.message = f"the session reached its end degraded ({res.reason}): {why}"
            res.reason = "degraded"
    if res.reason in ("watchdog", "signal"):
        # The safe output, for the periods the rig may be in now (it applies the one matching its own).
        k_est = last_seq + 1 + int(max(0.0, clock() - t_arr) / T)
        for k in range(max(k_est - 1, 0), k_est + 3):
            send(k, k * T, u_safe, pr.CF_SAFE)
        row = rows[j % cap]
        row[:] = nan
        row[0], row[2], row[3], row[C_U] = j, clock() - anchor0, 0.0, u_safe
        row[C_FLAGS] = lg.F_SAFE | (lg.F_FAULT if state[CTRL_S.fault] != 0.0 else 0)
        header[0] = j + 1
    return res


def _write_json(path: Path, data) -> None:
    from arfic.io.files import write_json

    write_json(path, data)


def _read_log(folder: Path, columns: tuple[tuple[str, str], ...] = lg.COLUMNS) -> dict[str, np.ndarray]:
    """The closed part files of a log folder as columns (in period order)."""
    from arfic.io import read_parts

    t = read_parts(folder) if folder.is_dir() else None
    if t is None or not t.columns:
        return {name: np.empty(0) for name, _ in columns}
    return t.columns


def log_metrics(cols: dict[str, np.ndarray], sc) -> dict:
    """The metrics of ``arfic run`` from the periods with a measurement (measured v and F_L: a rig has no truth)."""
    from arfic.simulation.metrics import compute_metrics
    from arfic.simulation.result import SimulationResult

    ok = (cols["seq"] >= 0) & np.isfinite(cols["u"])
    if not np.any(ok):
        return {"scenario": sc.name, "controller": sc.controller_kind, "signals": "measured", "periods_used": 0}
    sig = {"t": cols["t"][ok], "v": cols["v"][ok], "F_L": cols["F_L"][ok], "u": cols["u"][ok]}
    for n in ("xs_dot", "xd_dot", "theta1", "theta2", "theta3", "fault"):
        sig[n] = cols[n][ok]
    res = SimulationResult(signals=sig, dt=sc.dt)
    fr = sc.metrics.force_reference
    settle = sc.metrics.settle_time if sig["t"][-1] >= sc.metrics.settle_time else 0.0
    m = compute_metrics(
        res,
        settle_time=settle,
        band=sc.metrics.band,
        force_reference=None if fr == "none" else float(fr),
        u_limit=float(sc.controller_args.get("u_max", 10.0)),
    )
    m.pop("event", None)
    m.pop("event_time", None)
    m["simulated_time"] = None
    return {
        "scenario": sc.name,
        "controller": sc.controller_kind,
        "sensors": sc.sensors.profile,
        "signals": "measured (x_p, v, P1, P2, F_L as the rig sent them)",
        "periods_used": int(ok.sum()),
        "run_time": float(ok.sum() * sc.dt),
        **{k: v for k, v in m.items() if k != "simulated_time"},
    }


def timing_summary(cols: dict[str, np.ndarray], res: LoopResult, granted: dict, stats, dt: float) -> dict:
    """``timing.json``: lateness and round trip percentiles [us] and the counters."""
    flags = cols["flags"].astype(np.int64)
    real = (flags & lg.F_SAFE) == 0
    late = cols["lateness"][real]
    malformed = {k[len("malformed_") :]: v for k, v in stats.items() if k.startswith("malformed_")}
    rejected = {k[len("rejected_") :]: v for k, v in stats.items() if k.startswith("rejected_")}
    return {
        "lateness_us": _percentiles(late),
        "rtt_us": _percentiles(cols["rtt"]),
        "periods": int(real.sum()),
        "misses": int(np.count_nonzero(late > MISS_S)),
        "overruns": int(np.count_nonzero(late > dt)),
        "lost": int(res.lost),
        "dropped": int(res.dropped),
        "future_measurements": int(res.future),
        "early_last_refused": int(res.early_last),
        "late_commands": int(res.rig_late_commands),
        "resent_commands": int(res.resent_commands),
        "handshake_retries": int(stats.get("handshake_retries", 0)),
        "late_measurements": int(res.late_measurements),
        "empty_periods": int(res.empty_periods),
        "malformed": int(sum(malformed.values())),
        "malformed_by_reason": malformed,
        "rejected": int(sum(rejected.values())),
        "rejected_by_reason": rejected,
        "rig_rejected": int(res.rig_rejected),
        "nonfinite_measurements": int(res.nonfinite),
        "rig_watchdog_periods": int(res.rig_watchdog),
        "fifo": bool(granted.get("fifo")),
        "affinity": granted.get("affinity"),
        "mlock": bool(granted.get("mlock")),
        "pm_qos": bool(granted.get("pm_qos")),
        "degraded": [*granted.get("refused", [])] + ([] if granted.get("requested", True) else ["--no-rt"]),
        "control_period_s": dt,
        "miss_threshold_us": MISS_S * 1e6,
    }


def _now() -> str:
    from arfic.io import now_utc

    return now_utc()


def run_control(o: ControlOptions, transport=None, say: Callable[[str], None] | None = None) -> int:
    """``arfic control``; returns the exit status.  ``transport``: instead of ``--rig`` (tests)."""
    say = say or (lambda s: print(s, flush=True))
    start = _now()
    sc = check_options(o)  # Refusal → exit 2 (the caller prints it)
    key = load_key_option(o.key)
    if transport is None:
        host, port = parse_url(o.rig)
        try:
            link = UDPLink.connect(host, port)
        except LinkError as e:
            raise Refusal(str(e)) from None
        if o.faults:
            link = FaultyLink(link, recv=Faults.parse(o.faults))
        transport = PacketTransport(link, describe=o.rig, key=key)
    try:
        info = transport.open(sc.dt, o.connect_timeout)
    except HandshakeError as e:
        link = getattr(transport, "link", None)
        if link is not None:
            link.close()
        raise Refusal(str(e)) from None
    _clear_out(o.out)
    stop = [0]  # from here a signal ends the run at the next check, keeping what is done
    old = {s: signal.signal(s, lambda signum, frame: stop.__setitem__(0, signum)) for s in EXIT_SIGNAL}
    try:
        return _run_session(o, sc, transport, info, start, stop, say)
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _security(o: ControlOptions, transport) -> dict:
    """How the session was secured (``timing.json`` and the manifest); warns when it is not."""
    from arfic.rt.transport import is_loopback

    authenticated = getattr(transport, "session", None) is not None
    loopback = is_loopback(parse_url(o.rig)[0])
    insecure = not authenticated and not loopback
    if insecure:
        print(
            f"arfic: warning: --insecure: the session with {o.rig} is not authenticated: anyone on the network "
            f"can drive or impersonate the rig",
            file=sys.stderr,
        )
    return {"authenticated": authenticated, "insecure": insecure}


def _run_session(o: ControlOptions, sc, transport, info, start: str, stop: list, say) -> int:
    security = _security(o, transport)
    n_rig = info.periods if info.periods > 0 else 10**12
    n_max = min(n_rig, round((o.duration or sc.duration) / sc.dt))  # whole periods (checked before)
    sc_r = sc.resolve()
    calibrated = None
    if sc.F_Ln_calibrate:
        calibrated = float(sc_r.controller_args["impedance"].F_Ln)
        say(
            f"arfic control: F_Ln calibrated in simulation (ARC, {sc.calibration.duration:g} s at the reference, "
            f"first load command): {calibrated:.6g} N"
        )
    ctrl = sc_r.make_controller()
    ctrl.reset()
    comp = Compiled(ctrl, sc_r.reference)
    comp.warm()

    from arfic.io import provenance as make_provenance

    provenance = make_provenance(
        seed=sc.seed,
        scenario=sc_r.resolved(),
        start=start,
        command="control",
        rig=o.rig,
        rig_scenario=info.scenario,
        control_period_s=sc.dt,
        F_Ln_calibrated_N=calibrated,
    )
    ring = lg.LogRing(columns=lg.log_columns(diagnostics_of(ctrl)))
    writer = lg.start_writer(ring, o.out / "log", provenance, 0.5, n_max, sys.stderr.isatty())
    if not lg.wait_ready(ring, writer):
        print(message("warning", "the log writer did not start; the log may be incomplete"), file=sys.stderr)
    cpu = o.cpu if o.cpu is not None else default_cpu("controller")
    granted = not_requested() if o.no_rt or stop[0] else setup_realtime(cpu)
    if not o.no_rt:
        granted["requested"] = True
        for msg in granted["refused"]:
            print(message("warning", f"real-time set-up refused, running degraded: {msg}"), file=sys.stderr)
    freeze_compilation(comp.dispatchers(), True)
    gc.collect()
    gc.freeze()
    gc.disable()
    res = None
    try:
        if stop[0]:  # a signal during the set-up
            res = LoopResult(reason="signal", signal=stop[0])
        else:
            res = control_loop(
                transport,
                comp,
                sc.dt,
                n_max,
                ring,
                watchdog=o.watchdog,
                spin_s=o.spin_s,
                guard_s=o.guard_s,
                stop=stop,
                n_agreed=info.periods,
            )
    finally:
        gc.enable()
        gc.unfreeze()
        freeze_compilation(comp.dispatchers(), False)
        release_realtime(granted)
        transport.close({"signal": pr.BYE_STOPPED, "watchdog": pr.BYE_WATCHDOG}.get(res and res.reason, pr.BYE_DONE))
        ring.header[lg.H_STOP] = 1
        try:
            writer.wait(60)
        except Exception:
            writer.kill()
        overwritten = int(ring.header[lg.H_OVERWRITTEN])
        ring.close()

    cols = _read_log(o.out / "log", ring.columns)
    timing = timing_summary(cols, res, granted, transport.stats, sc.dt)
    timing["log_rows_overwritten"] = overwritten
    fault = bool(ctrl.state[CTRL_S.fault] != 0.0)
    timing["fault"] = fault
    timing["end"] = res.reason
    timing.update(security)
    _write_json(o.out / "timing.json", timing)
    metrics = log_metrics(cols, sc_r)
    metrics["fault"] = fault
    if calibrated is not None:
        metrics["F_Ln_calibrated_in_simulation"] = calibrated
    _write_json(o.out / "metrics.json", metrics)
    clean = res.reason in ("done", "duration") and writer.returncode == 0
    if clean and (o.out / "log").is_dir() and any((o.out / "log").iterdir()):
        from arfic.io import consolidate

        consolidate(o.out / "log", o.out / "log.parquet")
    from arfic.io import input_identity, write_manifest

    write_manifest(
        o.out,
        command="control",
        args=o.argv,
        status="complete" if clean else "incomplete",
        start=start,
        end=_now(),
        scenario_digest=provenance["scenario_digest"],
        identity={"scenario": input_identity(o.scenario), "rig": o.rig},
        extra={
            "end_reason": res.reason,
            "message": res.message,
            **security,
            "os_granted": {k: granted.get(k) for k in ("fifo", "affinity", "mlock", "pm_qos")},
        },
    )
    lat, rtt = timing["lateness_us"], timing["rtt_us"]
    say(
        f"arfic control: {res.periods} periods ({res.reason}); lateness p99.9 {_f(lat['p999'])} us, "
        f"misses {timing['misses']}, rtt p99 {_f(rtt['p99'])} us, lost {timing['lost']}, late commands "
        f"{timing['late_commands']}; results in {o.out}"
    )
    if res.reason == "signal":
        return EXIT_SIGNAL.get(res.signal, 1)
    msg = None
    if res.reason == "watchdog":
        msg = (
            f"watchdog: {o.watchdog} periods in a row without a timely measurement from {o.rig}; "
            f"safe output {float(ctrl.params[CTRL_P.u_safe]):g} V sent, stopped after {res.periods} periods"
        )
    elif res.reason in ("rig_stopped", "no_start", "degraded"):
        msg = res.message
    elif res.reason == "event":
        msg = "the rig reported a plant event (stroke end or divergence); the session ended"
    elif fault:
        msg = "the controller latched a fault (non-finite measurement or output): its output went to u_safe"
    if msg:
        print(message("error", msg), file=sys.stderr)
        return 1
    return 0


def _f(v) -> str:
    return "n/a" if v is None else f"{v:.0f}"
