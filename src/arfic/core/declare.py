"""Declarations: each component's fields, units, defaults, bounds and packed layout, written once.

A component (the plant, a load model, the sensor profile, a controller's parameters, the
impedance layer) is a frozen dataclass whose fields are made with :func:`param`::

    @declared()
    class PlantParams:
        m: float = param(175.0, "kg", "positive", doc="Lumped moving mass", eq="Eq 1")

From that one declaration derive:

* validation (:meth:`validate`, run by the generated ``__post_init__``): every error is a
  :class:`~arfic.core.errors.ConfigError` naming the field (``controller.params.k1``), the value, the
  unit and what is allowed; a class may add cross-field checks in a ``_check(self)`` method;
* the scenario keys and their units (:func:`fields_of`, :func:`units_of`, used by
  :func:`arfic.simulation.config.build`) and the resolved scenario (``to_plain``);
* the packed layout read by the compiled kernels: :func:`slots` makes a ``NamedTuple`` *instance*
  of slot numbers (``p[PLANT.m]``), defined in the declaring module so that numba's disk cache
  can reload the functions that use it; :func:`pack` fills a flat float64 array by slot name and
  refuses a missing or unknown name, so no slot index is ever written by hand;
* the parameter reference in ``docs/parameters.md`` (:func:`markdown`).

A vector field (``size=3``) packs as ``name_0 … name_{n-1}``; a bool packs as 1.0/0.0.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import sys
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from arfic.core.errors import ConfigError

_KEY = "arfic"

#: Checks a field may name, with the phrase its error message uses.
CHECKS: dict[str, tuple[Callable[[float], bool], str]] = {
    "finite": (lambda v: True, "a finite number"),
    "positive": (lambda v: v > 0, "a finite number > 0"),
    "nonneg": (lambda v: v >= 0, "a finite number >= 0"),
    "fraction": (lambda v: 0.0 <= v < 1.0, "a fraction in [0, 1)"),
}


@dataclass(frozen=True)
class Param:
    """What a declaration says about one field (see :func:`param`)."""

    unit: str | tuple[str, ...] = ""
    check: str | None = "finite"
    doc: str = ""
    eq: str = ""
    size: int = 0
    choices: tuple[str, ...] = ()
    optional: bool = False
    packed: bool = True
    allowed: str = ""
    within: tuple[float, float] | None = None
    why: str = ""

    def unit_of(self, i: int | None = None) -> str:
        if isinstance(self.unit, tuple):
            return self.unit[i] if i is not None else ", ".join(self.unit)
        return self.unit


def param(
    default: Any,
    unit: str | tuple[str, ...] = "",
    check: str | None = "finite",
    *,
    doc: str = "",
    eq: str = "",
    size: int = 0,
    choices: Iterable[str] = (),
    optional: bool = False,
    packed: bool = True,
    allowed: str = "",
    within: tuple[float, float] | None = None,
    why: str = "",
    factory: Callable[[], Any] | None = None,
) -> Any:
    """A declared dataclass field.

    Parameters
    ----------
    default : any
        Default value (``None`` for an optional field).
    unit : str or tuple of str
        SI unit (one per entry for a vector field).
    check : {"finite", "positive", "nonneg", "fraction", "bool", None}
        The bound every (non-``None``) entry must meet; ``None`` checks nothing here.
    doc, eq : str
        Meaning of the field, and the paper's equation or table it comes from.
    size : int
        0 for a scalar; n for a vector of n numbers (given as a list, stored as a tuple).
    choices : iterable of str
        Allowed values of a string field.
    optional : bool
        ``None`` is allowed (the component then derives the value).
    packed : bool
        Whether the field has a slot in the component's packed layout.
    allowed : str
        Replaces the generated "what is allowed" phrase of error messages.
    within : (float, float), optional
        The closed range every value must lie in, in ``unit`` (a schedule: each of its values), and
        ``why``, the reason for it; both go into error messages and the parameter reference.
    factory : callable, optional
        ``default_factory`` of the field (for a nested declared component).
    """
    meta = {
        _KEY: Param(
            unit=unit,
            check=check,
            doc=doc,
            eq=eq,
            size=size,
            choices=tuple(choices),
            optional=optional,
            packed=packed,
            allowed=allowed,
            within=within,
            why=why,
        )
    }
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


_DECLARED: dict[type, tuple[tuple[dataclasses.Field, Param], ...]] = {}
_NAMED: dict[type, bool] = {}
_UNITS: dict[type, dict[str, str]] = {}


def declared_fields(cls_or_obj: Any) -> tuple[tuple[dataclasses.Field, Param], ...]:
    """The declared fields of a component, in order (looked up once per class: a class's fields are fixed)."""
    cls = cls_or_obj if isinstance(cls_or_obj, type) else type(cls_or_obj)
    got = _DECLARED.get(cls)
    if got is None:
        got = _DECLARED[cls] = tuple((f, f.metadata[_KEY]) for f in dataclasses.fields(cls) if _KEY in f.metadata)
    return got


def fields_of(cls: type) -> list[str]:
    """The scenario keys of a component: its constructor fields (labels excluded)."""
    return [f.name for f in dataclasses.fields(cls) if f.init and not (f.name == "name" and not f.compare)]


def units_of(cls: type) -> dict[str, str]:
    """Unit of every declared field, for messages and the resolved scenario."""
    got = _UNITS.get(cls)
    if got is None:
        got = _UNITS[cls] = {f.name: p.unit_of() for f, p in declared_fields(cls)}
    return dict(got)


def _prefix(obj: Any) -> str:
    name = getattr(obj, "name", None)
    if isinstance(name, str):
        cls = type(obj)
        named = _NAMED.get(cls)
        if named is None:
            named = _NAMED[cls] = any(f.name == "name" for f in dataclasses.fields(cls))
        if named:
            return name + "."
    return getattr(type(obj), "_prefix", "")


def _check_number(path: str, v: Any, p: Param, i: int | None = None) -> float:
    """``v`` as a float meeting ``p.check``, else a ConfigError in ``p``'s unit (entry ``i`` of a vector)."""
    if p.check == "bool":
        if not isinstance(v, (bool, np.bool_)):
            raise ConfigError(path, v, p.unit_of(i), p.allowed or "true or false")
        return bool(v)
    if type(v) is not float and (isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating))):
        raise ConfigError(path, v, p.unit_of(i), p.allowed or CHECKS.get(p.check or "finite")[1])
    x = float(v)
    if p.check is not None:
        ok, phrase = CHECKS[p.check]
        if not (math.isfinite(x) and ok(x)):
            if p.within is not None:  # the whole range at once, not a bound the range then refuses again
                phrase = f"a finite number {_within_phrase(p)}"
            raise ConfigError(path, v, p.unit_of(i), p.allowed or phrase)  # the value as given: 0, not 0.0
    return x


