"""The Dask worker plugins of ``--executor dask``, set up on every worker, also one that joins later,
before it runs a task: the sweep's compiled code (:mod:`arfic.sweep.ship`), and a worker process that
runs points as a plain process does.  Imported only with ``--executor dask``."""

from __future__ import annotations

import ctypes
import gc

from distributed import WorkerPlugin

from arfic.sweep.ship import install_cache

#: glibc's mallopt parameters, and the largest values its own sliding thresholds reach on 64-bit
#: (M_MMAP_THRESHOLD at most 32 MiB; M_TRIM_THRESHOLD then twice that)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_BYTES = 32 << 20


class ShipCache(WorkerPlugin):
    """Writes :func:`arfic.sweep.ship.pack_cache`'s files into the worker's numba cache."""

    name = "arfic-compiled-cache"

    def __init__(self, blob: dict[str, dict[str, bytes]]) -> None:
        self.blob = blob

    def setup(self, worker) -> None:
        install_cache(self.blob)


class PointWorker(WorkerPlugin):
    """A worker process as a plain process runs points: large allocations from the heap, and a quick exit.

    Dask's nanny starts each worker with ``MALLOC_TRIM_THRESHOLD_=65536``
    (``distributed.nanny.pre-spawn-environ``); any such variable also freezes glibc's mmap threshold
    at 128 KiB, so every larger array of a point (a record column of a 20 s run at 1 kHz is 160 kB)
    is a fresh mmap, faulted in page by page and unmapped when freed: about 1 700 page faults a Fig 9
    point instead of 15, and the 200-point sweep's map 1.3-1.6x the local engine's.  :meth:`setup`
    sets both thresholds to the largest values glibc's own sliding ones reach (nothing without
    glibc's ``mallopt``).  When the worker closes, :meth:`teardown` freezes the garbage collector's
    objects: the interpreter's final collections then skip its 200 000 tracked objects (after a Fig 9
    point), and a 2-worker LocalCluster closes in 0.3 s instead of 1.5-2.4 s (the nanny waits for its
    process to end).
    """

    name = "arfic-point-worker"

    def setup(self, worker) -> None:
        try:
            mallopt = ctypes.CDLL(None).mallopt
        except (AttributeError, OSError):
            return
        mallopt(_M_MMAP_THRESHOLD, _MMAP_BYTES)
        mallopt(_M_TRIM_THRESHOLD, 2 * _MMAP_BYTES)

    def teardown(self, worker) -> None:
        gc.freeze()
