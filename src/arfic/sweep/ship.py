"""arfic's compiled code sent to cluster workers, so that a worker loads its loops instead of compiling.

The process that runs ``arfic sweep`` has every loop of the sweep in its cache after its warm-up:
the generated modules of :mod:`arfic.core.cache` (``cache_root()/loops``, [D29]) and numba's
cache files for them.  :func:`pack_cache` reads both for the loops this process imported (a few
MB); each worker writes them into its own cache (:func:`install_cache`) and skips a file that is
already there with the same bytes: the first worker of a machine writes, the others find them.  A
generated module is named by the digest of everything it contains and numba's target is pinned
generic, so the files load on any x86-64 worker running the same arfic and numba; a worker with
other code computes other names and compiles.

numba's files are not always beside the modules: with ``NUMBA_CACHE_DIR`` (as numba read it when
it was imported, which in a Dask worker can differ from the environment the worker ends up with)
they go to a folder of that directory named after the modules' folder's absolute path, with
another name on each machine.  Both ends therefore ask numba where it keeps them
(:func:`index_folder`), and the files travel by name only.
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from pathlib import Path

_PREFIX = "arfic_loop_"  # the generated modules' names (arfic.core.cache.variant)
_PROBE = "arfic_ship_probe.py"
_PROBE_TEXT = (
    '"""Asked by arfic.sweep.ship where numba keeps the compiled code of this folder\'s modules."""\n\n\n'
    "def probe():\n    pass\n"
)


def _loops() -> Path:
    from arfic.core.cache import cache_root

    return cache_root() / "loops"


def index_folder(loops: Path) -> Path:
    """Where numba keeps the compiled code (``.nbi``/``.nbc``) of the modules in folder ``loops``: numba's
    own answer, the cache path of a ``cache=True`` function of a file there (decorating compiles nothing)."""
    import numba

    probe = loops / _PROBE
    if not probe.is_file() or probe.read_text(encoding="utf-8") != _PROBE_TEXT:
        _write(probe, _PROBE_TEXT.encode())
    space: dict = {}
    exec(compile(_PROBE_TEXT, str(probe), "exec"), space)
    return Path(numba.njit(cache=True)(space["probe"]).stats.cache_path)


def pack_cache() -> dict[str, dict[str, bytes]]:
    """The generated modules this process imported (its sweep's loops, after its warm-up) and numba's
    files for them: ``{"modules"|"index": {file name: bytes}}``.  Not the whole folder: it keeps
    every variant an earlier version of the code compiled too."""
    loops = _loops()
    names = {
        n
        for n, m in list(sys.modules.items())
        if n.startswith(_PREFIX) and Path(getattr(m, "__file__", None) or "").parent == loops
    }
    try:
        index = index_folder(loops)
        listed = os.listdir(index)
    except OSError:
        return {}  # no cache folder here: nothing to send
    wanted = {
        "modules": (loops, sorted(f"{n}.py" for n in names)),
        "index": (index, sorted(f for f in listed if f.endswith((".nbi", ".nbc")) and f.split(".")[0] in names)),
    }
    out: dict[str, dict[str, bytes]] = {}
    for key, (folder, files) in wanted.items():
        got = {}
        for f in files:
            try:
                got[f] = (folder / f).read_bytes()
            except OSError:
                pass
        if got:
            out[key] = got
    return out


def install_cache(blob: dict[str, dict[str, bytes]]) -> int:
    """Write ``blob`` (:func:`pack_cache`) into this process's cache; returns the files written.

    A file already present with the same bytes is left alone; each write goes to a temporary file
    renamed over the old one, so a process reading the cache meanwhile sees one or the other.
    """
    loops = _loops()
    try:
        loops.mkdir(parents=True, exist_ok=True)
        folders = {"modules": loops, "index": index_folder(loops)}
    except OSError:
        return 0  # an unwritable cache: the worker compiles
    written = 0
    for key, files in blob.items():
        folder = folders.get(key)
        if folder is None:
            continue
        for name, data in files.items():
            path = folder / Path(name).name
            try:
                if path.stat().st_size == len(data) and _digest(path.read_bytes()) == _digest(data):
                    continue
            except OSError:
                pass
            try:
                _write(path, data)
                written += 1
            except OSError:
                pass
    return written


def _write(path: Path, data: bytes) -> None:
    """``path`` with ``data``, through a temporary file renamed over it."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".ship-")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError:
        Path(tmp).unlink(missing_ok=True)
        raise


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()
