"""Load models acting on the lumped mass, behind one interface.

Every model is a frozen dataclass with a ``kind`` and ``pack()``; the packed
array (``[kind, …]``) is what the compiled right-hand side reads, so the
Python API and the fast path evaluate the same code (``load_force`` and
``load_pressure_rate`` in :mod:`arfic.plant.dynamics`).

* :class:`ThrottlingCylinder` — the paper's load cylinder as modelled in
  NOTES.md: its chamber is compressed by the moving mass and vents to tank
  through the load valve, whose opening is proportional to ``|u_L|``::

      dP_L/dt = β_e / (V_L0 − A3·x_p) · [A3·ẋ_p − k_qxL·|u_L|·ssqrt(P_L − P_t)]
      F_L = A3·P_L

  (``ssqrt`` is the signed square root, so flow reverses with the pressure
  difference).  ``u_L(t)`` is a schedule in volts; A3, V_L0 and k_qxL are
  plant parameters.
* :class:`SpringDamper` — a contact environment at ``contact_position``:
  ``F_L = max(0, k·(x_p − x_c) + c·ẋ_p)`` for ``x_p > x_c``, else 0 (it can push,
  never pull).
* :class:`PrescribedForce` — ``F_L(t)`` given as a schedule, N.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from arfic.declare import declared, param
from arfic.schedule import Schedule

LOAD_CYLINDER, LOAD_SPRING_DAMPER, LOAD_FORCE = 0, 1, 2


@dataclass(frozen=True)
class ThrottlingCylinder:
    """The throttling load cylinder of NOTES.md, driven by a valve command schedule.

    Parameters
    ----------
    u_L : Schedule
        Load-valve command, V (the paper uses negative values: −0.7 V … −3.5 V;
        the opening is proportional to ``|u_L|``, a smaller opening gives a
        larger force).
    """

    u_L: Schedule = field(default_factory=lambda: Schedule.constant(-2.0, name="load.u_L"))
    kind: int = field(default=LOAD_CYLINDER, init=False, repr=False)

    def pack(self) -> np.ndarray:
        return np.concatenate(([float(LOAD_CYLINDER)], self.u_L.pack()))

    def to_dict(self) -> dict:
        return {"kind": "cylinder", "u_L": self.u_L.to_dict()}


@declared(prefix="load.")
class SpringDamper:
    """A one-sided spring–damper contact: F_L = max(0, k·(x_p − x_c) + c·ẋ_p) for x_p > x_c."""

    stiffness: float = param(1.0e6, "N/m", "positive", doc="Contact stiffness k")
    damping: float = param(1.0e3, "N*s/m", "nonneg", doc="Contact damping c")
    contact_position: float = param(0.05, "m", doc="Position x_c where contact starts (same frame as x_p)")
    kind: int = field(default=LOAD_SPRING_DAMPER, init=False, repr=False)

    def pack(self) -> np.ndarray:
        return np.array([float(LOAD_SPRING_DAMPER), self.stiffness, self.damping, self.contact_position])

    def to_dict(self) -> dict:
        return {"kind": "spring_damper", "stiffness": self.stiffness, "damping": self.damping,
                "contact_position": self.contact_position}


@dataclass(frozen=True)
class PrescribedForce:
    """A load force given as a function of time.

    Parameters
    ----------
    force : Schedule
        F_L(t), N (positive opposes positive motion, as in Eq 1).
    """

    force: Schedule = field(default_factory=lambda: Schedule.constant(0.0, name="load.force"))
    kind: int = field(default=LOAD_FORCE, init=False, repr=False)

    def pack(self) -> np.ndarray:
        return np.concatenate(([float(LOAD_FORCE)], self.force.pack()))

    def to_dict(self) -> dict:
        return {"kind": "force", "force": self.force.to_dict()}


LoadModel = ThrottlingCylinder | SpringDamper | PrescribedForce
