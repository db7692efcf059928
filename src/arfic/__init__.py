"""arfic: adaptive robust fuzzy impedance control of an electro-hydraulic actuator.

Layout: :mod:`arfic.plant` (the actuator model), :mod:`arfic.fuzzy` (the
Mamdani engine and the paper's fuzzy system), :mod:`arfic.control` (ARC,
ARFIC and baselines), :mod:`arfic.simulation` (simulator, scenarios),
:mod:`arfic.experiments` (the paper's experiments), :mod:`arfic.report`
(figures, files) and :mod:`arfic.cli`.
"""

from __future__ import annotations


def _numba_cache_dir() -> None:
    """Key numba's on-disk cache on the package source.

    numba's ``cache=True`` checks only the file of each function, not the
    functions it inlines or calls, so an edit to a kernel could leave a stale
    compiled simulation loop.  One cache folder per version of the compiled
    source (every module that imports from numba) and of numba rules that out; edits to
    other modules keep the cache.  A user's own ``NUMBA_CACHE_DIR`` wins.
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
        src = f.read_bytes()
        if b"from numba import" in src:
            h.update(f.relative_to(root).as_posix().encode())
            h.update(src)
    try:
        from importlib.metadata import version

        h.update(version("numba").encode())
    except Exception:  # numba metadata missing: the source hash alone still keys the cache
        pass
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "arfic" / "numba"
    path = base / h.hexdigest()[:16]
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # unwritable home: numba falls back to __pycache__
    os.environ["NUMBA_CACHE_DIR"] = str(path)
    if "numba" in sys.modules:
        sys.modules["numba"].config.CACHE_DIR = str(path)


_numba_cache_dir()

__version__ = "0.1.0"
