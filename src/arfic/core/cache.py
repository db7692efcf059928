"""arfic's compiled entry points: generated modules cached by numba's own ``cache=True`` ([D29]).

numba's ``cache=True`` keys a function's machine code on its own source file only (its path, mtime
and size): a caller compiled against an old version of a function it calls, or of a constant it
reads, would be served after that callee changed (numba #1833).  arfic therefore caches nothing
but *generated modules*: :func:`variant` writes the template function's source, with the globals
it is given bound by plain imports, into a module under ``cache_root() / "loops"`` whose file name
is a digest of everything the function can reach (the bytecode of every function and the value of
every constant, followed through the globals they name, plus numba's, numpy's and Python's
versions and the sources of this module and :mod:`arfic.core.slot_types`), decorated with
``numba.njit(cache=True)``.  An edit anywhere in that reach gives another file name, hence a fresh
compile; the file for a name never changes once written (its mtime and size, numba's key, stay
put); and each variant's functions live in a module of their own name, so their symbols never
clash with another variant's.  Anyone can open the generated file of the loop that ran.

Library kernels use ``from arfic.core.cache import njit``: numba's ``njit`` with ``cache`` dropped (each
is compiled in the process that needs it, or inside a generated module), so no per-file cache
entry of numba's exists that a generated module could link stale.  numba's target is pinned
generic ([D22]) before anything compiles, so the cache is portable and the bytes the same on
every x86-64 CPU.
"""

from __future__ import annotations

import __future__
import functools
import hashlib
import importlib.util
import linecache
import os
import sys
import tempfile
import types
from pathlib import Path
from typing import Any, Mapping

import numba
import numpy as np

# The same machine code on every x86-64 CPU ([D22]): numba's generic target without the host's
# features (AVX-512 or not), set before anything compiles; the disk cache is then portable too.
numba.config.CPU_NAME = "generic"
numba.config.CPU_FEATURES = ""

import arfic.core.slot_types  # noqa: E402  (slot layouts typed as constants, before any kernel compiles)

__all__ = ["bound", "cache_root", "entry", "generated_file", "njit", "numba_threads_started", "reach_digest", "variant"]

#: numba's options a variant does not take over from its template (njit's own, or this module's).
_NOT_INHERITED = ("cache", "nopython", "forceobj")


def njit(*args: Any, **options: Any) -> Any:
    """numba's ``njit`` without its per-file disk cache (``cache=`` is accepted and dropped).

    A library kernel is compiled in each process that uses it, or (the loops, the controller steps,
    the plant of each load kind) inside a :func:`variant`'s generated module, which numba caches.
    """
    options.pop("cache", None)
    return numba.njit(*args, **options)


def cache_root() -> Path:
    """Where arfic's generated modules and their compiled code live (``NUMBA_CACHE_DIR`` if set)."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "arfic" / "numba"


# --- the digest of what a function can reach ------------------------------------------------------


def _is_dispatcher(obj: Any) -> bool:
    return isinstance(obj, numba.core.dispatcher.Dispatcher)


def _code_names(code: types.CodeType) -> set[str]:
    """The global and attribute names of ``code`` and of the code nested in it."""
    names = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            names |= _code_names(c)
    return names


def _code_bytes(code: types.CodeType, out: list[bytes]) -> None:
    """What decides ``code``'s behaviour (its bytecode, names and constants), without its file and lines."""
    out.append(code.co_code)
    out.append(
        repr((code.co_argcount, code.co_kwonlyargcount, code.co_flags, code.co_names, code.co_varnames)).encode()
    )
    out.append(repr((code.co_freevars, code.co_cellvars)).encode())
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            _code_bytes(c, out)
        else:
            out.append(_value_repr(c).encode())


def _value_repr(v: Any) -> str:
    """A process-independent text of a constant a kernel can read (numba freezes globals as constants)."""
    if v is None or isinstance(v, (bool, int, float, complex, str, bytes, np.generic)):
        return f"{type(v).__name__}:{v!r}"
    if isinstance(v, tuple):  # a slot layout's field names are part of its numba type
        fields = getattr(type(v), "_fields", None)
        return f"{type(v).__name__}{fields!r}(" + ",".join(map(_value_repr, v)) + ")"
    if isinstance(v, np.ndarray):
        return f"ndarray:{v.dtype.str}:{v.shape}:{hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest()}"
    if isinstance(v, type):  # a namedtuple class by its fields too (numba types its constructor by them)
        return f"class:{v.__module__}.{v.__qualname__}{getattr(v, '_fields', '')!r}"
    text = repr(v)
    name = f"{type(v).__module__}.{type(v).__qualname__}"
    return f"{name}:{text}" if " at 0x" not in text else name


