"""Errors raised by arfic."""

from __future__ import annotations

from typing import Any


class ConfigError(ValueError):
    """A configuration value is invalid.

    The message names the field, the value, its unit and what is allowed, so a
    user can fix a scenario file without reading the source.
    """

    def __init__(self, field: str, value: Any, unit: str, allowed: str) -> None:
        self.field = field
        self.value = value
        self.unit = unit
        self.allowed = allowed
        unit_txt = f" {unit}" if unit else ""
        text = repr(value)
        if len(text) > 120:  # a pasted megabyte stays one readable line
            text = text[:100] + f"… ({len(text)} characters)"
        super().__init__(f"{field} = {text}{unit_txt}: must be {allowed}")


class StrokeEndError(RuntimeError):
    """The piston reached an end of its stroke (used by the Python API)."""
