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
from dataclasses import dataclass

import numpy as np
from numba import njit

from arfic.control.base import M_FL, M_P1, M_P2, M_T, M_V, M_X
from arfic.errors import ConfigError

N_NOISE = 4  # position, P1, P2, load pressure
N_SENSOR_STATE = 5  # previous position, biquad state (2), initialised flag, spare

PROFILES = ("ideal", "realistic")


@dataclass(frozen=True)
class SensorParams:
    """Sensor profile and its numbers (SI).

    Attributes
    ----------
    profile : {"ideal", "realistic"}
        "ideal" ignores every other field.
    position_resolution : float
        Quantisation step of the position, m (0 = none).
    position_noise : float
        Standard deviation of the position noise, m.
    pressure_noise : float
        Standard deviation of each pressure sensor's noise, Pa.
    velocity_cutoff : float
        Cut-off of the velocity estimator's Butterworth low-pass, Hz (must lie
        below the Nyquist frequency of the control rate).
    """

    profile: str = "ideal"
    position_resolution: float = 1.0e-6
    position_noise: float = 0.5e-6
    pressure_noise: float = 2.0e4
    velocity_cutoff: float = 150.0

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise ConfigError("sensors.profile", self.profile, "", f"one of {list(PROFILES)}")
        for name, unit in (("position_resolution", "m"), ("position_noise", "m"),
                           ("pressure_noise", "Pa")):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"sensors.{name}", v, unit, "a finite number >= 0")
        if not (math.isfinite(self.velocity_cutoff) and self.velocity_cutoff > 0):
            raise ConfigError("sensors.velocity_cutoff", self.velocity_cutoff, "Hz", "a finite number > 0")

    def pack(self, dt: float) -> np.ndarray:
        """Packed numbers for :func:`sense`: ``[realistic, q, σx, σp, b0, b1, b2, a1, a2, T]``."""
        nyquist = 0.5 / dt
        if self.profile == "realistic" and not self.velocity_cutoff < nyquist:
            raise ConfigError("sensors.velocity_cutoff", self.velocity_cutoff, "Hz",
                              f"below the Nyquist frequency {nyquist:g} Hz of the control rate")
        b, a = butterworth2(min(self.velocity_cutoff, 0.99 * nyquist), dt)
        realistic = 1.0 if self.profile == "realistic" else 0.0
        return np.array([realistic, self.position_resolution, self.position_noise,
                         self.pressure_noise, b[0], b[1], b[2], a[1], a[2], dt])

    def noise(self, n_samples: int, seed: int) -> np.ndarray:
        """Standard-normal draws, shape (n_samples, N_NOISE), reproducible under ``seed``."""
        if self.profile == "ideal":
            return np.zeros((max(n_samples, 1), N_NOISE))
        return np.random.default_rng(seed).standard_normal((n_samples, N_NOISE))

    def to_dict(self) -> dict:
        return {"profile": self.profile, "position_resolution": self.position_resolution,
                "position_noise": self.position_noise, "pressure_noise": self.pressure_noise,
                "velocity_cutoff": self.velocity_cutoff}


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
def sense(t: float, x: np.ndarray, F_L: float, A3: float, has_pressure: bool,
          sp: np.ndarray, noise_row: np.ndarray, sstate: np.ndarray, meas: np.ndarray) -> None:
    """Fill ``meas`` (layout of :mod:`arfic.control.base`) from the true state.

    ``sstate`` (length N_SENSOR_STATE, zeros at start) carries the velocity
    estimator between samples.  The arrays are read first and written last
    (see :func:`arfic.plant.dynamics.derivatives` for why).
    """
    xp, v, P1, P2, PL = x[0], x[1], x[2], x[3], x[4]
    realistic = sp[0] != 0.0
    q, sx, sp_, b0, b1, b2, a1, a2, T = sp[1], sp[2], sp[3], sp[4], sp[5], sp[6], sp[7], sp[8], sp[9]
    nx, n1, n2, nL = noise_row[0], noise_row[1], noise_row[2], noise_row[3]
    x_prev, s1, s2, seeded = sstate[0], sstate[1], sstate[2], sstate[3]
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
    meas[M_T], meas[M_X], meas[M_V], meas[M_P1], meas[M_P2], meas[M_FL] = t, xm, vm, P1m, P2m, FLm
    sstate[0], sstate[1], sstate[2], sstate[3] = x_prev, s1, s2, seeded