_DIGESTS: dict[Any, str] = {}  # function or dispatcher -> digest of its reach (this process)

#: Packages whose functions are followed no further than their names: their versions are in the salt
#: (numpy, numba) or numba cannot compile them into a kernel.
_FOREIGN = frozenset(sys.stdlib_module_names) | {"numpy", "numba", "llvmlite", "scipy"}


def _foreign(obj: Any) -> bool:
    mod = obj.__name__ if isinstance(obj, types.ModuleType) else getattr(obj, "__module__", None) or ""
    return mod.split(".")[0] in _FOREIGN


def reach_digest(obj: Any) -> str:
    """The digest of everything the function or dispatcher ``obj`` can reach (see the module docstring).

    Its bytecode, its numba options, and each global it names: a function or dispatcher followed in
    the same way, a module through the attributes the code names, any other value by its contents.
    """
    return _digest(obj, set())


def _digest(obj: Any, active: set[int], glb: Mapping[str, Any] | None = None) -> str:
    fn = obj.py_func if _is_dispatcher(obj) else obj
    if getattr(fn, "__arfic_digest__", None):  # a generated function: its module's name says it all
        return fn.__arfic_digest__
    if glb is None:
        got = _DIGESTS.get(obj)
        if got is not None:
            return got
    if id(fn) in active:  # recursion: named, not followed again
        return f"recursive:{fn.__module__}.{fn.__qualname__}"
    active.add(id(fn))
    h = hashlib.sha256()
    if _is_dispatcher(obj):
        opts = {k: v for k, v in obj.targetoptions.items() if k != "cache"}
        h.update(f"dispatcher:{sorted(opts.items())!r}".encode())
    parts: list[bytes] = []
    _code_bytes(fn.__code__, parts)
    for p in parts:
        h.update(p)
    h.update(_value_repr(fn.__defaults__).encode())
    for cell in fn.__closure__ or ():
        h.update(_reached(cell.cell_contents, (), active).encode())
    names = _code_names(fn.__code__)
    glb = fn.__globals__ if glb is None else glb
    for n in sorted(names):
        if n in glb:
            h.update(f"{n}={_reached(glb[n], names, active)};".encode())
    active.discard(id(fn))
    got = h.hexdigest()
    if glb is fn.__globals__:
        _DIGESTS[obj] = got
    return got


def _reached(v: Any, names: set[str] | tuple, active: set[int]) -> str:
    if _is_dispatcher(v) or (isinstance(v, types.FunctionType) and not _foreign(v)):
        return _digest(v, active)
    if isinstance(v, types.ModuleType):
        if _foreign(v):
            return f"module:{v.__name__}"
        # an arfic or user module: followed through the attributes the code names
        attrs = [f"{a}={_reached(getattr(v, a), (), active)}" for a in sorted(names) if hasattr(v, a)]
        return f"module:{v.__name__}[" + ",".join(attrs) + "]"
    if isinstance(v, (types.FunctionType, types.BuiltinFunctionType)):
        return f"function:{v.__module__}.{v.__qualname__}"
    return _value_repr(v)


@functools.lru_cache(maxsize=None)
def _salt() -> str:
    """What every generated module depends on besides its reach: versions, target, this generator."""
    h = hashlib.sha256(
        f"python {sys.version} numba {numba.__version__} numpy {np.__version__} "
        f"cpu {numba.config.CPU_NAME} {numba.config.CPU_FEATURES}".encode()
    )
    for mod in (sys.modules[__name__], arfic.core.slot_types):
        h.update(Path(mod.__file__).read_bytes())
    return h.hexdigest()


# --- generated modules ----------------------------------------------------------------------------

_LOADED: dict[str, Any] = {}  # module name -> its compiled function (this process)
_BOUND: dict[str, Any] = {}  # digest -> object a generated module takes by digest (not importable by name)


