"""Sensor models, sampled at the control rate.

Two profiles:

``ideal``
    The true position, velocity, pressures and load force.
``realistic``
    What a rig's data acquisition gives (defaults in :class:`SensorParams`):

    * position: Gaussian noise (σ = 0.5 µm) then quantisation to 1 µm (a
      linear encoder or magnetostrictive transducer);
    * velocity: *estimated from the measured position*, as on a rig without a
      velocity sensor: backward difference ``(x_k − x_{k−1})/T`` filtered by a
      second-order Butterworth low-pass (cut-off 150 Hz, bilinear transform,
      :func:`butterworth2`), run as one biquad;
    * chamber pressures P1, P2: Gaussian noise σ = 20 kPa (0.1 % of a 21 MPa
      full scale);
    * load force: computed from the load pressure sensor, ``A3·(P_L + noise)``
      with the same pressure noise (for a load without a pressure, the force
      noise is ``A3·σ_p``).

Noise is drawn up front from ``numpy.random.default_rng(seed)`` (standard
normals, one row per sample), so a run is deterministic under its seed and the
compiled loop and the Python loop see the same numbers.
"""

from __future__ import annotations

import math

import numpy as np
from arfic.core.cache import njit

from arfic.core.layout import MEAS
from arfic.core.declare import declared, pack, param, slots
from arfic.core.errors import ConfigError

#: Columns of the standard-normal noise draws: position, P1, P2, load pressure.
NOISE = slots("NOISE", __name__, "x_p P1 P2 P_L")
N_NOISE = len(NOISE)
#: Noise chunks drawn in this process, ``(seed, rows drawn before, rows) -> (draws, generator state after)``,
#: the oldest dropped beyond :data:`_DRAWS_MAX` (a run of 20 s is 0.6 MB): :meth:`SensorParams.noise_stream`.
_DRAWS: dict = {}
_DRAWS_MAX = 8
#: Most injected faults of one run (``[[faults]]`` of a scenario).
MAX_FAULTS = 16
#: Sensor state between samples: previous measured position [m], the biquad's two states [m/s],
#: the seeded flag, a spare slot, and each injected fault's held value and whether it is held yet.
SENSOR_S = slots(
    "SENSOR_S",
    __name__,
    "x_prev s1 s2 seeded spare",
    [f"stuck_{i}" for i in range(MAX_FAULTS)],
    [f"stuck_set_{i}" for i in range(MAX_FAULTS)],
)
N_SENSOR_STATE = len(SENSOR_S)
#: Packed sensor numbers (:meth:`SensorParams.pack`): realistic flag, quantum [m], σ_x [m], σ_p [Pa],
#: the biquad's b0, b1, b2, a1, a2 and the control period T [s].
SENSOR_P = slots("SENSOR_P", __name__, "realistic q sigma_x sigma_p b0 b1 b2 a1 a2 T")

PROFILES = ("ideal", "realistic")
FAULT_CHANNELS = ("x_p", "v", "P1", "P2", "F_L")
FAULT_KINDS = ("spike", "stuck", "offset", "dropout", "noise")
#: Numbers per packed fault, after the sensor numbers: start [s], end [s], channel, kind, value.
FAULT_ROW = 5


@declared(prefix="faults.")
class Fault:
    """A fault injected into one measured channel from ``time`` for ``duration`` s.

    ``spike``: the sample is replaced by ``value``; ``stuck``: the channel holds the sample it had
    at ``time``; ``offset``: ``value`` is added; ``dropout``: the sample is NaN; ``noise``: Gaussian
    noise of standard deviation ``value`` is added (deterministic under the period index).  Faults
    act on the delivered channels: a position fault does not enter the realistic profile's
    velocity estimate (a velocity-sensor fault is a ``v`` fault).
    """

    channel: str = param("v", "", choices=FAULT_CHANNELS, doc="The measured channel")
    kind: str = param("spike", "", choices=FAULT_KINDS, doc="spike | stuck | offset | dropout | noise")
    time: float = param(0.0, "s", "nonneg", packed=False, doc="Start of the fault")
    duration: float = param(0.0, "s", "nonneg", packed=False, doc="Length of the fault; 0 = one control period")
    value: float = param(0.0, "SI unit of the channel", packed=False, doc="spike: the sample; offset: added; noise: σ")