def _within_phrase(p: Param) -> str:
    lo, hi = p.within
    unit = f" {p.unit_of()}" if p.unit_of() else ""
    return f"within [{lo:g}, {hi:g}]{unit}" + (f" ({p.why})" if p.why else "")


def _check_within(path: str, v: Any, p: Param) -> None:
    """Each value of a number or a schedule (its ``values``) inside ``p.within``."""
    vals = getattr(v, "values", None)
    items = (
        [(path, v)]
        if vals is None
        else [(path, vals[0])]
        if len(vals) == 1
        else [(f"{path}.values[{i}]", x) for i, x in enumerate(vals)]
    )
    lo, hi = p.within
    for where, x in items:
        if not lo <= x <= hi:
            raise ConfigError(where, x, p.unit_of(), _within_phrase(p))


def validate(obj: Any) -> None:
    """Check every declared field of ``obj`` (normalising vectors to tuples of float), then ``_check``."""
    pre = _prefix(obj)
    for f, p in declared_fields(obj):
        v = getattr(obj, f.name)
        path = pre + f.name
        if v is None and p.optional:
            continue
        if p.choices:
            if v not in p.choices:
                raise ConfigError(path, v, p.unit_of(), p.allowed or " or ".join(repr(c) for c in p.choices))
        elif p.size:
            try:
                vals = tuple(v)
            except TypeError:
                raise ConfigError(path, v, p.unit_of(), f"a list of {p.size} numbers") from None
            if len(vals) != p.size:
                raise ConfigError(path, v, p.unit_of(), f"a list of {p.size} numbers")
            vals = tuple(_check_number(f"{path}[{i}]", x, p, i) for i, x in enumerate(vals))
            object.__setattr__(obj, f.name, vals)
        elif p.check is not None:
            _check_number(path, v, p)
        if p.within is not None:
            _check_within(path, v, p)
    check = getattr(obj, "_check", None)
    if check is not None:
        check()


