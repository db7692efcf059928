"""What a sweep runs: grids (``--vary``), distributions (``--sample``), seeds and pass criteria.

A sweep is a list of *points*, each a complete scenario mapping.  The grid of
``--vary`` keys is expanded in ``itertools.product`` order (first key slowest);
each grid point gets ``n`` samples (sample index fastest), so point ``i`` is
grid point ``i // n``, sample ``i % n``.

Seeds (``docs/sweeps.md``): the sweep's root seed (``--seed``, default the
scenario's ``seed``) seeds :class:`numpy.random.SeedSequence`; point ``i`` uses
the child with spawn key ``(i,)``.  Its scenario ``seed`` (the sensor noise) is
the child's first 32-bit state word, and the value of the ``k``-th ``--sample``
key is the distribution's ``ppf`` of one uniform draw of a PCG64 generator
seeded by the grandchild with spawn key ``(i, k)`` (inverse-transform sampling).
So a point is reproducible alone, and no result depends on the number of
workers or the order in which points finish.

Operators (item "no silent meaning changes"):

``KEY=V``
    set the value; refused when ``KEY`` holds a table or a list (a schedule such
    as ``load.u_L = {times, values}``), with what it would replace;
``KEY:=V``
    replace whatever is there (the notice says what was replaced);
``KEY*=F``
    multiply the number, or every value of the schedule or list, by ``F``.

Keys are dotted (``plant_scale.m``) and may index lists (``load.u_L.values[1]``).
"""

from __future__ import annotations

import collections.abc
import copy
import functools
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from arfic.core.errors import ConfigError
from arfic.sweep.seeds import seeds_and_uniforms

_PART = r"[A-Za-z_][A-Za-z0-9_]*(\[\d+\])*"
_KEY = re.compile(rf"^{_PART}(\.{_PART})*$")
_INT = re.compile(r"^[+-]?\d+$")
_OP = re.compile(r"^(?P<key>[^=:*]*?)\s*(?P<op>:=|\*=|=)(?P<rhs>.*)$", re.S)
_DIST = re.compile(r"^\s*(?P<name>[a-z]+)\s*\((?P<args>[^()]*)\)\s*$")

#: Distributions of ``--sample``: name -> (parameter names, scipy.stats mapping as text).
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], str]] = {
    "uniform": (("a", "b"), "scipy.stats.uniform(loc=a, scale=b - a): uniform on [a, b]"),
    "normal": (("mu", "sigma"), "scipy.stats.norm(loc=mu, scale=sigma)"),
    "lognormal": (("mu", "sigma"), "scipy.stats.lognorm(s=sigma, scale=exp(mu)): log of it is normal(mu, sigma)"),
    "truncnormal": (
        ("mu", "sigma", "a", "b"),
        "scipy.stats.truncnorm((a - mu)/sigma, (b - mu)/sigma, loc=mu, scale=sigma): normal(mu, sigma) cut to [a, b]",
    ),
}

#: Points of one sweep: drawn up front (a few µs each), each point's scenario built when it is sent;
#: a bigger study is several sweeps (--seed).
MAX_POINTS = 100_000

#: Up to this many points (or grid points), every one is validated before the first run; beyond it
#: :func:`expand` validates every value of every ``--vary`` key and the extreme draws of every
#: ``--sample`` key (about 1.6 ms a validation); a point that still fails is its row's config_error ([D30]).
FULL_CHECK = 100

#: Pass-criterion comparison operators.
_CMP = {"<=": lambda a, b: a <= b, ">=": lambda a, b: a >= b, "<": lambda a, b: a < b, ">": lambda a, b: a > b}
_REQ = re.compile(r"^\s*(?P<metric>[A-Za-z_][A-Za-z0-9_]*)\s*(?P<op><=|>=|<|>)\s*(?P<num>\S+)\s*$")


