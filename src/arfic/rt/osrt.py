"""What the operating system grants a real-time loop: SCHED_FIFO, CPU affinity, mlockall.

Each is asked for separately; a refusal (no privilege, no such CPU) is recorded,
not fatal: the loop then runs in a degraded mode, and the output says which.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

MCL_CURRENT, MCL_FUTURE = 1, 2


def default_cpu(role: str) -> int | None:
    """The rig on the first CPU, the controller on the last (None on a one-CPU machine)."""
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return None
    return cpus[0] if role == "rig" else cpus[-1]


def setup_realtime(cpu: int | None, priority: int = 80) -> dict:
    """Ask for SCHED_FIFO at ``priority``, pinning to ``cpu`` and mlockall.

    Returns ``{"fifo": bool, "priority": int|None, "affinity": [cpus]|None,
    "mlock": bool, "refused": [messages]}``.
    """
    out: dict = {"fifo": False, "priority": None, "affinity": None, "mlock": False, "refused": []}
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            out["affinity"] = [cpu]
        except OSError as e:
            out["refused"].append(f"CPU affinity {cpu}: {e.strerror}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        out["fifo"], out["priority"] = True, priority
    except (OSError, AttributeError) as e:
        out["refused"].append(f"SCHED_FIFO priority {priority}: {getattr(e, 'strerror', e)}")
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            out["mlock"] = True
        else:
            out["refused"].append(f"mlockall: {os.strerror(ctypes.get_errno())}")
    except (OSError, AttributeError) as e:
        out["refused"].append(f"mlockall: {e}")
    return out


def release_realtime(granted: dict) -> None:
    """Back to SCHED_OTHER and unlocked memory (after the loop: writing files is not real time)."""
    if granted.get("fifo"):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    if granted.get("mlock"):
        try:
            ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").munlockall()
        except OSError:
            pass


def not_requested() -> dict:
    return {"fifo": False, "priority": None, "affinity": None, "mlock": False, "refused": [], "requested": False}
