"""The controller interface and the data layouts shared with the compiled path.

A controller is any object with ``reset()`` and ``step(measurement, reference)
-> valve voltage`` (:class:`Controller`).  The simulator accepts any such
object; the built-in controllers derive from :class:`CompiledController`,
whose ``step`` calls the same compiled kernel (:func:`arfic.control.kernel.
controller_step`) that the fast simulation loop inlines: one source of truth.

Layouts (all SI):

* measurement, ``float64[N_MEAS]`` (slots :data:`MEAS`): ``t`` [s], ``x_p`` [m], ``v`` [m/s],
  ``P1`` [Pa], ``P2`` [Pa], ``F_L`` [N].  A missing value is NaN; the built-in
  controllers then latch their fault (safe output until ``reset()``), whichever
  channel it is, since a rig with a dead sensor must stop.
* reference, ``float64[N_REF]`` (:data:`REF`): desired velocity ẋ_d [m/s] and its first and
  second derivatives ẍ_d [m/s²], x⃛_d [m/s³].
* diagnostics, ``float64[N_DIAG]`` (:data:`DIAG`): written by each step.
* parameters: the slots of :data:`CTRL_P` (``dt`` [s], ``u_max`` [V], ``u_safe`` [V]), then
  the controller's own (each controller's layout starts with ``CTRL_P``).
* state: :data:`CTRL_S` (``fault``, 1.0 = faulted), then the controller's own.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from arfic.declare import slots

#: Measurement channels (``float64[N_MEAS]``, SI); a missing value is NaN.
MEAS = slots("MEAS", __name__, "t x_p v P1 P2 F_L")
N_MEAS = len(MEAS)
MEASUREMENT_NAMES = MEAS._fields

#: Reference: ẋ_d [m/s] and its first two derivatives [m/s², m/s³].
REF = slots("REF", __name__, "xd_dot xd_ddot xd_dddot")
N_REF = len(REF)

#: Diagnostics written by every step (the record's columns of the same names): regulated command
#: ẋ_s [m/s] and its derivatives, estimates θ̂1 [1/kg], θ̂2 [N/kg], θ̂3 [Pa], the latched fault
#: (1.0), the output before saturation [V], the estimated Ḟ_L [N/s], the impedance m_c [kg] and
#: b_c [N·s/m] in use, and the velocity error z1 = v − ẋ_s [m/s].
DIAG = slots("DIAG", __name__, "xs_dot xs_ddot xs_dddot theta1 theta2 theta3 fault u_raw FL_dot m_c b_c z1")
N_DIAG = len(DIAG)
DIAG_NAMES = DIAG._fields

#: The parameter slots every controller starts with: control period [s], valve-voltage limit [V],
#: output after a fault [V].
CTRL_P = slots("CTRL_P", __name__, "dt u_max u_safe")
#: The state slot every controller starts with: the latched fault flag (1.0 = faulted).
CTRL_S = slots("CTRL_S", __name__, "fault")

# Controller kinds understood by the compiled dispatch.
K_OPEN_LOOP, K_PI, K_ARC, K_ARFIC = 0, 1, 2, 3


@runtime_checkable
class Controller(Protocol):
    """What the simulator needs from a controller."""

    def reset(self) -> None:
        """Return to the initial state."""

    def step(self, measurement: np.ndarray, reference: np.ndarray) -> float:
        """One control period: measurement and reference in, valve voltage [V] out."""


def _as_f64(a: Any, n: int, what: str) -> np.ndarray:
    """``a`` as the one array type the kernel is compiled for: float64, C-contiguous, writable.

    A read-only or strided array (``np.frombuffer`` of a packet, a column of a
    table) is copied: passed as it is, it would compile a new specialisation of
    the kernel for seconds inside the call.
    """
    if (type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (n,) and a.flags.c_contiguous
            and a.flags.writeable and a.flags.aligned):
        return a
    arr = np.array(a, dtype=np.float64).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{what} must have {n} entries, got shape {np.shape(a)}")
    return arr


class CompiledController:
    """Base of the built-in controllers: state in arrays, step in compiled code.

    Subclasses build ``params``, the initial ``state`` and (ARFIC) the packed
    fuzzy system, and set ``kind``.  ``step`` then costs one compiled call.

    Attributes
    ----------
    diag : ndarray
        Diagnostics of the last step (slots :data:`DIAG`).
    """

    kind: int = K_OPEN_LOOP

    def __init__(self, params: np.ndarray, state0: np.ndarray, fuzzy: np.ndarray | None = None) -> None:
        self._params = np.ascontiguousarray(params, dtype=np.float64)
        self._state0 = np.ascontiguousarray(state0, dtype=np.float64).copy()
        self._fuzzy = np.zeros(1) if fuzzy is None else np.ascontiguousarray(fuzzy, dtype=np.float64)
        self.state = self._state0.copy()
        self.diag = np.zeros(N_DIAG)
        from arfic.control.kernel import controller_step  # compiled on first use

        self._kernel = controller_step

    # The arrays handed to the compiled simulation loop.
    @property
    def params(self) -> np.ndarray:
        return self._params

    @property
    def fuzzy(self) -> np.ndarray:
        return self._fuzzy

    @property
    def initial_state(self) -> np.ndarray:
        return self._state0.copy()

    @property
    def dt(self) -> float:
        """Control period, s."""
        return float(self._params[CTRL_P.dt])

    @property
    def fault(self) -> bool:
        """True once a non-finite input has latched the safe output (cleared by reset)."""
        return bool(self.state[CTRL_S.fault] != 0.0)

    def reset(self) -> None:
        self.state[:] = self._state0
        self.diag[:] = 0.0

    def step(self, measurement: Any, reference: Any) -> float:
        """One control period; returns the valve voltage [V], already limited."""
        m = _as_f64(measurement, N_MEAS, "measurement")
        r = _as_f64(reference, N_REF, "reference")
        return self._kernel(self.kind, self._params, self.state, self._fuzzy, m, r, self.diag)

    def get_state(self) -> np.ndarray:
        """A copy of the internal state (for :meth:`set_state`)."""
        return self.state.copy()

    def set_state(self, state: np.ndarray) -> None:
        """Restore a state saved by :meth:`get_state`."""
        s = np.asarray(state, dtype=np.float64)
        if s.shape != self.state.shape:
            raise ValueError(f"state must have shape {self.state.shape}, got {s.shape}")
        self.state[:] = s