def parse_value(text: str) -> Any:
    """``"3"`` -> 3, ``"-0.7"``/``"1e-3"`` -> float, ``"true"``/``"false"`` -> bool, else the string."""
    s = text.strip()
    if len(s) >= 2 and s[0] == s[-1] and s[0] in "'\"":
        return s[1:-1]
    if _INT.match(s):
        return int(s)
    try:
        return float(s)
    except ValueError:
        pass
    if s.lower() in ("true", "false"):
        return s.lower() == "true"
    return s


def _split(option: str, item: str, example: str) -> tuple[str, str, str]:
    m = _OP.match(item) if isinstance(item, str) else None
    if m is None:
        raise ConfigError(option, item, "", f"KEY=..., KEY:=... or KEY*=... (e.g. {example})")
    key, op, rhs = m["key"].strip(), m["op"], m["rhs"].strip()
    if not _KEY.match(key):
        raise ConfigError(
            f"{option} {key or '(empty key)'}",
            item,
            "",
            "a dotted scenario key such as plant_scale.m, load.u_L or load.u_L.values[1]",
        )
    return key, op, rhs


@dataclass(frozen=True)
class Vary:
    """One ``--vary`` key: its operator and grid values."""

    key: str
    op: str
    values: tuple

    @property
    def column(self) -> str:
        """The results column: the key, with ``*`` for a scale factor."""
        return self.key + "*" if self.op == "*=" else self.key