def slot_names(cls: type) -> tuple[str, ...]:
    """The packed slots of a component's declared fields (vectors expanded, ``name_i``)."""
    out: list[str] = []
    for f, p in declared_fields(cls):
        if p.packed and not p.choices:
            out.extend(f"{f.name}_{i}" for i in range(p.size)) if p.size else out.append(f.name)
    return tuple(out)


def field_values(obj: Any) -> dict[str, float]:
    """``{slot: value}`` of the packed declared fields of ``obj`` (optional ``None`` fields left out)."""
    out: dict[str, float] = {}
    for f, p in declared_fields(obj):
        if not p.packed or p.choices:
            continue
        v = getattr(obj, f.name)
        if v is None:
            continue
        if p.size:
            out.update({f"{f.name}_{i}": float(x) for i, x in enumerate(v)})
        else:
            out[f.name] = float(v)
    return out


def slots(typename: str, module: str, *parts: Any) -> Any:
    """A ``NamedTuple`` instance of slot numbers: ``slots("ARC_P", __name__, COMMON_P, "k1 k2s1")``.

    ``parts`` are earlier slot tuples (their slots first, same numbers), strings of
    space-separated names, or iterables of names.  The tuple's type is set on ``module`` as
    ``_<typename>_t`` so that pickle, and with it numba's disk cache, can find it.
    """
    names: list[str] = []
    for part in parts:
        if hasattr(part, "_fields"):
            names.extend(part._fields)
        elif isinstance(part, str):
            names.extend(part.split())
        else:
            names.extend(part)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{typename}: slot names declared twice: {dup}")
    tname = f"_{typename}_t"
    base = collections.namedtuple(tname, names, module=module)
    # SlotLayout first among the bases: numba types the tuple as a layout of constants (arfic.core.slot_types)
    t = type(tname, (SlotLayout, base), {"__slots__": (), "__module__": module})
    setattr(sys.modules[module], tname, t)
    return t(*range(len(names)))


class SlotLayout(tuple):
    """Base of the tuples :func:`slots` makes: in compiled code ``LAYOUT.name`` is its slot number, a
    constant, and ``len(LAYOUT)`` too (:mod:`arfic.core.slot_types`)."""

    __slots__ = ()


def size(layout: Any) -> int:
    """Number of slots of a layout."""
    return len(layout)


def slot_values(a: Any, layout: Any) -> tuple:
    """``(a[layout[0]], a[layout[1]], …)``: the entries of a packed array in its layout's order, a tuple of
    scalars (in compiled code too, :mod:`arfic.core.slot_types`): ``Numbers(*slot_values(p, PLANT), …)``."""
    return tuple(a[i] for i in layout)


