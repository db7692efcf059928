"""Errors raised by arfic."""

from __future__ import annotations

import numbers
import re
from typing import Any

# C0 and C1 controls, DEL, and the Unicode line and paragraph separators: what could end a line
# or move the cursor on a terminal (a key "x\rarfic: error: ..." forged a second error line)
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]")
_ESCAPES = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def one_line(text: str) -> str:
    """``text`` with every control character escaped (``\\n``, ``\\r``, ``\\x07``, ``\\u2028``): one
    printable line whatever a file's keys, values or names hold.  Every ``arfic: error:``, ``note:`` and
    ``warning:`` line goes through it."""
    return _CONTROL.sub(
        lambda m: (
            _ESCAPES.get(m.group(0))
            or (f"\\x{ord(m.group(0)):02x}" if ord(m.group(0)) < 0x100 else f"\\u{ord(m.group(0)):04x}")
        ),
        str(text),
    )


class ConfigError(ValueError):
    """A configuration value is invalid.

    The message names the field, the value, its unit and what is allowed, so a
    user can fix a scenario file without reading the source: ``[SOURCE: ]FIELD = VALUE UNIT: must be
    ALLOWED[ (CONTEXT)]``, ``source`` the file the value came from, ``context`` where in it (a sweep's
    point and its inputs).
    """

    def __init__(self, field: str, value: Any, unit: str, allowed: str, *, source: str = "", context: str = "") -> None:
        self.field = field
        self.value = value
        self.unit = unit
        self.allowed = allowed
        self.source = source
        self.context = context
        if type(value).__module__ == "numpy" and getattr(value, "ndim", None) == 0:
            value = value.item()  # 2.5, not np.float64(2.5)
        text = repr(value)
        if len(text) > 120:  # a pasted megabyte stays one readable line
            text = text[:100] + f"… ({len(text)} characters)"
        if not unit:
            msg = f"{field} = {text}: must be {allowed}"
        elif _numeric(value):
            msg = f"{field} = {text} {unit}: must be {allowed}"
        else:  # the unit belongs to the number asked for, not to a string, a table, true/false...
            msg = f"{field} = {text}: must be {allowed}, in {unit}"
        if context:  # after the unit, which belongs to the value
            msg += f" ({context})"
        if source:
            msg = f"{source}: {msg}"
        super().__init__(msg)


def _numeric(value: Any) -> bool:
    """A number (not true/false) or a non-empty list of numbers: what a unit can follow."""
    if isinstance(value, (list, tuple)):
        return bool(value) and all(_numeric(v) for v in value)
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


class ConfigNote(UserWarning):
    """A scenario setting that is ignored, with the reason (the command line prints it as one note line)."""


class StrokeEndError(RuntimeError):
    """The piston reached an end of its stroke (used by the Python API)."""


def message(kind: str, text: Any) -> str:
    """The command line's ``arfic: error: …`` (``note``, ``warning``) line, control characters escaped."""
    return f"arfic: {kind}: {one_line(str(text))}"


class MissingExtra(ModuleNotFoundError):
    """An optional dependency is not installed; the message names the extra that installs it (the command
    line prints it as one ``arfic: error:`` line, exit 2)."""


def need(module: str, extra: str):
    """Import an optional dependency, or raise :class:`MissingExtra` naming the extra which installs it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        raise MissingExtra(
            f"{module} is not installed; it comes with arfic's '{extra}' extra: "
            f"pip install -e '.[{extra}]' in a checkout (or, from a wheel, "
            f"pip install 'dist/arfic-VERSION-py3-none-any.whl[{extra}]')",
            name=e.name,
        ) from None