@declared(prefix="sensors.")
class SensorParams:
    """Sensor profile and its numbers (SI); "ideal" ignores every field but ``profile``."""

    profile: str = param(
        "ideal",
        "",
        choices=PROFILES,
        allowed=f"one of {list(PROFILES)}",
        doc="ideal: the true states; realistic: what a rig's data acquisition gives",
    )
    position_resolution: float = param(
        1.0e-6, "m", "nonneg", packed=False, doc="Quantisation step of the position (0 = none)"
    )
    position_noise: float = param(0.5e-6, "m", "nonneg", packed=False, doc="Standard deviation of the position noise")
    pressure_noise: float = param(
        2.0e4, "Pa", "nonneg", packed=False, doc="Standard deviation of each pressure sensor's noise"
    )
    velocity_cutoff: float = param(
        150.0,
        "Hz",
        "positive",
        packed=False,
        doc="Cut-off of the velocity estimator's Butterworth low-pass (below the Nyquist frequency)",
    )
    faults: tuple = param((), "", None, packed=False, doc="Injected faults (scenario table [[faults]]), any profile")

    def _check(self) -> None:
        fs = tuple(self.faults)
        if len(fs) > MAX_FAULTS or not all(isinstance(f, Fault) for f in fs):
            raise ConfigError("faults", list(fs), "", f"at most {MAX_FAULTS} [[faults]] tables")
        object.__setattr__(self, "faults", fs)

    def pack(self, dt: float) -> np.ndarray:
        """Packed numbers for :func:`sense` (slots :data:`SENSOR_P`)."""
        nyquist = 0.5 / dt
        if self.profile == "realistic" and not self.velocity_cutoff < nyquist:
            raise ConfigError(
                "sensors.velocity_cutoff",
                self.velocity_cutoff,
                "Hz",
                f"below the Nyquist frequency {nyquist:g} Hz of the control rate",
            )
        b, a = butterworth2(min(self.velocity_cutoff, 0.99 * nyquist), dt)
        realistic = 1.0 if self.profile == "realistic" else 0.0
        sp = pack(
            SENSOR_P,
            {
                "realistic": realistic,
                "q": self.position_resolution,
                "sigma_x": self.position_noise,
                "sigma_p": self.pressure_noise,
                "b0": b[0],
                "b1": b[1],
                "b2": b[2],
                "a1": a[1],
                "a2": a[2],
                "T": dt,
            },
        )
        rows = [float(len(self.faults))]
        for f in self.faults:  # one period at least; the half period keeps the window off rounding
            end = f.time + max(f.duration, dt) - 0.5 * dt
            rows += [
                f.time - 0.5 * dt,
                end,
                float(FAULT_CHANNELS.index(f.channel)),
                float(FAULT_KINDS.index(f.kind)),
                f.value,
            ]
        return np.concatenate((sp, rows))

    def noise(self, n_samples: int, seed: int) -> np.ndarray:
        """Standard-normal draws, shape (n_samples, N_NOISE), reproducible under ``seed``."""
        if self.profile == "ideal":
            return np.zeros((max(n_samples, 1), N_NOISE))
        return np.random.default_rng(seed).standard_normal((n_samples, N_NOISE))

    def noise_stream(self, seed: int):
        """``draw(m)``: the next ``m`` rows of :meth:`noise` (chunk after chunk, the same numbers).

        A chunk drawn before in this process at the same seed and place is a copy of that draw
        (:data:`_DRAWS`): a tuning's candidates run the same seeds again and again ([D37]).
        """
        if self.profile == "ideal":
            return lambda m: np.zeros((m, N_NOISE))
        if not isinstance(seed, (int, np.integer)):  # a SeedSequence or Generator: drawn, not kept
            rng = np.random.default_rng(seed)
            return lambda m: rng.standard_normal((m, N_NOISE))
        at: dict = {"rows": 0, "rng": None, "state": None}  # rows drawn so far; the generator there, or its state

        def draw(m: int) -> np.ndarray:
            key = (int(seed), at["rows"], int(m))
            got = _DRAWS.get(key)
            if got is None:
                rng = at["rng"]
                if rng is None:
                    rng = at["rng"] = np.random.default_rng(seed)
                    if at["state"] is not None:
                        rng.bit_generator.state = at["state"]
                got = (rng.standard_normal((m, N_NOISE)), rng.bit_generator.state)
                if len(_DRAWS) >= _DRAWS_MAX:
                    del _DRAWS[next(iter(_DRAWS))]
                _DRAWS[key] = got
            else:  # the generator would be behind: the next draw starts from the state after this one
                at["rng"], at["state"] = None, got[1]
            at["rows"] += m
            return got[0].copy()

        return draw

    def noise_sigmas(self) -> tuple[float, float]:
        """What the profile declares a controller's observers must filter: (σ_x [m], σ_p [Pa]).

        σ_x is the position's noise with its quantisation as uniform noise, √(σ² + q²/12) (Widrow);
        σ_p each pressure's (the load force's is A3·σ_p).  The ideal profile: (0, 0).
        """
        if self.profile == "ideal":
            return 0.0, 0.0
        q = self.position_resolution
        return math.sqrt(self.position_noise * self.position_noise + q * q / 12.0), self.pressure_noise

    def to_dict(self) -> dict:
        return {
            "profile": self.profile,
            "position_resolution": self.position_resolution,
            "position_noise": self.position_noise,
            "pressure_noise": self.pressure_noise,
            "velocity_cutoff": self.velocity_cutoff,
        }

    def faults_to_list(self) -> list[dict]:
        return [
            {"channel": f.channel, "kind": f.kind, "time": f.time, "duration": f.duration, "value": f.value}
            for f in self.faults
        ]