def pack(layout: Any, values: Mapping[str, float], out: np.ndarray | None = None) -> np.ndarray:
    """A float64 array with ``values[name]`` at ``layout.name``, every slot given exactly once."""
    names = layout._fields
    missing = [n for n in names if n not in values]
    extra = [n for n in values if n not in names]
    if missing or extra:
        raise ValueError(f"pack {type(layout).__name__}: missing {missing}, unknown {extra}")
    a = np.empty(len(names)) if out is None else out
    for n, i in zip(names, layout):
        a[i] = values[n]
    return a


def declared(prefix: str = "") -> Callable[[type], type]:
    """Class decorator: a frozen dataclass that validates itself from its declaration on construction.

    ``prefix`` is put before field names in error messages when the class has no ``name`` field.
    A ``__post_init__`` of the class runs after the declared checks and ``_check``.
    """

    def wrap(cls: type) -> type:
        cls._prefix = prefix
        post = cls.__dict__.get("__post_init__")

        def __post_init__(self) -> None:
            validate(self)
            if post is not None:
                post(self)

        cls.__post_init__ = __post_init__
        cls = dataclass(frozen=True)(cls)
        DECLARATIONS.append(cls)
        return cls

    return wrap


#: Every declared component, in import order (for the parameter reference).
DECLARATIONS: list[type] = []


@dataclass(frozen=True)
class Derived:
    """A number a component derives from its fields, packed after them: declared once (:func:`derived`)."""

    name: str
    unit: str
    doc: str
    value: Callable[[Any], float]


def derived(cls: type, *items: Derived) -> tuple[Derived, ...]:
    """Declare the derived numbers of component ``cls``, ``derived(PlantParams, Derived("inv_m", "1/kg",
    "1/m", lambda s: 1.0 / s.m), …)``: :func:`derived_values` computes them, :func:`markdown` lists them."""
    cls._derived = tuple(items)
    return cls._derived


def derived_values(obj: Any) -> dict[str, float]:
    """``{name: value}`` of the derived numbers of ``obj``, in declaration order."""
    return {d.name: float(d.value(obj)) for d in getattr(type(obj), "_derived", ())}