def bound(digest: str) -> Any:
    """The object a generated module binds that has no importable name (registered by :func:`variant`)."""
    return _BOUND[digest]


def _importable(obj: Any) -> str | None:
    """``from MODULE import NAME`` for a function or dispatcher, if that gives this very object."""
    fn = obj.py_func if _is_dispatcher(obj) else obj
    if getattr(fn, "__arfic_digest__", None):
        return f"from {fn.__module__} import {fn.__name__}"
    mod, qual = getattr(fn, "__module__", None), getattr(fn, "__qualname__", "")
    if mod in sys.modules and qual.isidentifier() and getattr(sys.modules[mod], qual, None) is obj:
        return f"from {mod} import {qual}"
    return None


def _binding(name: str, v: Any) -> str | None:
    """The line of the generated module that binds global ``name`` to ``v`` (None: not a kind it binds)."""
    if _is_dispatcher(v) or isinstance(v, types.FunctionType):
        imp = _importable(v)
        if imp is not None:
            return imp if imp.endswith(f" import {name}") else f"{imp} as {name}"
        d = reach_digest(v)
        _BOUND[d] = v
        fn = getattr(v, "py_func", v)
        return f"{name} = arfic.core.cache.bound({d!r})  # {fn.__module__}.{fn.__qualname__}, not importable by name"
    if isinstance(v, types.ModuleType):
        return f"import {v.__name__}" if v.__name__ == name else f"import {v.__name__} as {name}"
    if v is None or isinstance(v, (bool, int, float, str)):
        return f"{name} = {v!r}"
    return None


def _all_code(code: types.CodeType):
    yield code
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            yield from _all_code(c)


def _template_source(fn: types.FunctionType) -> tuple[str, types.CodeType]:
    """The source of module-level ``fn`` without its decorators, and that source compiled: the code a
    variant runs (read as this process first read the file, through :mod:`linecache`)."""
    lines = linecache.getlines(fn.__code__.co_filename, fn.__globals__)
    code = fn.__code__
    start = code.co_firstlineno - 1  # its first decorator
    while start < len(lines) and not lines[start].startswith("def "):
        start += 1
    # to the last line with code, then on over indented, blank and closing-bracket lines
    end = max(ln for c in _all_code(code) for _, _, ln in c.co_lines() if ln is not None)
    while end < len(lines) and (not lines[end].strip() or lines[end][0] in " \t)]}"):
        end += 1
    text = "".join(lines[start:end]).rstrip() + "\n"
    try:
        module = compile(text, "<template>", "exec", flags=__future__.annotations.compiler_flag, dont_inherit=True)
        found = [c for c in module.co_consts if isinstance(c, types.CodeType)]
    except SyntaxError:
        found = []
    if len(found) != 1 or found[0].co_name != fn.__name__:
        raise TypeError(f"variant({fn.__qualname__}): a template must be a module-level function with its source")
    return text, found[0]


def _module_text(
    fn: types.FunctionType, names: set[str], tag: str, replace: Mapping[str, Any], opts: dict, body: str
) -> str:
    """The generated module: the template's globals imported from where they live, ``replace`` bound."""
    own = []
    for n in sorted(names):
        if n in fn.__globals__ and n not in replace:
            v = fn.__globals__[n]
            line = _binding(n, v) if isinstance(v, types.ModuleType) or _importable(v) else None
            own.append(line or f"from {fn.__module__} import {n}")
    own.sort(key=lambda ln: (not ln.startswith("import "), ln))  # modules first, then names by module
    bound_lines = []
    for n, v in sorted(replace.items()):
        line = _binding(n, v)
        if line is None:
            raise TypeError(
                f"variant({fn.__qualname__}): {n} must be a function, a dispatcher or a literal (bool, int, float, str)"
            )
        bound_lines.append(line)
    imports = "import numba\n" + (
        "import arfic.core.cache\n" if any("arfic.core.cache.bound(" in b for b in bound_lines) else ""
    )
    decorator = ", ".join(["cache=True"] + [f"{k}={v!r}" for k, v in sorted(opts.items())])
    header = (
        f'"""{fn.__module__}.{fn.__qualname__} for {tag}: {", ".join(sorted(replace)) or "nothing"} bound.\n\n'
        "Generated by arfic.core.cache (docs/decisions.md [D29]): the file's name is the digest of every function and\n"
        'constant the code below can reach; numba caches its compiled code beside it."""\n\n'
    )
    return (
        header
        + "from __future__ import annotations\n\n"
        + imports
        + "".join(f"{ln}\n" for ln in own)
        + "\n# bound in this variant\n"
        + "".join(f"{ln}\n" for ln in bound_lines)
        + f"\n\n@numba.njit({decorator})\n{body}"
    )


