"""numba's disk cache for arfic's compiled code, never stale, without touching ``os.environ``.

numba's own ``cache=True`` checks only the source file of each function, not the files of the
functions it inlines or calls, nor of the constants (slot layouts) it reads: an edit to a kernel
could leave a stale compiled simulation loop.  Importing this module puts :class:`Locator` first in
numba's list of cache locators.  For a function whose source file imports arfic (arfic's own
modules and a user's extension files) it

* keys the cached code on the *dependency closure* of that file: the file and every file it imports
  (module- and function-level imports, read from the source, recursively), plus numba's and
  numpy's versions, so an edit anywhere in what a function can reach invalidates it, and an edit
  elsewhere does not;
* stores it under ``$XDG_CACHE_HOME/arfic/numba`` (``~/.cache`` without XDG; a ``NUMBA_CACHE_DIR``
  set by the user wins), one folder per source folder, as numba does;
* tells apart *variants* (:func:`variant`): copies of one template function with some globals
  replaced (the per-kind compiled loops), each cached on its own, keyed on the closure of the
  files of the objects it was given too.

Every other function keeps numba's default locators.  Kernels use ``from arfic.cache import njit``
(numba's ``njit``, after this module has installed the locator).
"""

from __future__ import annotations

import ast
import functools
import hashlib
import os
import types
from pathlib import Path
from typing import Any, Callable, Mapping

import numba
import numpy as np
from numba import njit
from numba.core import caching as _caching
from numba.core.caching import _CacheLocator

ROOT = Path(__file__).resolve().parent  # the arfic package

__all__ = ["Locator", "cache_root", "njit", "source_closure", "source_stamp", "variant"]


def cache_root() -> Path:
    """Where arfic's compiled code is cached (``NUMBA_CACHE_DIR`` if the user set it)."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "arfic" / "numba"


def _module_file(name: str, near: Path) -> Path | None:
    """The source file of module ``name`` if it is arfic's or a sibling of ``near``; else None."""
    parts = name.split(".")
    if parts[0] == "arfic":
        base = ROOT.joinpath(*parts[1:])
    else:
        base = near.parent.joinpath(*parts)
    for cand in (base.with_suffix(".py"), base / "__init__.py"):
        if cand.is_file():
            return cand.resolve()
    return None


@functools.lru_cache(maxsize=None)
def _imports(path: Path, mtime_ns: int, size: int) -> tuple[tuple[Path, ...], bool]:
    """Files imported by ``path`` (any depth in the source) and whether it imports arfic."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.extend(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative import: resolve against the file's package folder
                pkg = path.parent
                for _ in range(node.level - 1):
                    pkg = pkg.parent
                mod = (node.module or "").split(".") if node.module else []
                base = pkg.joinpath(*mod)
                for sub in [None] + [a.name for a in node.names]:
                    b = base / sub if sub else base
                    for cand in (b.with_suffix(".py"), b / "__init__.py"):
                        if cand.is_file():
                            names.append(str(cand))
                continue
            mod = node.module or ""
            subs = [f"{mod}.{a.name}" for a in node.names]
            # ``from pkg import sub`` depends on the submodule only when ``sub`` is one.
            found = [s for s in subs if _module_file(s, path) is not None]
            names.extend(found if len(found) == len(subs) else [mod] + found)
    uses_arfic = any(n == "arfic" or n.startswith("arfic.") for n in names)
    files = []
    for n in names:
        f = Path(n) if n.endswith(".py") else _module_file(n, path)
        if f is not None and f != path:
            files.append(f)
    return tuple(sorted(set(files))), uses_arfic


def _stat_imports(path: Path) -> tuple[tuple[Path, ...], bool]:
    st = path.stat()
    return _imports(path, st.st_mtime_ns, st.st_size)


def source_closure(*paths: str | Path) -> list[Path]:
    """Every source file reachable from ``paths`` through imports (arfic's and sibling files)."""
    seen: set[Path] = set()
    todo = [Path(p).resolve() for p in paths]
    while todo:
        p = todo.pop()
        if p in seen or not p.is_file():
            continue
        seen.add(p)
        todo.extend(_stat_imports(p)[0])
    return sorted(seen)


@functools.lru_cache(maxsize=None)
def _file_digest(path: Path, mtime_ns: int, size: int) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def source_stamp(*paths: str | Path) -> str:
    """A digest of the dependency closure of ``paths`` and of numba's and numpy's versions."""
    h = hashlib.sha256(f"numba {numba.__version__} numpy {np.__version__}".encode())
    for p in source_closure(*paths):
        st = p.stat()
        h.update(str(p).encode())
        h.update(_file_digest(p, st.st_mtime_ns, st.st_size).encode())
    return h.hexdigest()


def _sources_of(obj: Any) -> set[str]:
    """The source files ``obj`` (a function, a dispatcher, a variant) was made from."""
    fn = getattr(obj, "py_func", obj)
    code = getattr(fn, "__code__", None)
    if code is None:
        return set()
    return {code.co_filename, *getattr(fn, "__arfic_deps__", ())}


class Locator(_CacheLocator):
    """Cache locator for functions of files that import arfic (see the module docstring)."""

    def __init__(self, py_func: Callable, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._variant = getattr(py_func, "__arfic_variant__", "")
        self._deps = (py_file,) + tuple(getattr(py_func, "__arfic_deps__", ()))
        self._cache_path = str(cache_root() / self.get_suitable_cache_subpath(py_file))

    def get_cache_path(self) -> str:
        return self._cache_path

    def get_source_stamp(self) -> str:
        return source_stamp(*self._deps)

    def get_disambiguator(self) -> str:
        return f"{self._lineno}{'-' + self._variant if self._variant else ''}"

    @classmethod
    def from_function(cls, py_func: Callable, py_file: str) -> "Locator | None":
        path = Path(py_file)
        if not path.is_file():
            return None
        try:
            inside = path.resolve().is_relative_to(ROOT)
            if not inside and not _stat_imports(path.resolve())[1]:
                return None
        except (OSError, SyntaxError, UnicodeDecodeError):
            return None
        self = cls(py_func, py_file)
        try:
            self.ensure_cache_path()
        except OSError:
            return None  # unwritable cache folder: numba's own locators decide
        return self


_IMPL = getattr(_caching, "CacheImpl", None) or getattr(_caching, "_CacheImpl")  # renamed in numba 0.61
if Locator not in _IMPL._locator_classes:
    _IMPL._locator_classes.insert(0, Locator)


def variant(template: Any, tag: str, replace: Mapping[str, Any], **options: Any) -> Any:
    """A compiled copy of ``template`` (a numba dispatcher) whose globals ``replace`` are swapped.

    The copy is cached on disk on its own (``tag`` tells it apart) and keyed on the dependency
    closure of the template's file and of every replaced object's file, so it is rebuilt exactly
    when one of them changes.  ``options`` are numba's (``inline="always"``, ``error_model``...);
    by default the template's own.
    """
    fn = template.py_func
    glb = dict(fn.__globals__)
    glb.update(replace)
    clone = types.FunctionType(fn.__code__, glb, fn.__name__, fn.__defaults__, fn.__closure__)
    clone.__qualname__ = fn.__qualname__
    clone.__doc__ = fn.__doc__
    clone.__module__ = fn.__module__
    clone.__arfic_variant__ = tag
    clone.__arfic_deps__ = tuple(sorted(set().union(*map(_sources_of, replace.values()))))
    opts = {k: v for k, v in template.targetoptions.items() if k in ("inline", "error_model", "fastmath", "boundscheck", "nogil")}
    opts.update(options)
    return njit(cache=True, **opts)(clone)