def markdown(cls: type) -> str:
    """A component's declaration as a Markdown table (field, default, unit, allowed, equation, meaning)."""
    lines = [
        f"### `{cls.__module__}.{cls.__qualname__}`",
        "",
        "| field | default | unit | allowed | paper | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for f, p in declared_fields(cls):
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = type(f.default_factory()).__name__ + "()"
        else:
            default = ""
        allowed = p.allowed or (
            " or ".join(repr(c) for c in p.choices)
            if p.choices
            else ("true or false" if p.check == "bool" else CHECKS[p.check or "finite"][1])
        )
        if p.within is not None:
            allowed = _within_phrase(p)
        if p.size:
            allowed = f"{p.size} × {allowed}"
        if p.optional:
            allowed += ", or omitted"
        doc = " ".join(p.doc.split()).replace("|", "\\|")
        lines.append(f"| `{f.name}` | {default!r} | {p.unit_of() or '–'} | {allowed} | {p.eq or '–'} | {doc} |")
    for d in getattr(cls, "_derived", ()):
        lines.append(f"| `{d.name}` | – | {d.unit or '–'} | derived | – | {d.doc} |")
    return "\n".join(lines) + "\n"


# Signals ----------------------------------------------------------------------------------------------

#: The unit of a dimensionless signal (a count, a flag): a unit must always be written.
DIMENSIONLESS = "1"


@dataclass(frozen=True)
class Signal:
    """One declared output signal of a component: its name, SI unit, meaning and paper equation; a state's
    ``initial`` value (in its unit) where the component integrates it (a load's own states)."""

    name: str
    unit: str | None
    doc: str = ""
    eq: str = ""
    initial: float = 0.0

    @property
    def stored_unit(self) -> str:
        """The unit written to a table file: the declared one, a dimensionless signal as ``""`` (as always)."""
        return "" if self.unit == DIMENSIONLESS else self.unit


def signal(name: str, unit: str | None = None, doc: str = "", *, eq: str = "", initial: float = 0.0) -> Signal:
    """A signal for :func:`signals`: ``signal("z1", "m/s", "Velocity error v - xs_dot", eq="Eq 16")``.

    ``unit`` is required (:data:`DIMENSIONLESS` for a count or a flag); :func:`signals` refuses a
    signal without one, or without a meaning, naming the component and the signal.  ``initial``: a
    state's value at the start of a run (a load's own states, :func:`arfic.plant.loads.register_load`).
    """
    return Signal(name, unit, doc, eq, float(initial))


class SignalLayout(SlotLayout):
    """Base of the tuples :func:`signals` makes: slot numbers, and the :class:`Signal` of each slot."""

    __slots__ = ()
    signals: tuple[Signal, ...] = ()
    owner: str = ""

    @property
    def units(self) -> dict[str, str]:
        """``{name: unit as stored}`` of the signals, in slot order."""
        return {s.name: s.stored_unit for s in self.signals}

    @property
    def docs(self) -> dict[str, str]:
        return {s.name: s.doc for s in self.signals}


def signals(typename: str, module: str, owner: str, *parts: Any) -> Any:
    """A component's output signals, declared once: slot numbers (as :func:`slots`) that know each
    signal's unit and meaning, e.g. ``signals("MY_DIAG", __name__, "controller 'sliding'", DIAG,
    signal("s", "m/s", "Sliding variable"))``.

    ``parts`` are earlier signal layouts (their signals first, at the same slot numbers) and
    :class:`Signal` s.  A signal without a unit or a meaning, or a name given twice, is refused here,
    at definition time, with a :class:`TypeError` naming ``owner`` and the signal.
    """
    sigs: list[Signal] = []
    for part in parts:
        if isinstance(part, SignalLayout):
            sigs.extend(part.signals)
        elif isinstance(part, Signal):
            sigs.append(part)
        else:
            raise TypeError(f"{owner}: {part!r} is not a signal (declare it with arfic.core.declare.signal)")
    for s in sigs:
        if not (isinstance(s.unit, str) and s.unit.strip()):
            raise TypeError(
                f"{owner}: signal {s.name!r} is declared without a unit: give its SI unit "
                f"(e.g. 'm/s'; a count or a flag: {DIMENSIONLESS!r})"
            )
        if not s.doc.strip():
            raise TypeError(f"{owner}: signal {s.name!r} is declared without a meaning (doc)")
    names = [s.name for s in sigs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise TypeError(f"{owner}: signals declared twice: {dup}")
    taken = sorted(set(names) & {"signals", "owner", "units", "docs"})
    if taken:
        raise TypeError(f"{owner}: {taken} cannot be signal names (attributes of the layout)")
    tname = f"_{typename}_t"
    base = collections.namedtuple(tname, names, module=module)
    # SlotLayout among the bases: compiled code reads LAYOUT.name as a constant (arfic.core.slot_types)
    t = type(
        tname,
        (SignalLayout, base),
        {"__slots__": (), "__module__": module, "signals": tuple(sigs), "owner": owner},
    )
    setattr(sys.modules[module], tname, t)
    layout = t(*range(len(names)))
    SIGNAL_DECLARATIONS.append((typename, module, layout))
    return layout


#: Every signal layout, in import order (for the signal reference): ``(typename, module, layout)``.
SIGNAL_DECLARATIONS: list[tuple[str, str, Any]] = []


def signal_markdown(typename: str, module: str, layout: Any) -> str:
    """A signal layout as a Markdown table (signal, unit, paper, meaning)."""
    lines = [
        f"### `{module}.{typename}`: {layout.owner}",
        "",
        "| signal | unit | paper | meaning |",
        "|---|---|---|---|",
    ]
    for s in layout.signals:
        doc = " ".join(s.doc.split()).replace("|", "\\|")
        lines.append(f"| `{s.name}` | {s.unit} | {s.eq or '–'} | {doc} |")
    return "\n".join(lines) + "\n"
