"""The impedance layer of ARFIC (paper Sec. 3, Eqs 9–10, NOTES.md #12–#15).

With w = ė_x (the velocity correction) the impedance rule of Eq 9,
m_c ë_x + b_c ė_x = e_F, reads (NOTES #13)

    ẇ = (e_F − b_c w) / m_c,   ẋ_s = ẋ_d − w,   ẍ_s = ẍ_d − ẇ,
    x⃛_s = x⃛_d − (ė_F − b_c ẇ) / m_c.

Force deviation with a continuous deadzone (NOTES #14): with e = F_L − F_Ln and
the band β·|F_Ln| (β = ``band``, 10 % by default)

    e_F = e − sign(e)·β|F_Ln|  if |e| > β|F_Ln|,  else 0,

and ė_F = Ḟ_L outside the band, 0 inside (Ḟ_L from the controller's filter).

Discretisation (NOTES #15): Eq 9 is integrated exactly over one control period
T with e_F held (zero-order hold), a = b_c/m_c:

    w_{k+1} = e^{−aT} w_k + (1 − e^{−aT}) e_F,k / b_c,

stable for every a > 0 (forward Euler, w_{k+1} = (1 − aT) w_k + T e_F/m_c, is
unstable for aT > 2; Table 6 reaches aT = 2.5 at 1 kHz).

m_c and b_c come either from the fuzzy system (Eq 10: V_c from ẋ_d, F_c from
F_Ln, both normalised with Table 6's ranges; outputs M, B ∈ [0, 1] scaled to
[m_c,min, m_c,max] and [b_c,min, b_c,max]) or are fixed (``mode="fixed"``).
Before ``t_enable`` the layer is off (ẋ_s = ẋ_d, w held at 0), so it engages
bumplessly from w = 0.  When ẋ_d varies, the fuzzy m_c, b_c vary with it;
x⃛_s neglects their rate (they are piecewise constant in the paper's tests).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from numba import njit

from arfic.errors import ConfigError
from arfic.fuzzy.paper import ImpedanceScaling

IMP_FIXED, IMP_FUZZY = 0.0, 1.0


@dataclass(frozen=True)
class ImpedanceParams:
    """Parameters of the impedance layer (Table 6 defaults).

    Attributes
    ----------
    F_Ln : float
        Nominal load force F_L,d = F_Ln "measured in advance" (NOTES #12), N.  The
        default, 17 950 N, is NOTES.md's steady force at 0.02 m/s and −1 V; set it
        from a calibration run for any other operating point.
    mode : {"fuzzy", "fixed"}
        Where m_c, b_c come from: the fuzzy system (Eq 10) or ``m_c``, ``b_c`` below.
    m_c, b_c : float
        Fixed impedance mass [kg = N·s²/m] and damping [N·s/m] (mode "fixed");
        defaults are the centres of Table 6's ranges, 600 kg and 5.5e5 N·s/m.
    band : float
        Relative deadzone half-width β of the force deviation (NOTES #14), in [0, 1).
    t_enable : float
        Time from which the layer acts, s.  With the default 0 and a load that
        starts far from F_Ln (an empty load chamber: e_F ≈ −F_Ln) the layer
        first speeds the command up hard (ẍ_s ≈ F_Ln/m_c); start at the
        nominal force (scenario ``[calibration] start_at_nominal_force``) or
        enable it once the load has built up.
    scaling : ImpedanceScaling
        Ranges of Eq 10 (Table 6): V_c from ẋ_d, F_c from F_Ln, m_c and b_c from M, B.
    """

    F_Ln: float = 17950.0
    mode: str = "fuzzy"
    m_c: float = 600.0
    b_c: float = 5.5e5
    band: float = 0.10
    t_enable: float = 0.0
    scaling: ImpedanceScaling = field(default_factory=ImpedanceScaling)
    name: str = field(default="impedance", compare=False)

    def __post_init__(self) -> None:
        n = self.name
        if not math.isfinite(self.F_Ln):
            raise ConfigError(f"{n}.F_Ln", self.F_Ln, "N", "a finite force")
        if self.mode not in ("fuzzy", "fixed"):
            raise ConfigError(f"{n}.mode", self.mode, "", "'fuzzy' or 'fixed'")
        for key, unit in (("m_c", "kg"), ("b_c", "N*s/m")):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{n}.{key}", v, unit, "a finite number > 0")
        if not (math.isfinite(self.band) and 0.0 <= self.band < 1.0):
            raise ConfigError(f"{n}.band", self.band, "", "a fraction in [0, 1)")
        if not (math.isfinite(self.t_enable) and self.t_enable >= 0):
            raise ConfigError(f"{n}.t_enable", self.t_enable, "s", "a finite time >= 0")
        if not isinstance(self.scaling, ImpedanceScaling):
            raise ConfigError(f"{n}.scaling", self.scaling, "", "an arfic.fuzzy.ImpedanceScaling")

    def values(self) -> tuple[float, ...]:
        """The packed entries, in ``I_*`` order of :mod:`arfic.control.arfic`."""
        sc = self.scaling
        return (IMP_FUZZY if self.mode == "fuzzy" else IMP_FIXED, self.F_Ln, self.m_c, self.b_c,
                self.band, self.t_enable, sc.v_min, sc.v_max, sc.f_min, sc.f_max,
                sc.m_min, sc.m_max, sc.b_min, sc.b_max)


@njit(cache=True, inline="always")
def force_deviation(F_L, F_L_dot, F_Ln, band):
    """(e_F [N], ė_F [N/s]) with the continuous deadzone of NOTES #14."""
    e = F_L - F_Ln
    half = band * abs(F_Ln)
    if e > half:
        return e - half, F_L_dot
    if e < -half:
        return e + half, F_L_dot
    return 0.0, 0.0


@njit(cache=True, inline="always")
def impedance_outputs(w, e_F, e_F_dot, m_c, b_c, xd, xd_d1, xd_d2):
    """Regulated command (ẋ_s, ẍ_s, x⃛_s) from Eq 9 in the form of NOTES #13."""
    w_dot = (e_F - b_c * w) / m_c
    return xd - w, xd_d1 - w_dot, xd_d2 - (e_F_dot - b_c * w_dot) / m_c


@njit(cache=True, inline="always")
def impedance_advance(w, e_F, m_c, b_c, T):
    """w after one period T with e_F held: the exact solution of Eq 9 (NOTES #15)."""
    decay = math.exp(-b_c / m_c * T)
    return decay * w + (1.0 - decay) * e_F / b_c
