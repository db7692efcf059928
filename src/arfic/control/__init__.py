"""Controllers: ARC (Sec. 4), ARFIC (Secs. 3–5) and the baselines, all behind one compiled kernel.

``make_controller(kind, **kwargs)`` builds one by name for the scenario layer:
"open_loop", "pi", "arc", "drc", "arfic", "fixed_impedance".
"""

from __future__ import annotations

import inspect
from typing import Any

from arfic.control.arc import ARC, DRC, ARCParams, alpha2_terms
from arfic.control.arfic import ARFIC, FixedImpedanceARC
from arfic.control.base import CompiledController, Controller
from arfic.control.impedance import ImpedanceParams
from arfic.control.open_loop import OpenLoop
from arfic.control.pi import PIParams, PIVelocity
from arfic.errors import ConfigError

CONTROLLERS: dict[str, type[CompiledController]] = {
    "open_loop": OpenLoop, "pi": PIVelocity, "arc": ARC, "drc": DRC, "arfic": ARFIC,
    "fixed_impedance": FixedImpedanceARC,
}


def make_controller(kind: str, **kwargs: Any) -> CompiledController:
    """Build the controller named ``kind`` with the constructor keywords ``kwargs``.

    Raises
    ------
    ConfigError
        Unknown name, or a keyword the controller does not take.
    """
    cls = CONTROLLERS.get(kind)
    if cls is None:
        raise ConfigError("controller.kind", kind, "", f"one of {sorted(CONTROLLERS)}")
    allowed = [n for n in inspect.signature(cls.__init__).parameters if n != "self"]
    for key in kwargs:
        if key not in allowed:
            raise ConfigError(f"controller.{key}", kwargs[key], "", f"one of {allowed} for '{kind}'")
    return cls(**kwargs)


__all__ = ["ARC", "ARCParams", "ARFIC", "CONTROLLERS", "CompiledController", "Controller", "DRC",
           "FixedImpedanceARC", "ImpedanceParams", "OpenLoop", "PIParams", "PIVelocity",
           "alpha2_terms", "make_controller"]
