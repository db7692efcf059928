"""Where a result comes from: versions, commit, seed, scenario, start time.

Light to import (standard library only): versions are read from the installed
packages' metadata, not by importing them, and the git commit is looked up once
per process.
"""

from __future__ import annotations

import datetime as _dt
import functools
import hashlib
import json
import math
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

from arfic.core import portable

_PACKAGES = ("numpy", "numba", "scipy", "pyarrow")


def now_utc() -> str:
    """The current time, ISO 8601 in UTC to the microsecond (``2026-12-15T05:30:00.123456Z``)."""
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def versions() -> dict[str, str | None]:
    """arfic, Python and the numeric libraries' versions (``None`` when not installed).

    A library already imported gives its ``__version__``; the others are read
    from their installed metadata (importing ``importlib.metadata`` costs 0.1 s,
    so only when needed).
    """
    import sys

    out: dict[str, str | None] = {"arfic": None, "python": platform.python_version()}
    for name in ("arfic",) + _PACKAGES:
        mod = sys.modules.get(name)
        v = getattr(mod, "__version__", None) if mod is not None else None
        out[name] = v if isinstance(v, str) else _installed_version(name)
    return out


@functools.lru_cache(maxsize=None)
def _installed_version(name: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return None


@functools.lru_cache(maxsize=None)
def git_commit() -> tuple[str | None, bool | None]:
    """``(commit, dirty)`` of the checkout arfic runs from; for an installed wheel, the commit it was built
    from (setuptools-scm's abbreviated hash, ``arfic._version``); ``(None, None)`` when neither is known."""
    src = Path(__file__).resolve().parents[1]  # .../arfic
    if not any((d / ".git").exists() for d in src.parents):
        return _built_commit()
    try:
        head = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        if head.returncode != 0:
            return None, None
        st = subprocess.run(
            ["git", "-C", str(src), "status", "--porcelain", "--untracked-files=no", "--", "."],
            capture_output=True,
            text=True,
            timeout=5,
        )
        return head.stdout.strip(), bool(st.stdout.strip()) if st.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None, None


def _built_commit() -> tuple[str | None, bool | None]:
    try:
        from arfic._version import __commit__, __dirty__, __version__
    except ImportError:
        return None, None
    if isinstance(__commit__, str):
        return __commit__.removeprefix("g"), __dirty__
    # a wheel built from an sdist: the commit only in the version's local part, 0.1.dev5+g1a2b3c4[.d20261223]
    import re

    m = re.search(r"\+g([0-9a-f]{7,40})(\.d\d{8})?$", __version__)
    return (m.group(1), m.group(2) is not None) if m else (None, None)


def _platform() -> str:
    u = os.uname() if hasattr(os, "uname") else None
    return f"{u.sysname}-{u.release}-{u.machine}" if u else platform.system()


def _plain(o: Any) -> Any:
    """JSON-ready data: numpy scalars as Python numbers, tuples as lists, non-finite floats as strings."""
    if isinstance(o, dict):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_plain(v) for v in o]
    if hasattr(o, "item") and callable(o.item) and getattr(o, "shape", None) == ():
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return repr(o)  # 'nan', 'inf': JSON has no non-finite numbers
    if o is None or isinstance(o, (bool, int, float, str)):
        return o
    return str(o)


def digest(obj: Any) -> str:
    """``sha256:<hex>`` of ``obj`` as canonical JSON (sorted keys): equal data, equal digest."""
    text = json.dumps(_plain(obj), sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def provenance(
    *, seed: int | None = None, scenario: dict | None = None, start: str | None = None, **extra: Any
) -> dict[str, Any]:
    """Everything needed to say where a result comes from, as JSON-ready data.

    Keys: ``arfic_version``, ``git_commit`` and ``git_dirty`` (``None`` outside a
    checkout), ``seed``, ``scenario`` (the resolved scenario) and its
    ``scenario_digest``, ``versions`` (Python, numpy, numba, …), ``platform``,
    ``numerics`` (numpy's CPU choices, :func:`arfic.core.portable.state`), ``start``
    (UTC; now if not given) and any ``extra`` keys.
    """
    commit, dirty = git_commit()
    v = versions()
    out: dict[str, Any] = {
        "arfic_version": v["arfic"],
        "git_commit": commit,
        "git_dirty": dirty,
        "seed": seed,
        "scenario_digest": digest(scenario) if scenario is not None else None,
        "scenario": _plain(scenario) if scenario is not None else None,
        "versions": dict(v),
        "platform": _platform(),
        "numerics": portable.state(),
        "start": start or now_utc(),
    }
    out.update(_plain(extra))
    return out