@dataclass(frozen=True)
class Sample:
    """One ``--sample`` key: its operator and distribution."""

    key: str
    op: str
    dist: str
    params: tuple[float, ...]

    @property
    def column(self) -> str:
        return self.key + "*" if self.op == "*=" else self.key

    def frozen(self):
        """The scipy.stats frozen distribution (see :data:`DISTRIBUTIONS`)."""
        return _frozen(self.dist, self.params)

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Quantiles at ``u`` (:func:`ppf`)."""
        return ppf(self.dist, self.params, u)

    def text(self) -> str:
        return f"{self.key}{self.op}{self.dist}({', '.join(repr(v) for v in self.params)})"


@functools.lru_cache(maxsize=64)
def _frozen(dist: str, p: tuple[float, ...]):
    from scipy import stats

    if dist == "uniform":
        return stats.uniform(loc=p[0], scale=p[1] - p[0])
    if dist == "normal":
        return stats.norm(loc=p[0], scale=p[1])
    if dist == "lognormal":
        return stats.lognorm(s=p[1], scale=math.exp(p[0]))
    mu, sigma, a, b = p
    return stats.truncnorm((a - mu) / sigma, (b - mu) / sigma, loc=mu, scale=sigma)


def ppf(dist: str, p: tuple[float, ...], u: np.ndarray) -> np.ndarray:
    """The quantile function of ``dist`` at ``u``: scipy.stats' ``ppf`` (:data:`DISTRIBUTIONS`).

    The expressions scipy.stats evaluates, with ``scipy.special`` for the normal quantile and
    ``math`` for logarithms and exponentials: numpy's own ``exp`` and ``log`` loops are chosen by
    CPU (AVX-512 has its own) and may round differently, and the samples must be the same bytes on
    every machine ([D22]).  No scipy.stats import (a second of start-up).
    """
    u = np.asarray(u, dtype=np.float64)
    if dist == "uniform":
        return p[0] + (p[1] - p[0]) * u
    from scipy.special import log_ndtr, ndtri, ndtri_exp  # not for uniform: 0.05-0.1 s of a sweep's start

    if dist in ("normal", "lognormal"):
        z = p[0] + p[1] * ndtri(u)
        return z if dist == "normal" else _each(math.exp, z)
    mu, sigma, a, b = p
    a, b = (a - mu) / sigma, (b - mu) / sigma
    if a >= 0.0:  # right tail: mirror it, as scipy's _truncnorm_ppf does
        a, b, u, sign = -b, -a, 1.0 - u, -1.0
    else:
        sign = 1.0
    la, lb = float(log_ndtr(a)), float(log_ndtr(b))
    mass = lb + math.log1p(-math.exp(la - lb))  # log(Φ(b) − Φ(a))
    lq = _each(lambda q: math.log(q) if q > 0.0 else -math.inf, u)
    big, small = np.maximum(la, lq + mass), np.minimum(la, lq + mass)  # log(Φ(a) + q (Φ(b) − Φ(a)))
    x = ndtri_exp(big + _each(math.log1p, _each(math.exp, small - big)))
    return mu + sigma * sign * np.clip(x, a, b)


def _each(f, x: np.ndarray) -> np.ndarray:
    """``f`` (a ``math`` function) applied to every element of ``x``."""
    x = np.asarray(x, dtype=np.float64)
    return np.fromiter(map(f, x.ravel().tolist()), np.float64, x.size).reshape(x.shape)


def parse_vary(vary: Sequence[str]) -> list[Vary]:
    """The ``--vary KEY=V1,V2,...`` options, in order.

    Numbers become int or float, ``true``/``false`` booleans, anything else a
    string (quotes optional, e.g. ``controller.kind=arc,arfic``).

    Raises
    ------
    ConfigError
        No operator, an empty or malformed key, a repeated key, an empty value,
        a non-finite number, an integer beyond 64 bits or a non-numeric scale factor; the error
        names the key.
    """
    out: list[Vary] = []
    for item in vary:
        key, op, rhs = _split("--vary", item, "plant_scale.m=0.7,1.0,1.3")
        if any(v.key == key for v in out):
            raise ConfigError(f"--vary {key}", item, "", "each key given once")
        parts = [p.strip() for p in rhs.split(",")]
        if not rhs or any(p == "" for p in parts):
            raise ConfigError(f"--vary {key}", rhs, "", "a comma-separated list of values, none empty")
        vals = tuple(parse_value(p) for p in parts)
        for v in vals:
            if isinstance(v, float) and not math.isfinite(v):
                raise ConfigError(f"--vary {key}", v, "", "finite numbers")
            if isinstance(v, int) and not isinstance(v, bool) and not -(2**63) <= v < 2**63:
                raise ConfigError(f"--vary {key}", v, "", "integers of at most 64 bits (as in a TOML file)")
            if op == "*=" and (isinstance(v, (bool, str)) or not math.isfinite(v)):
                raise ConfigError(f"--vary {key}", v, "", "finite numbers (scale factors)")
        out.append(Vary(key, op, vals))
    return out


def parse_sample(sample: Sequence[str]) -> list[Sample]:
    """The ``--sample KEY=DIST`` options (see :data:`DISTRIBUTIONS`), in order.

    Raises
    ------
    ConfigError
        An unknown distribution, a wrong number of parameters, sigma <= 0,
        b <= a, or a repeated key; the error names the key.
    """
    out: list[Sample] = []
    allowed = ", ".join(f"{n}({', '.join(p)})" for n, (p, _) in DISTRIBUTIONS.items())
    for item in sample:
        key, op, rhs = _split("--sample", item, "plant_scale.m=uniform(0.7,1.3)")
        if any(s.key == key for s in out):
            raise ConfigError(f"--sample {key}", item, "", "each key given once")
        m = _DIST.match(rhs)
        if m is None or m["name"] not in DISTRIBUTIONS:
            raise ConfigError(f"--sample {key}", rhs, "", f"one of {allowed}")
        names = DISTRIBUTIONS[m["name"]][0]
        try:
            params = tuple(float(a) for a in m["args"].split(",")) if m["args"].strip() else ()
        except ValueError:
            raise ConfigError(f"--sample {key}", rhs, "", f"numbers as parameters: {allowed}") from None
        if len(params) != len(names) or not all(math.isfinite(v) for v in params):
            raise ConfigError(
                f"--sample {key}", rhs, "", f"{m['name']}({', '.join(names)}) with {len(names)} finite numbers"
            )
        d = dict(zip(names, params))
        if "sigma" in d and not d["sigma"] > 0:
            raise ConfigError(f"--sample {key}", rhs, "", "sigma > 0")
        if "b" in d and not d["b"] > d["a"]:
            raise ConfigError(f"--sample {key}", rhs, "", "b > a")
        out.append(Sample(key, op, m["name"], params))
    return out


@dataclass(frozen=True)
class Requirement:
    """A pass criterion ``metric OP number`` (``--require 'rms_velocity_error<1e-4'``)."""

    metric: str
    op: str
    threshold: float

    def passes(self, row: Mapping[str, Any]) -> bool:
        """True when the run completed without a latched fault (its output held at u_safe is no
        controller meeting a requirement) and its metric is a finite number that satisfies the criterion."""
        v = row.get(self.metric)
        if row.get("event") != "completed" or row.get("fault") or v is None or isinstance(v, (str, bool)):
            return False
        v = float(v)
        return math.isfinite(v) and _CMP[self.op](v, self.threshold)

    def text(self) -> str:
        return f"{self.metric}{self.op}{self.threshold:g}"


def parse_require(require: Sequence[str], metrics: Sequence[str]) -> list[Requirement]:
    """The ``--require`` options; ``metrics`` are the numeric metric names allowed."""
    out = []
    for item in require:
        m = _REQ.match(item) if isinstance(item, str) else None
        if m is None:
            raise ConfigError("--require", item, "", "METRIC<NUMBER (or <=, >, >=), e.g. 'rms_velocity_error<1e-4'")
        if m["metric"] not in metrics:
            raise ConfigError(f"--require {m['metric']}", item, "", f"a metric; one of {', '.join(metrics)}")
        try:
            x = float(m["num"])
        except ValueError:
            raise ConfigError(f"--require {m['metric']}", m["num"], "", "a number") from None
        if not math.isfinite(x):
            raise ConfigError(f"--require {m['metric']}", m["num"], "", "a finite number")
        out.append(Requirement(m["metric"], m["op"], x))
    return out


# ------------------------------------------------------------------ setting keys
def _path(key: str) -> list[str | int]:
    """``"load.u_L.values[1]"`` -> ``["load", "u_L", "values", 1]``."""
    out: list[str | int] = []
    for part in key.split("."):
        name, *idx = re.split(r"\[", part)
        out.append(name)
        out.extend(int(i.rstrip("]")) for i in idx)
    return out


_MISSING = object()


def _get(data: Any, path: list) -> Any:
    node = data
    for p in path:
        if isinstance(p, int):
            if not isinstance(node, list) or p >= len(node):
                return _MISSING
            node = node[p]
        else:
            if not isinstance(node, Mapping) or p not in node:
                return _MISSING
            node = node[p]
    return node


def _scaled(key: str, old: Any, factor: float) -> Any:
    """``old`` times ``factor``: a number, every number of a list, or a schedule's ``values``."""

    def num(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if num(old):
        return old * factor
    if isinstance(old, list) and old and all(num(v) for v in old):
        return [v * factor for v in old]
    if isinstance(old, Mapping) and isinstance(old.get("values"), list) and all(num(v) for v in old["values"]):
        return {**old, "values": [v * factor for v in old["values"]]}
    raise ConfigError(key, old, "", "a number, a list of numbers or a schedule {times, values} to scale")


def _short(v: Any) -> str:
    return json.dumps(v, separators=(", ", " = ")).replace('"', "") if isinstance(v, (dict, list)) else repr(v)


def apply(
    data: dict, key: str, op: str, value: Any, defaults: Mapping[str, Any] | None = None, option: str = "--vary"
) -> str | None:
    """Set ``key`` in ``data`` (in place) by ``op``; returns a notice for ``:=`` over a table, else None.

    ``defaults`` (the resolved scenario) gives the value a scale factor
    multiplies when ``data`` does not set the key, and the list an indexed
    key sets an entry of when ``data`` has no such list.
    """
    path = _path(key)
    old = _get(data, path)
    if op == "*=":
        base = old if old is not _MISSING else (_get(defaults, path) if defaults is not None else _MISSING)
        if base is _MISSING and len(path) == 2 and path[0] == "plant_scale":
            base = 1.0  # an absent factor is 1
        if base is _MISSING:
            raise ConfigError(f"{option} {key}", None, "", "a key the scenario sets or has a default for (to scale)")
        try:
            value = _scaled(f"{option} {key}", copy.deepcopy(base), value)
        except ConfigError as e:
            raise ConfigError(e.field, e.value, "", e.allowed) from None
    notice = None
    if isinstance(old, (dict, list)) and not isinstance(value, (dict, list)) and op != "*=":
        if op == "=":
            raise ConfigError(
                f"{option} {key}",
                value,
                "",
                f"a value of the same kind: {key} holds {_short(old)}, which {value!r} would replace with a "
                f"constant; scale it ({key}*=...), set one entry (e.g. {key}.values[0]=...), or say that "
                f"it replaces the table ({key}:=...)",
            )
        notice = f"{option} {key}:= replaces {_short(old)} with a constant"
    node: Any = data
    for i, p in enumerate(path[:-1]):
        nxt = (
            node[p]
            if (isinstance(p, int) and isinstance(node, list) and p < len(node))
            else (node.get(p, _MISSING) if isinstance(node, dict) else _MISSING)
        )
        if nxt is _MISSING or nxt is None:
            default = _get(defaults, path[: i + 1]) if defaults is not None else _MISSING
            if not isinstance(p, int) and isinstance(path[i + 1], int) and isinstance(default, list):
                nxt = node[p] = copy.deepcopy(default)  # a list left at its default: that list, one entry set
            elif isinstance(p, int) or isinstance(path[i + 1], int):
                raise ConfigError(
                    f"{option} {key}",
                    value,
                    "",
                    f"an existing list entry ({_fmt(path[: i + 2])} is not in the scenario)",
                )
            else:
                nxt = node[p] = {}
        elif not isinstance(nxt, (dict, list)):
            raise ConfigError(
                f"{option} {key}", value, "", f"a key inside a table, but {_fmt(path[: i + 1])} is {nxt!r}, not a table"
            )
        node = nxt
    last = path[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ConfigError(f"{option} {key}", value, "", f"an existing list entry ({_fmt(path)})")
    elif not isinstance(node, dict):
        raise ConfigError(f"{option} {key}", value, "", f"a key inside a table ({_fmt(path[:-1])} is a list)")
    node[last] = copy.deepcopy(value)
    return notice


def _fmt(path: list) -> str:
    s = ""
    for p in path:
        s += f"[{p}]" if isinstance(p, int) else (("." if s else "") + p)
    return s


# ------------------------------------------------------------------ points
def point_seed(root: int, i: int) -> int:
    """The scenario seed of point ``i``: first 32-bit word of ``SeedSequence(root, spawn_key=(i,))``."""
    return int(np.random.SeedSequence(root, spawn_key=(i,)).generate_state(1, np.uint32)[0])


def uniforms(root: int, i: int, k: int, size: int | None = None):
    """The uniform draw(s) in [0, 1) of sample key ``k`` at point ``i``: grandchild ``(i, k)`` of the root."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(root, spawn_key=(i, k)))).random(size)


def draw(samples: Sequence[Sample], root: int, points: Sequence[int]) -> np.ndarray:
    """The value of each ``--sample`` key at each point, shape ``(len(points), len(samples))``.

    Inverse-transform sampling: ``dist.ppf(u)`` of the point's own uniform
    draw (:func:`uniforms`), so each value follows the scipy.stats distribution
    exactly and depends only on the root seed, the point and the key.
    """
    return _draw(samples, seeds_and_uniforms(root, np.asarray(list(points), dtype=np.int64), len(samples))[1])


def _draw(samples: Sequence[Sample], u: np.ndarray) -> np.ndarray:
    """Each column of the uniform draws ``u`` through its key's quantile function."""
    out = np.empty(u.shape)
    for k, s in enumerate(samples):
        out[:, k] = s.ppf(u[:, k])
    return out


class _Lazy(collections.abc.Sequence):
    """``n`` items, item ``i`` built by ``make(i)`` when asked (not kept)."""

    def __init__(self, n: int, make) -> None:
        self._n, self._make = n, make

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self._make(j) for j in range(*i.indices(self._n))]
        if not -self._n <= i < self._n:
            raise IndexError(i)
        return self._make(i % self._n)


@dataclass
class Plan:
    """The expanded sweep: every point's inputs and scenario mapping (built when asked), validated."""

    base: dict
    name: str
    vary: list[Vary]
    sample: list[Sample]
    n: int
    seed: int
    inputs: Sequence[dict[str, Any]] = field(default_factory=list)
    scenarios: Sequence[dict[str, Any]] = field(default_factory=list)
    notices: list[str] = field(default_factory=list)
    #: one point of each combination of value types of the --vary keys (each a structure, :func:`structure`)
    representatives: list[int] = field(default_factory=lambda: [0])

    def __len__(self) -> int:
        return len(self.scenarios)

    @property
    def columns(self) -> list[str]:
        return [v.column for v in self.vary] + [s.column for s in self.sample]

    def identity(self) -> dict[str, Any]:
        """What makes two sweeps the same (for resuming): scenario, keys, values, n and seed."""
        return {
            "scenario": self.base,
            "name": self.name,
            "vary": [[v.key, v.op, list(v.values)] for v in self.vary],
            "sample": [[s.key, s.op, s.dist, list(s.params)] for s in self.sample],
            "n": self.n,
            "seed": self.seed,
        }


def structure(data: Mapping[str, Any]) -> str:
    """A point's structure: its mapping with every number replaced by its type (one warm-up each)."""

    def strip(v):
        if isinstance(v, Mapping):
            return {k: strip(x) for k, x in sorted(v.items()) if k not in ("name", "description")}
        if isinstance(v, list):
            return (
                [strip(x) for x in v]
                if len(v) < 1 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
                else "list"
            )
        if isinstance(v, bool) or isinstance(v, str):
            return v
        return type(v).__name__

    return json.dumps(strip(data), sort_keys=True)


class _Points:
    """How point ``i`` is made: grid point ``i // n`` (first key slowest), sample ``i % n``."""

    def __init__(self, base, defaults, vary, sample, n, drawn, seeds) -> None:
        self.base, self.defaults, self.vary, self.sample, self.n = base, defaults, vary, sample, n
        self.drawn, self.seeds = drawn, seeds
        self.seed_varied = "seed" in [v.key for v in vary]

    def combo(self, g: int) -> list[Any]:
        out = []
        for v in reversed(self.vary):
            g, j = divmod(g, len(v.values))
            out.append(v.values[j])
        return out[::-1]

    def inputs(self, i: int) -> dict[str, Any]:
        out: dict[str, Any] = {v.column: val for v, val in zip(self.vary, self.combo(i // self.n))}
        out.update(zip((s.column for s in self.sample), self.drawn[i].tolist()))
        out["seed"] = self.scenario(i)["seed"] if self.seed_varied else int(self.seeds[i])
        return out

    def scenario(self, i: int, notices: list[str] | None = None) -> dict[str, Any]:
        data = copy.deepcopy(self.base)
        sets = [(v, val, "--vary") for v, val in zip(self.vary, self.combo(i // self.n))]
        sets += [(s, val, "--sample") for s, val in zip(self.sample, self.drawn[i].tolist())]
        for key, val, option in sets:
            note = apply(data, key.key, key.op, val, self.defaults, option)
            if note and notices is not None and note not in notices:
                notices.append(note)
        if not self.seed_varied:
            data["seed"] = int(self.seeds[i])
        return data

    def checked(self, n_points: int) -> list[int]:
        """The points :func:`expand` validates (:data:`FULL_CHECK`), in order."""
        if n_points <= FULL_CHECK:
            return list(range(n_points))
        sizes = [len(v.values) for v in self.vary]
        if math.prod(sizes) <= FULL_CHECK:
            combos = range(math.prod(sizes))
        else:  # every value of each key once, the other keys at their first value
            strides = [math.prod(sizes[j + 1 :]) for j in range(len(sizes))]
            combos = {0} | {j * st for size, st in zip(sizes, strides) for j in range(size)}
        out = {g * self.n for g in combos}
        for k in range(self.drawn.shape[1]):
            out |= {int(np.argmin(self.drawn[:, k])), int(np.argmax(self.drawn[:, k]))}
        return sorted(out)

    def representatives(self) -> list[int]:
        """One point of each combination of the --vary values' types (the points' structures differ by
        those alone: a sampled value is a float and a seed an int)."""
        groups = []
        for v in self.vary:
            first: dict[str, int] = {}
            for j, val in enumerate(v.values):
                first.setdefault(type(val).__name__, j)
            groups.append(sorted(first.values()))
        sizes = [len(v.values) for v in self.vary]
        out = []
        for js in itertools.product(*groups):
            g = 0
            for j, size in zip(js, sizes):
                g = g * size + j
            out.append(g * self.n)
        return out


def expand(
    base: Mapping[str, Any],
    vary: Sequence[Vary] = (),
    sample: Sequence[Sample] = (),
    n: int = 1,
    seed: int | None = None,
    name: str = "scenario",
    validate: bool = True,
    source: str = "",
) -> Plan:
    """Every point of the sweep, each a full scenario mapping, validated before this returns.

    ``source``: the file ``base`` was read from, named first in the messages about its values (as
    ``arfic run`` names it).

    Raises
    ------
    ConfigError
        A key that cannot be set, an operator that would silently replace a
        schedule, or a point that is not a valid scenario (the message names
        the point and its inputs).
    """
    from arfic.simulation.scenario import parse_scenario

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError("--n", n, "", "an integer >= 1 (samples per grid point)")
    base = copy.deepcopy(dict(base))
    root = base.get("seed", 0) if seed is None else seed
    if isinstance(root, bool) or not isinstance(root, int) or root < 0:
        raise ConfigError("--seed" if seed is not None else "seed", root, "", "an integer >= 0")
    keys = [v.key for v in vary] + [s.key for s in sample]
    for k in keys:
        if keys.count(k) > 1:
            raise ConfigError(f"--sample {k}", k, "", "a key not also given to --vary")
    if "seed" in [s.key for s in sample]:
        raise ConfigError("--sample seed", "seed", "", "a numeric scenario key (seeds come from --seed)")
    try:
        defaults = parse_scenario(base, name=name).resolved()
    except ConfigError as e:
        raise ConfigError(
            e.field, e.value, e.unit, e.allowed, source=source, context="" if source else "the scenario itself"
        ) from None
    n_points = n * math.prod(len(v.values) for v in vary)
    if n_points > MAX_POINTS:
        raise ConfigError(
            "--n" if not vary else "--vary x --n",
            n_points,
            "points",
            f"at most {MAX_POINTS} in one sweep; split a bigger study into sweeps with their own --seed "
            "or --vary values",
        )
    seeds, u = seeds_and_uniforms(root, np.arange(n_points), len(sample))
    pts = _Points(base, defaults, list(vary), list(sample), n, _draw(sample, u), seeds)
    plan = Plan(
        base=base,
        name=name,
        vary=list(vary),
        sample=list(sample),
        n=n,
        seed=root,
        inputs=_Lazy(n_points, pts.inputs),
        scenarios=_Lazy(n_points, pts.scenario),
        representatives=pts.representatives(),
    )
    for i in pts.checked(n_points):
        data = pts.scenario(i, plan.notices)  # a key that cannot be set raises here
        if validate:
            try:
                parse_scenario(data, name=name)
            except ConfigError as e:
                where = ", ".join(f"{k}={v!r}" for k, v in plan.inputs[i].items())
                raise ConfigError(
                    e.field, e.value, e.unit, e.allowed, source=source, context=f"sweep point {i}: {where}"
                ) from None
    return plan