def butterworth2(cutoff: float, dt: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Second-order Butterworth low-pass, bilinear transform with pre-warping.

    Returns ``(b, a)`` with ``a[0] = 1``: the coefficients ``scipy.signal.butter(2,
    cutoff, fs=1/dt)`` gives (checked in the tests), in closed form so that a
    simulation does not import scipy.signal.
    """
    k = math.tan(math.pi * cutoff * dt)
    norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    b0 = k * k * norm
    return (b0, 2.0 * b0, b0), (1.0, 2.0 * (k * k - 1.0) * norm, (1.0 - math.sqrt(2.0) * k + k * k) * norm)


@njit(cache=True, inline="always")
def _normal(k, i):
    """A standard normal number fixed by the period ``k`` and the fault ``i`` (splitmix64, Box–Muller)."""
    z = np.uint64(k) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(i + 1) * np.uint64(0xBF58476D1CE4E5B9)
    us = [0.0, 0.0]
    for j in range(2):
        z = z + np.uint64(0x9E3779B97F4A7C15)
        y = z
        y = (y ^ (y >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        y = (y ^ (y >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        y = y ^ (y >> np.uint64(31))
        us[j] = (float(y >> np.uint64(11)) + 0.5) / 9007199254740992.0
    return math.sqrt(-2.0 * math.log(us[0])) * math.cos(2.0 * math.pi * us[1])


@njit(cache=True)
def apply_faults(t, m, sp, sstate):
    """The samples ``m = (x_p, v, P1, P2, F_L)`` after the faults packed in ``sp`` (after :data:`SENSOR_P`)
    that are active at ``t``, each fault on its channel in turn (one compiled copy: a channel
    argument, a constant at each call site, would compile one copy per channel)."""
    base = len(SENSOR_P)
    n = int(sp[base])
    T = sp[SENSOR_P.T]
    m0, m1, m2, m3, m4 = m
    for i in range(n):
        r = base + 1 + FAULT_ROW * i
        if not (sp[r] <= t < sp[r + 1]):
            continue
        channel, kind, value = int(sp[r + 2]), int(sp[r + 3]), sp[r + 4]
        v = m0 if channel == 0 else (m1 if channel == 1 else (m2 if channel == 2 else (m3 if channel == 3 else m4)))
        if kind == 0:
            v = value
        elif kind == 1:
            if sstate[SENSOR_S.stuck_set_0 + i] == 0.0:
                sstate[SENSOR_S.stuck_0 + i] = v
                sstate[SENSOR_S.stuck_set_0 + i] = 1.0
            v = sstate[SENSOR_S.stuck_0 + i]
        elif kind == 2:
            v = v + value
        elif kind == 3:
            v = np.nan
        else:
            v = v + value * _normal(int(round(t / T)), i)
        if channel == 0:
            m0 = v
        elif channel == 1:
            m1 = v
        elif channel == 2:
            m2 = v
        elif channel == 3:
            m3 = v
        else:
            m4 = v
    return m0, m1, m2, m3, m4


@njit(cache=True, inline="always")
def sense(
    t: float,
    x: np.ndarray,
    F_L: float,
    A3: float,
    has_pressure: bool,
    sp: np.ndarray,
    noise_row: np.ndarray,
    sstate: np.ndarray,
    meas: np.ndarray,
) -> None:
    """Fill ``meas`` (layout of :mod:`arfic.control.base`) from the true state.

    ``sstate`` (length N_SENSOR_STATE, zeros at start) carries the velocity
    estimator between samples.  The arrays are read first and written last
    (see :func:`arfic.plant.dynamics.derivatives` for why).
    """
    xp, v, P1, P2, PL = x[0], x[1], x[2], x[3], x[4]
    realistic = sp[SENSOR_P.realistic] != 0.0
    q, sx, sp_, T = sp[SENSOR_P.q], sp[SENSOR_P.sigma_x], sp[SENSOR_P.sigma_p], sp[SENSOR_P.T]
    b0, b1, b2, a1, a2 = sp[SENSOR_P.b0], sp[SENSOR_P.b1], sp[SENSOR_P.b2], sp[SENSOR_P.a1], sp[SENSOR_P.a2]
    nx, n1, n2, nL = noise_row[NOISE.x_p], noise_row[NOISE.P1], noise_row[NOISE.P2], noise_row[NOISE.P_L]
    x_prev, s1, s2, seeded = sstate[SENSOR_S.x_prev], sstate[SENSOR_S.s1], sstate[SENSOR_S.s2], sstate[SENSOR_S.seeded]
    faulty = sp[len(SENSOR_P)] > 0.0
    if realistic:
        xm = xp + sx * nx
        if q > 0.0:
            xm = q * np.round(xm / q)
        if seeded == 0.0:  # first sample: no difference yet, the actuator starts at rest
            x_prev = xm
            seeded = 1.0
        raw = (xm - x_prev) / T
        x_prev = xm
        # Biquad, transposed direct form II.
        vm = b0 * raw + s1
        s1 = b1 * raw - a1 * vm + s2
        s2 = b2 * raw - a2 * vm
        P1m = P1 + sp_ * n1
        P2m = P2 + sp_ * n2
        FLm = A3 * (PL + sp_ * nL) if has_pressure else F_L + A3 * sp_ * nL
    else:
        xm, vm, P1m, P2m, FLm = xp, v, P1, P2, F_L
    if faulty:
        xm, vm, P1m, P2m, FLm = apply_faults(t, (xm, vm, P1m, P2m, FLm), sp, sstate)
    meas[MEAS.t], meas[MEAS.x_p], meas[MEAS.v], meas[MEAS.P1], meas[MEAS.P2], meas[MEAS.F_L] = t, xm, vm, P1m, P2m, FLm
    sstate[SENSOR_S.x_prev], sstate[SENSOR_S.s1], sstate[SENSOR_S.s2], sstate[SENSOR_S.seeded] = x_prev, s1, s2, seeded
