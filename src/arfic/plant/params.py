"""Parameters of the electro-hydraulic actuator (paper Table 3, NOTES.md #1, #11).

All quantities are SI.  :class:`PlantParams` is a frozen dataclass: build a
variant with :meth:`PlantParams.replace`.  ``pack()`` gives the flat float64
array read by the compiled right-hand side; the ``I_*`` constants index it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from arfic.errors import ConfigError

# Index of each quantity in the packed parameter array (plant.pack()).
I_A1, I_A2, I_M, I_B, I_FFC0, I_ETA, I_G, I_A3 = range(8)
I_PS, I_PT, I_CT, I_KQX, I_BETA, I_V01, I_V02 = range(8, 15)
I_XMIN, I_XMAX, I_VL0, I_KQXL, I_DPTR = range(15, 20)
I_INVM = 20  # derived: 1/m
N_PLANT = 21

#: Units of every field, used in error messages and in the resolved scenario.
UNITS: dict[str, str] = {
    "A1": "m^2", "A2": "m^2", "m": "kg", "b": "N*s/m", "F_fc0": "N", "eta": "s/m",
    "G": "N", "A3": "m^2", "P_s": "Pa", "P_t": "Pa", "C_t": "m^5/(N*s)",
    "k_qx": "m^3/(s*V*sqrt(Pa))", "beta_e": "Pa", "stroke": "m", "x_start": "m",
    "V_dead1": "m^3", "V_dead2": "m^3", "V_L0": "m^3", "k_qxL": "m^3/(s*V*sqrt(Pa))",
    "dp_transition": "Pa", "P1_init": "Pa", "P2_init": "Pa", "P_L_init": "Pa",
}


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(name, value, UNITS.get(name, ""), "a finite number > 0")


def _nonnegative(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(name, value, UNITS.get(name, ""), "a finite number >= 0")


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of the drive cylinder, servo valve, mass and load cylinder.

    Defaults are the paper's Table 3 with the corrections of NOTES.md:
    ``P_s`` = 21 MPa (erratum #1; the printed 2.1 MPa is one parameter away),
    ``m`` = 1/θ1 = 175 kg and ``beta_e`` = θ3 = 7e8 Pa (Table 4 nominal values),
    a 1 m stroke starting 0.1 m from the cap end with 1e-4 m³ dead volume per
    chamber (#11), and the throttling load cylinder of NOTES.md.

    Positions ``x_p`` are measured from the start position (Eq 2 uses
    ``V01 + A1 x_p``), so the stroke spans ``[-x_start, stroke - x_start]``.

    Attributes
    ----------
    A1, A2 : float
        Cap-side and rod-side piston areas, m².
    m : float
        Lumped moving mass, kg.
    b : float
        Viscous damping coefficient, N·s/m.
    F_fc0 : float
        Coulomb friction level, N; friction is ``F_fc0·tanh(eta·ẋ_p)``.
    eta : float
        Friction smoothing slope, s/m.
    G : float
        Gravity force on the lumped mass along +x, N (Eq 1 adds it).
    A3 : float
        Load-cylinder area, m²; ``F_L = A3·P_L``.
    P_s, P_t : float
        Supply and tank pressures, Pa.
    C_t : float
        Internal leakage coefficient, m⁵/(N·s) (= m⁴·s/kg, NOTES.md #16).
    k_qx : float
        Drive valve flow gain k_q·k_x, m³/(s·V·√Pa).
    beta_e : float
        Effective bulk modulus of the oil, Pa.
    stroke : float
        Cylinder stroke, m.
    x_start : float
        Start position measured from the cap end, m.
    V_dead1, V_dead2 : float
        Dead volumes of chamber 1 and 2 (lines and end caps), m³.
    V_L0 : float
        Load-chamber volume at ``x_p = 0``, m³.
    k_qxL : float
        Load valve flow gain, m³/(s·V·√Pa).
    dp_transition : float
        Pressure difference below which the orifice flows of both valves turn
        laminar, Pa: the law is ``Δp/(Δp² + dp_transition²)^¼`` instead of
        ``sign(Δp)√|Δp|`` (0 gives the pure root; see ``dynamics.ssqrt``).
        The default 0.05 MPa changes no flow by more than 0.1 % above 1.1 MPa.
    P1_init, P2_init : float or None
        Initial chamber pressures, Pa.  ``None`` (default) puts the piston in
        static equilibrium with ``P2_init = P_s/2`` and P1 from the force balance.
    P_L_init : float or None
        Initial load-chamber pressure, Pa; ``None`` means ``P_t``.
    """

    A1: float = 5.0265e-3
    A2: float = 3.0631e-3
    m: float = 175.0
    b: float = 1.0e5
    F_fc0: float = 1.2e3
    eta: float = 10.0
    G: float = 1715.0
    A3: float = 3.8485e-3
    P_s: float = 2.1e7
    P_t: float = 0.0
    C_t: float = 0.0
    k_qx: float = 3.5635e-8
    beta_e: float = 7.0e8
    stroke: float = 1.0
    x_start: float = 0.1
    V_dead1: float = 1.0e-4
    V_dead2: float = 1.0e-4
    V_L0: float = 3.56e-3
    k_qxL: float = 3.5635e-8
    dp_transition: float = 5.0e4
    P1_init: float | None = None
    P2_init: float | None = None
    P_L_init: float | None = None

    def __post_init__(self) -> None:
        for name in ("A1", "A2", "m", "A3", "k_qx", "beta_e", "stroke", "V_dead1",
                     "V_dead2", "V_L0", "P_s"):
            _positive(name, float(getattr(self, name)))
        for name in ("b", "F_fc0", "eta", "C_t", "P_t", "k_qxL", "dp_transition"):
            _nonnegative(name, float(getattr(self, name)))
        if not math.isfinite(self.G):
            raise ConfigError("G", self.G, "N", "a finite number")
        if not self.P_t < self.P_s:
            raise ConfigError("P_t", self.P_t, "Pa", f"below P_s = {self.P_s} Pa")
        if not (0.0 <= self.x_start < self.stroke):
            raise ConfigError("x_start", self.x_start, "m", f"in [0, stroke = {self.stroke}) m")
        if self.A2 >= self.A1:
            raise ConfigError("A2", self.A2, "m^2", f"smaller than A1 = {self.A1} m^2 (single-rod cylinder)")
        if self.V_L0 - self.A3 * self.x_max <= 0:
            raise ConfigError(
                "V_L0", self.V_L0, "m^3",
                f"larger than A3*(stroke - x_start) = {self.A3 * self.x_max:.4g} m^3 "
                "so the load chamber keeps a volume over the whole stroke",
            )
        for name in ("P1_init", "P2_init"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and self.P_t <= v <= self.P_s):
                raise ConfigError(name, v, "Pa", f"a pressure in [P_t, P_s] = [{self.P_t}, {self.P_s}] Pa, or omitted")
        if self.P_L_init is not None and not (math.isfinite(self.P_L_init) and self.P_L_init >= self.P_t):
            raise ConfigError("P_L_init", self.P_L_init, "Pa", f"a pressure >= P_t = {self.P_t} Pa, or omitted")

    # Derived quantities -------------------------------------------------------
    @property
    def V01(self) -> float:
        """Chamber-1 volume at ``x_p = 0``, m³ (NOTES.md #11)."""
        return self.V_dead1 + self.A1 * self.x_start

    @property
    def V02(self) -> float:
        """Chamber-2 volume at ``x_p = 0``, m³ (NOTES.md #11)."""
        return self.V_dead2 + self.A2 * (self.stroke - self.x_start)

    @property
    def x_min(self) -> float:
        """Cap-end stop, m (relative to the start position)."""
        return -self.x_start

    @property
    def x_max(self) -> float:
        """Rod-end stop, m (relative to the start position)."""
        return self.stroke - self.x_start

    def initial_state(self) -> np.ndarray:
        """Initial state ``[x_p, ẋ_p, P1, P2, P_L]`` (m, m/s, Pa, Pa, Pa)."""
        p2 = 0.5 * (self.P_s + self.P_t) if self.P2_init is None else self.P2_init
        pl = self.P_t if self.P_L_init is None else self.P_L_init
        if self.P1_init is None:
            # Static balance of Eq 1 at rest: A1 P1 - A2 P2 - A3 P_L + G = 0.
            p1 = (self.A2 * p2 + self.A3 * pl - self.G) / self.A1
            p1 = min(max(p1, self.P_t), self.P_s)
        else:
            p1 = self.P1_init
        return np.array([0.0, 0.0, p1, p2, pl], dtype=np.float64)

    def pack(self) -> np.ndarray:
        """Flat float64 array for the compiled kernels (indices ``I_*``)."""
        p = np.empty(N_PLANT, dtype=np.float64)
        p[I_A1], p[I_A2], p[I_M], p[I_B] = self.A1, self.A2, self.m, self.b
        p[I_FFC0], p[I_ETA], p[I_G], p[I_A3] = self.F_fc0, self.eta, self.G, self.A3
        p[I_PS], p[I_PT], p[I_CT], p[I_KQX] = self.P_s, self.P_t, self.C_t, self.k_qx
        p[I_BETA], p[I_V01], p[I_V02] = self.beta_e, self.V01, self.V02
        p[I_XMIN], p[I_XMAX], p[I_VL0], p[I_KQXL] = self.x_min, self.x_max, self.V_L0, self.k_qxL
        p[I_DPTR] = self.dp_transition
        p[I_INVM] = 1.0 / self.m
        return p

    def replace(self, **changes: Any) -> "PlantParams":
        """A copy with ``changes`` applied (validated)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            name = sorted(unknown)[0]
            raise ConfigError(f"plant.{name}", changes[name], "", f"one of {sorted(UNITS)}")
        return dataclasses.replace(self, **changes)

    def scaled(self, **factors: float) -> "PlantParams":
        """A copy with fields multiplied by ``factors``, e.g. ``scaled(m=1.3)``."""
        return self.replace(**{k: getattr(self, k) * v for k, v in factors.items()})

    def to_dict(self) -> dict[str, float]:
        """Fields as a plain dict (``None`` entries left out)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}
