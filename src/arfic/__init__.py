"""arfic: adaptive robust fuzzy impedance control of an electro-hydraulic actuator.

Layout: :mod:`arfic.plant` (the actuator model), :mod:`arfic.fuzzy` (the
Mamdani engine and the paper's fuzzy system), :mod:`arfic.control` (ARC,
ARFIC and baselines), :mod:`arfic.simulation` (simulator, scenarios),
:mod:`arfic.experiments` (the paper's experiments), :mod:`arfic.report`
(figures, files) and :mod:`arfic.cli`.
"""

from __future__ import annotations


_NOT_COMPILED = {"experiments", "report", "io", "sweep", "rt", "cli.py", "bench.py"}


def _numba_cache_dir() -> None:
    """Key numba's on-disk cache on the package source.

    numba's ``cache=True`` checks only the file of each function, not the
    functions it inlines or calls, so an edit to a kernel could leave a stale
    compiled simulation loop.  One cache folder per version of the compiled
    source (kernels and the constants they capture: every module but the
    front ends in ``_NOT_COMPILED``) and of numba rules that out.  A user's own ``NUMBA_CACHE_DIR`` wins.
    """
    import hashlib
    import os
    import sys
    from pathlib import Path

    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    h = hashlib.sha1()
    root = Path(__file__).resolve().parent
    for f in sorted(root.rglob("*.py")):
        rel = f.relative_to(root).as_posix()
        if rel.split("/")[0] not in _NOT_COMPILED:
            h.update(rel.encode())
            h.update(f.read_bytes())
    try:
        from importlib.metadata import version

        h.update(version("numba").encode())
    except Exception:  # numba metadata missing: the source hash alone still keys the cache
        pass
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "arfic" / "numba"
    path = base / h.hexdigest()[:16]
    try:
        path.mkdir(parents=True, exist_ok=True)
        os.utime(path)
    except OSError:
        return  # unwritable home: numba falls back to __pycache__
    _prune(base, keep=4)
    os.environ["NUMBA_CACHE_DIR"] = str(path)
    if "numba" in sys.modules:
        sys.modules["numba"].config.CACHE_DIR = str(path)


def _prune(base, keep: int) -> None:
    """Remove all but the ``keep`` most recently used cache folders (older sources)."""
    import shutil

    try:
        dirs = sorted((d for d in base.iterdir() if d.is_dir()), key=lambda d: d.stat().st_mtime, reverse=True)
    except OSError:
        return
    for d in dirs[keep:]:
        shutil.rmtree(d, ignore_errors=True)


_numba_cache_dir()

__version__ = "0.1.0"
