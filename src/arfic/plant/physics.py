"""Plant physics shared by the plant and the controllers' models, each written once (compiled, SI).

The plant (:func:`arfic.plant.dynamics.derivatives`) and the model-based controllers (ARC's law and
its pressure observer, the PI feed-forward) evaluate these same functions on their own numbers (the
true plant, or the nominal model and measurements).
"""

from __future__ import annotations

import math

from arfic.cache import njit


@njit(cache=True, inline="always")
def friction(F_fc0: float, eta: float, v: float) -> tuple[float, float]:
    """Coulomb friction of Eq 1, F_fc = F_fc0·tanh(η v) [N], and its slope dF_fc/dv [N·s/m]."""
    th = math.tanh(eta * v)
    return F_fc0 * th, F_fc0 * eta * (1.0 - th * th)


@njit(cache=True, inline="always")
def chamber_volumes(V01: float, V02: float, A1: float, A2: float, x: float) -> tuple[float, float]:
    """Chamber volumes of Eq 2 at piston position ``x`` [m]: V1 = V01 + A1 x, V2 = V02 − A2 x [m³]."""
    return V01 + A1 * x, V02 - A2 * x


@njit(cache=True, inline="always")
def valve_drops(forward: bool, P1: float, P2: float, P_s: float, P_t: float) -> tuple[float, float]:
    """Pressure drops across the drive valve's two metering edges (Eqs 3–4) [Pa].

    ``forward`` (u ≥ 0): chamber 1 from supply, chamber 2 to tank, (P_s − P1, P2 − P_t);
    otherwise chamber 1 to tank and chamber 2 from supply, (P1 − P_t, P_s − P2).
    """
    if forward:
        return P_s - P1, P2 - P_t
    return P1 - P_t, P_s - P2


@njit(cache=True, inline="always")
def ssqrt(d: float, d_tr: float) -> float:
    """Orifice law: signed square root sign(d)·√|d| [√Pa], so flow reverses with Δp.

    With ``d_tr > 0`` the root is regularised as ``d / (d² + d_tr²)^¼``: equal
    to the signed root to a relative 1e-3 for |d| > 22·d_tr, linear (laminar)
    near d = 0, and smooth everywhere, so that fixed-step RK4 keeps its fourth
    order when a pressure difference crosses zero (a pure root has an infinite
    slope there).  ``d_tr = 0`` gives the pure signed root.
    """
    if d_tr > 0.0:
        return d / math.sqrt(math.sqrt(d * d + d_tr * d_tr))
    return math.sqrt(d) if d >= 0.0 else -math.sqrt(-d)