def _write_once(path: Path, text: str) -> None:
    """``path`` with ``text``, written atomically by the first process to get there, never rewritten
    (numba keys its cache on the file's mtime and size)."""
    try:
        if path.read_text(encoding="utf-8") == text:
            return
    except (OSError, UnicodeDecodeError):
        pass
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        try:
            os.link(tmp, path)  # the first writer wins; a later one leaves the file (and its mtime) alone
        except FileExistsError:
            if path.read_text(encoding="utf-8") != text:  # a damaged file: replaced whole
                os.replace(tmp, path)
        except OSError:  # no hard links here
            os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def generated_file(dispatcher: Any) -> Path | None:
    """The generated module file of a :func:`variant` (None for any other function)."""
    fn = getattr(dispatcher, "py_func", dispatcher)
    return Path(fn.__code__.co_filename) if getattr(fn, "__arfic_digest__", None) else None


def variant(template: Any, tag: str, replace: Mapping[str, Any], **options: Any) -> Any:
    """A compiled copy of ``template`` (a numba dispatcher) with its globals ``replace`` bound instead.

    The copy is a function of a generated module, cached by numba's ``cache=True`` and named by the
    digest of everything it reaches (module docstring): rebuilt exactly when any of it changes.
    ``tag`` names the variant in the module's docstring.  ``options`` are numba's (``inline="always"``,
    ``error_model``...); by default the template's own.  A bound function is imported by its module
    and name (or, without one, taken from this process by its digest); a bound constant is a literal.
    """
    fn = template.py_func
    if fn.__closure__:
        raise TypeError(f"variant({fn.__qualname__}): a template must be a module-level function")
    opts = {k: v for k, v in {**template.targetoptions, **options}.items() if k not in _NOT_INHERITED and v is not None}
    body, code = _template_source(fn)
    names = _code_names(code)
    text = _module_text(fn, names, tag, replace, opts, body)
    # the name: the digest of the file's text and of every value its globals take (followed as in reach_digest)
    glb = {**fn.__globals__, **replace}
    h = hashlib.sha256(f"{_salt()}\n{text}".encode())
    for n in sorted(names):
        if n in glb:
            h.update(f"{n}={_reached(glb[n], names, set())};".encode())
    digest = h.hexdigest()
    modname = f"arfic_loop_{fn.__name__.strip('_')}_{digest[:20]}"
    got = _LOADED.get(modname)
    if got is not None:
        return got
    path = cache_root() / "loops" / f"{modname}.py"
    try:
        _write_once(path, text)
    except OSError:  # an unwritable cache: a folder of this process's own
        path = Path(tempfile.mkdtemp(prefix="arfic-loops-")) / f"{modname}.py"
        _write_once(path, text)
    spec = importlib.util.spec_from_file_location(modname, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[modname] = mod
    spec.loader.exec_module(mod)
    got = getattr(mod, fn.__name__)
    got.py_func.__arfic_digest__ = digest
    _LOADED[modname] = got
    return got


@functools.lru_cache(maxsize=None)
def entry(kernel: Any) -> Any:
    """``kernel`` (a library dispatcher) as a cached entry point for calls from Python: its
    :func:`variant` with nothing replaced, so a warm process loads it instead of compiling it."""
    return variant(kernel, "calls from Python", {})


def numba_threads_started() -> bool:
    """Whether numba's parallel threading layer runs in this process: a child forked then must not
    use it, nor compile in it (the layers are not fork-safe)."""
    try:
        from numba.np.ufunc import parallel

        return bool(getattr(parallel, "_is_initialized", True))
    except Exception:  # unknown numba layout: be safe
        return True
