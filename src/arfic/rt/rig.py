"""A simulated rig: the scenario's plant in real time behind the rig protocol.

:class:`RigPlant` steps the plant one control period at a time with the very
functions of :func:`arfic.simulation.simulate.simulate` (sensor sampling and
noise draws, exogenous inputs, RK4 sub-steps, zero-order hold), so a closed
loop through a rig that gets every command in time is bit-identical to
``arfic run``.

:func:`serve` is the rig's real-time loop (the rig is the time master):

* tick k (absolute deadline ``T0 + k·T``, hybrid sleep+spin): sample the
  sensors, send measurement k;
* wait for command k until ``T0 + (k+½)·T``; if it comes, apply it during
  period k, else hold the previous command (``late_commands``);
* its own watchdog: no valid command for ``watchdog_s`` (default 50 ms)
  centres the valve (u = 0) until commands return;
* after the last period (or a plant event) a final measurement marked
  ``ST_LAST`` and a BYE; it also stops at once on ``stop()`` (SIGINT/SIGTERM).

``lockstep=True`` waits for every command instead (software in the loop, not
real time). :class:`SimRig` is the same rig as an in-process object for
:class:`arfic.rt.transport.LoopbackLink`, always in lockstep.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from dataclasses import dataclass, field

import numpy as np

from arfic.control.base import N_MEAS
from arfic.plant.dynamics import N_EXO, plant_kernels
from arfic.plant.sensors import N_SENSOR_STATE
from arfic.rt import protocol as pr
from arfic.rt.transport import clock, wait_until
from arfic.simulation.simulate import load_parts, whole_periods

_CHUNK = 4096  # noise rows drawn at a time (the same stream as one draw of all rows)


def scenario_digest(sc) -> bytes:
    """First 16 bytes of the sha256 of the resolved scenario (sent in the handshake)."""
    return hashlib.sha256(json.dumps(sc.resolved(), sort_keys=True, default=str).encode()).digest()[:16]


class RigPlant:
    """The true plant of a resolved scenario, one control period at a time."""

    def __init__(self, sc, n_periods: int) -> None:
        self.dt = sc.dt
        self.n = int(n_periods)
        self.n_sub = int(sc.substeps)
        self.h = self.dt / self.n_sub
        act = sc.actuator()
        self.p, self.load, self.dist = act.packed
        # the load kind's own kernels, as simulate() compiles them (the templates are the cylinder's)
        load_cls = type(act.load)
        self._exogenous = plant_kernels(load_cls).exogenous
        _, self._sense, self._rk4 = load_parts(load_cls)
        self.sp = sc.sensors.pack(self.dt)
        self.x = act.initial_state().copy()
        self.sstate = np.zeros(N_SENSOR_STATE)
        self.meas = np.zeros(N_MEAS)
        self.exo = np.zeros(N_EXO)
        self._draw = sc.sensors.noise_stream(sc.seed)  # the simulator's noise, chunk after chunk
        self._noise = self._draw(_CHUNK)
        self._row0 = 0
        self.k = 0
        self.FL = math.nan

    def _noise_row(self, k: int) -> np.ndarray:
        if k - self._row0 >= _CHUNK:  # k advances by one: the next rows of the same stream
            self._row0 += _CHUNK
            self._noise = self._draw(_CHUNK)
        return self._noise[k - self._row0]

    def measure(self) -> np.ndarray:
        """Sample the sensors at the start of period ``self.k``: the measurement array."""
        k = self.k
        t = k * self.dt
        self._exogenous(t, self.load, self.dist, self.exo)
        self.FL = self._sense(t, self.x, self.p, self.load, self.exo, self.sp, self._noise_row(k), self.sstate,
                         self.meas)
        return self.meas

    def advance(self, u: float) -> int:
        """Hold ``u`` [V] over period ``self.k``; 0, or the event code (1 stroke end, 2 diverged)."""
        ev = self._rk4(self.x, float(u), self.exo, self.h, self.n_sub, self.p, self.load)
        self.k += 1
        return ev

    def warm(self) -> None:
        """Compile both steps for these exact argument types (on copies; the state is untouched)."""
        x, ss, meas, exo = self.x.copy(), self.sstate.copy(), self.meas.copy(), self.exo.copy()
        self._exogenous(0.0, self.load, self.dist, exo)
        self._sense(0.0, x, self.p, self.load, exo, self.sp, self._noise[0], ss, meas)
        self._rk4(x, 0.0, exo, self.h, self.n_sub, self.p, self.load)

    def dispatchers(self):
        return (self._exogenous, self._sense, self._rk4)


def _meas_packet(k: int, status: int, meas: np.ndarray, u_applied: float, applied_seq: int, rtt_ns: int,
                 late: int) -> bytes:
    return pr.encode(pr.MEAS, k, status, meas[0], meas[1], meas[2], meas[3], meas[4], meas[5], u_applied,
                     applied_seq, min(max(rtt_ns, 0), 0xFFFFFFFF), late)


@dataclass
class RigReport:
    """What one session of the rig did."""

    periods: int = 0
    late_commands: int = 0
    stale_commands: int = 0
    nonfinite_commands: int = 0
    watchdog_periods: int = 0
    watchdog_trips: int = 0
    malformed: dict = field(default_factory=dict)
    event: str = "completed"
    ended: str = "done"  # done | stopped | controller_bye | no_client
    tick_lateness_max_us: float = 0.0
    rtt_us: list = field(default_factory=list)

    def summary(self) -> str:
        bad = sum(self.malformed.values())
        return (f"rig: {self.periods} periods ({self.ended}, plant {self.event}); late commands "
                f"{self.late_commands}, watchdog {self.watchdog_trips} trips / {self.watchdog_periods} periods, "
                f"malformed packets {bad}, worst tick lateness {self.tick_lateness_max_us:.0f} us")


def _handshake(link, buf, period_s: float, n: int, digest: bytes, stop, report: RigReport) -> bool:
    """Answer HELLOs until a START from the same peer; False on stop()."""
    period_ns = int(round(period_s * 1e9))
    accepted = False
    while not stop():
        nb = link.recv_into(buf, clock() + 0.05)
        if not nb:
            continue
        try:
            version, kind, seq = pr.peek(buf, nb)
        except pr.ProtocolError as e:
            report.malformed[e.reason] = report.malformed.get(e.reason, 0) + 1
            continue
        if kind == pr.HELLO:
            link.accept_peer()
            _, hello = pr.decode(buf, nb)
            if version != pr.VERSION:
                status = pr.ACK_BAD_VERSION
            elif hello.period_ns != period_ns:
                status = pr.ACK_BAD_PERIOD
            else:
                status = pr.ACK_OK
            link.send(pr.encode(pr.ACK, 0, status, pr.VERSION, 0, period_ns, n, digest))
            accepted = status == pr.ACK_OK
        elif kind == pr.START and accepted and link.last_addr == link.peer:
            return True
    return False


def serve(link, plant: RigPlant, period_s: float, digest: bytes, *, watchdog_s: float = 0.05,
          lockstep: bool = False, lead_s: float = 0.02, spin_s: float = 3e-4, stop=lambda: False,
          on_tick=None) -> RigReport:
    """Serve one session over ``link`` (a listening :class:`~arfic.rt.transport.UDPLink`)."""
    report = RigReport()
    buf = bytearray(pr.MAX_SIZE + 64)
    n = plant.n
    if not _handshake(link, buf, period_s, n, digest, stop, report):
        report.ended = "no_client"
        return report
    T = period_s
    half = 0.5 * T
    T0 = clock() + lead_s
    u = 0.0          # the command being held (valve centred before the first one)
    u_applied = 0.0  # what the plant got during the previous period
    applied_seq, rtt_ns = -1, 0
    last_cmd = T0
    status = 0
    wd = False
    lock_timeout = 10.0
    malformed = report.malformed
    decode, CMD, BYE, HELLO = pr.decode, pr.CMD, pr.BYE, pr.HELLO
    k = 0
    ev = 0
    while k < n:
        if stop():
            report.ended = "stopped"
            break
        tick = T0 + k * T
        now = wait_until(tick, spin_s)
        late_us = (now - tick) * 1e6
        if late_us > report.tick_lateness_max_us:
            report.tick_lateness_max_us = late_us
        meas = plant.measure()
        link.send(_meas_packet(k, status, meas, u_applied, applied_seq, rtt_ns, report.late_commands))
        t_sent = clock()
        status = 0
        got = False
        deadline = (t_sent + lock_timeout) if lockstep else tick + half
        bye = False
        while True:
            nb = link.recv_into(buf, deadline)
            if not nb:
                break
            try:
                kind, c = decode(buf, nb)
            except pr.ProtocolError as e:
                malformed[e.reason] = malformed.get(e.reason, 0) + 1
                continue
            if kind == CMD:
                if c.seq == k and link.last_addr == link.peer:
                    if math.isfinite(c.u):
                        got = True
                        rtt_ns = int((clock() - t_sent) * 1e9)
                        u = c.u
                        break
                    report.nonfinite_commands += 1
                else:
                    report.stale_commands += 1
            elif kind == BYE and link.last_addr == link.peer:
                bye = True
                break
            elif kind == HELLO and link.last_addr != link.peer:
                link.send(pr.encode(pr.ACK, 0, pr.ACK_BUSY, pr.VERSION, 0, int(round(T * 1e9)), n, digest))
        now = clock()
        if bye:
            report.ended = "controller_bye"
            break
        if got:
            applied_seq = k
            last_cmd = now
        else:
            report.late_commands += 1
            applied_seq, rtt_ns = -1, 0
            status |= pr.ST_HELD
            if lockstep:
                report.ended = "no_command"
                break
        if not lockstep and now - last_cmd > watchdog_s:
            if not wd:
                report.watchdog_trips += 1
                wd = True
            report.watchdog_periods += 1
            status |= pr.ST_WATCHDOG
            u_applied = 0.0
        else:
            wd = False
            u_applied = u
        ev = plant.advance(u_applied)
        k += 1
        if on_tick is not None:
            on_tick(k)
        if ev:
            report.event = {1: "stroke_end", 2: "diverged"}[ev]
            break
    report.periods = k
    if report.ended not in ("stopped", "controller_bye") or ev:
        # the final state and the last command's round trip, marked as the end of the session
        meas = plant.measure() if not ev else plant.meas
        last = pr.ST_LAST | (pr.ST_EVENT if ev else 0) | status
        link.send(_meas_packet(k, last, meas, u_applied, applied_seq, rtt_ns, report.late_commands))
    reason = {"stopped": pr.BYE_STOPPED, "controller_bye": pr.BYE_DONE}.get(report.ended, pr.BYE_DONE)
    if ev:
        reason = pr.BYE_EVENT
    if report.ended != "controller_bye":
        link.send(pr.encode(pr.BYE, 0, reason))
    return report


class SimRig:
    """The rig as an in-process object, for :class:`~arfic.rt.transport.LoopbackLink`.

    ``lockstep=True``: measurement k+1 is produced when command k arrives
    (deterministic, bit-identical to ``arfic run``).  ``lockstep=False``: the
    rig's real-time rules, driven by the link's polls: measurement k at
    ``T0 + k·T``, command k applied if it arrives by ``T0 + (k+½)·T``, else the
    previous one held.  ``kill_after``: fall silent (as if killed) after this
    many periods.
    """

    def __init__(self, plant: RigPlant, period_s: float, digest: bytes = b"\0" * 16,
                 kill_after: int | None = None, lockstep: bool = True) -> None:
        self.plant, self.T, self.digest = plant, period_s, digest
        self.kill_after = kill_after
        self.lockstep = lockstep
        self.started = False
        self.done = False
        self.u = 0.0
        self.got = False
        self.late_commands = 0
        self.T0 = 0.0
        self.outbox: list[bytes] = []
        self.commands: list[tuple[int, float]] = []  # every command received (seq, u)
        plant.warm()

    def _measure(self, status: int, applied_seq: int) -> None:
        p = self.plant
        if self.kill_after is not None and p.k >= self.kill_after:
            self.done = True
            return
        meas = p.measure()
        if p.k >= p.n:
            status |= pr.ST_LAST
            self.done = True
        self.outbox.append(_meas_packet(p.k, status, meas, self.u, applied_seq, 0, self.late_commands))

    def _finish_period(self, u: float, status: int, applied_seq: int) -> None:
        self.u = u
        if self.plant.advance(u):
            self.done = True
            self.outbox.append(_meas_packet(self.plant.k, pr.ST_LAST | pr.ST_EVENT, self.plant.meas, u, applied_seq,
                                            0, self.late_commands))
            return
        self._measure(status, applied_seq)

    def poll(self) -> list[bytes]:
        if not self.lockstep and self.started:
            now = clock()
            while not self.done and now >= self.T0 + (self.plant.k + 1) * self.T:
                k = self.plant.k
                if self.got:
                    self._finish_period(self.u_next, 0, k)
                else:
                    self.late_commands += 1
                    self._finish_period(self.u, pr.ST_HELD, -1)
                self.got = False
        out, self.outbox = self.outbox, []
        return out

    def handle(self, data: bytes) -> list[bytes]:
        try:
            version, kind, seq = pr.peek(data)
        except pr.ProtocolError:
            return []
        if kind == pr.CMD:  # recorded even after the session's end (the tests check every one)
            c = pr.decode(data)[1]
            self.commands.append((c.seq, c.u))
        if self.done:
            return []
        if kind == pr.HELLO:
            _, h = pr.decode(data)
            st = pr.ACK_OK if version == pr.VERSION and h.period_ns == int(round(self.T * 1e9)) else pr.ACK_BAD_PERIOD
            return [pr.encode(pr.ACK, 0, st, pr.VERSION, 0, int(round(self.T * 1e9)), self.plant.n, self.digest)]
        if kind == pr.START and not self.started:
            self.started = True
            self.T0 = clock()
            self._measure(0, -1)
        elif kind == pr.CMD and self.started:
            _, c = pr.decode(data)
            if c.seq == self.plant.k and math.isfinite(c.u):
                if self.lockstep:
                    self._finish_period(c.u, 0, c.seq)
                elif clock() <= self.T0 + (c.seq + 0.5) * self.T:
                    self.got, self.u_next = True, c.u
        return self.poll()


def run_rig(scenario: str, listen: str, *, duration: float | None = None, no_rt: bool = False,
            cpu: int | None = None, watchdog_s: float = 0.05, lockstep: bool = False, say=print) -> int:
    """``arfic rig serve``: refuse bad input (exit 2, raises ``Refusal``), then serve one session."""
    import signal

    from arfic.errors import ConfigError
    from arfic.rt.osrt import default_cpu, release_realtime, setup_realtime
    from arfic.rt.runtime import EXIT_SIGNAL, Refusal
    from arfic.rt.transport import LinkError, UDPLink, parse_listen
    from arfic.simulation.scenario import load_scenario

    try:
        host, port = parse_listen(listen)
    except ValueError as e:
        raise Refusal(f"--listen {e}") from None
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise Refusal(f"--duration {duration!r} s: must be a finite number > 0")
    if not (math.isfinite(watchdog_s) and watchdog_s > 0):
        raise Refusal(f"--watchdog {watchdog_s * 1e3!r} ms: must be a finite number > 0")
    try:
        sc = load_scenario(scenario)
    except ConfigError as e:
        raise Refusal(f"{scenario}: {e}") from None
    try:
        n = whole_periods("--duration", duration if duration is not None else sc.duration, sc.dt)
    except ConfigError as e:
        raise Refusal(f"--duration {duration!r} s: must be {e.allowed}") from None
    try:
        link = UDPLink.listen(host, port)
    except LinkError as e:
        raise Refusal(str(e)) from None
    stop = [0]
    old = {s: signal.signal(s, lambda signum, frame: stop.__setitem__(0, signum)) for s in EXIT_SIGNAL}
    try:
        sc_r = sc.resolve()  # the start state may need the calibrated nominal force
        plant = RigPlant(sc_r, n)
        plant.warm()
        for d in plant.dispatchers():
            d.disable_compile(True)
        h, p = link.address
        say(f"arfic rig: {sc.name} on {h}:{p}, {n} periods of {sc.dt * 1e3:g} ms"
            f"{' (lockstep)' if lockstep else ''}; waiting for a controller")
        granted = {}
        if not no_rt:
            granted = setup_realtime(cpu if cpu is not None else default_cpu("rig"))
            for msg in granted["refused"]:
                print(f"arfic: warning: rig real-time set-up refused, running degraded: {msg}", file=sys.stderr)
        try:
            report = serve(link, plant, sc.dt, scenario_digest(sc_r), watchdog_s=watchdog_s, lockstep=lockstep,
                           stop=lambda: bool(stop[0]))
        finally:
            release_realtime(granted)
            for d in plant.dispatchers():
                d.disable_compile(False)
    finally:
        link.close()
        for s, hnd in old.items():
            signal.signal(s, hnd)
    say(report.summary())
    if stop[0]:
        return EXIT_SIGNAL.get(stop[0], 1)
    return 0 if report.ended in ("done", "controller_bye") else 1
