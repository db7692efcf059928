"""Where the compiled Fig 9 loop's instructions go, by machine instruction (callgrind; docs/benchmarks.md, [D38]).

    python tests/bench/loop_profile.py [--law paper|robust] [--bulk constant|entrained_air] [--out PREFIX]

One 4000-period call of the ARFIC loop (ideal sensors) under ``valgrind --tool=callgrind --dump-instr=yes``;
numba's JIT code has no symbols, so the child copies its anonymous executable mappings out after the call,
``objdump`` disassembles them, and the counts are joined to the addresses: ``PREFIX.annot`` lists every
instruction with its count per period.  Printed: the instructions per period in each object and function
(the JIT code by its start address: numba's ``NRT_incref`` and ``NRT_decref`` are the two short functions
that ``test %rdi,%rdi`` then ``lock inc/dec``; their first instruction's count is their calls per period), and
the calls per period to each target loaded by ``movabs`` (a lower bound: a call through a register the target
was moved to after its ``movabs`` is not counted).
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import os
import re
import subprocess
import sys
import tempfile

N = 4000
CTL = (
    "#include <valgrind/callgrind.h>\nvoid cg_on(void){CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION;}\n"
    "void cg_off(void){CALLGRIND_STOP_INSTRUMENTATION; CALLGRIND_DUMP_STATS;}\n"
)


def child(law: str, bulk: str, ctl: str, out: str) -> None:
    import numpy as np

    from arfic.control import ARFIC, ARCParams, ImpedanceParams
    from arfic.control.base import N_DIAG, N_MEAS
    from arfic.core.schedule import Schedule
    from arfic.plant import Actuator, PlantParams, SensorParams, ThrottlingCylinder
    from arfic.plant.rig import DAQ
    from arfic.plant.sensors import N_SENSOR_STATE
    from arfic.simulation import Constant
    from arfic.simulation.simulate import compiled_loop, prepare_run

    load = ThrottlingCylinder(Schedule((0.0, 6.0, 13.0), (-1.0, -2.0, -1.0), "previous", name="load.u_L"))
    act = Actuator(plant=PlantParams(bulk_model=bulk), load=load)
    ctrl = ARFIC(params=ARCParams(law=law), impedance=ImpedanceParams(F_Ln=17950.0))
    p, lp, R, E, sp, noise, rec = prepare_run(Constant(0.02), act, SensorParams(profile="ideal"), N, 1e-3, 0)
    loop = compiled_loop(ARFIC.kernel, ThrottlingCylinder)

    def run() -> None:
        ctrl.reset()
        args = (ctrl.params, ctrl.state, ctrl.fuzzy, 0, N, 2, 1e-3, rec, np.zeros(N_MEAS), np.zeros(N_DIAG))
        loop(act.initial_state(), p, lp, R, E, sp, noise, *args, np.zeros(N_SENSOR_STATE), DAQ().state())

    run()
    if not ctl:
        return
    lib = ctypes.CDLL(ctl)
    lib.cg_on()
    run()
    lib.cg_off()
    with open(out + ".maps", "w") as fo:  # the JIT code: anonymous executable mappings
        for i, line in enumerate(open("/proc/self/maps")):
            f = line.split()
            if "x" in f[1] and len(f) < 6:
                a, b = (int(x, 16) for x in f[0].split("-"))
                with open(f"{out}.seg{i}", "wb") as g:
                    g.write(ctypes.string_at(a, b - a))
                fo.write(f"{i} {a:x} {b:x}\n")


def costs(path: str) -> tuple[collections.Counter, collections.Counter]:
    """Self cost per (object, function) and per address of the symbol-less code, from an uncompressed dump."""
    ob = fn = None
    per_fn: collections.Counter = collections.Counter()
    per_addr: collections.Counter = collections.Counter()
    skip = False
    for line in open(path):
        if line.startswith("ob="):
            ob = line[3:].strip()
        elif line.startswith("fn="):
            fn = line[3:].strip()
        elif line.startswith("calls="):
            skip = True  # the next cost line is the call's inclusive cost
        elif line.startswith("0x"):
            f = line.split()  # address, line, Ir
            if skip:
                skip = False
                continue
            per_fn[(ob, fn)] += int(f[2])
            if ob == "???":
                per_addr[int(f[0], 16)] += int(f[2])
    return per_fn, per_addr


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--law", default="paper", choices=("paper", "robust"))
    ap.add_argument("--bulk", default="constant", choices=("constant", "entrained_air"))
    ap.add_argument("--out", default=None, help="prefix of the files kept (default: a temporary folder)")
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child is not None:
        child(a.law, a.bulk, *a.child)
        return 0
    tmp = tempfile.mkdtemp(prefix="arfic-profile-")
    out = a.out or os.path.join(tmp, "loop")
    me = [sys.executable, os.path.abspath(__file__), "--law", a.law, "--bulk", a.bulk, "--child"]
    subprocess.run(me + ["", out], check=True)  # compile or load the loop, outside valgrind
    src, ctl = os.path.join(tmp, "cgctl.c"), os.path.join(tmp, "cgctl.so")
    with open(src, "w") as f:
        f.write(CTL)
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", ctl, src], check=True)
    cg = out + ".cg"
    subprocess.run(
        ["valgrind", "--tool=callgrind", "--instr-atstart=no", "--dump-instr=yes", "--compress-pos=no"]
        + ["--compress-strings=no", f"--callgrind-out-file={cg}"]
        + me
        + [ctl, out],
        check=True,
        stderr=subprocess.DEVNULL,
    )
    per_fn, per_addr = costs(cg + ".1")
    print(f"Fig 9 ARFIC, law {a.law}, bulk {a.bulk}: instructions per period ({N}-period call, callgrind)")
    print(f"  total {sum(per_fn.values()) / N:9.1f}")
    for (ob, fn), c in per_fn.most_common(12):
        print(f"  {c / N:9.1f}  {os.path.basename(ob or '?')}  {fn}")
    lines, regs, calls = [], {}, collections.Counter()
    for seg in open(out + ".maps"):
        i, lo, hi = seg.split()
        lo, hi = int(lo, 16), int(hi, 16)
        if not any(lo <= x < hi for x in per_addr):
            continue
        dis = subprocess.run(
            ["objdump", "-D", "-b", "binary", "-m", "i386:x86-64", f"--adjust-vma={lo:#x}", f"{out}.seg{i}"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        for line in dis.splitlines():
            m = re.match(r"\s*([0-9a-f]+):\t(.*)", line)
            if not m:
                continue
            x, ins = int(m.group(1), 16), m.group(2).split("\t")[-1]
            c = per_addr.get(x, 0) / N
            lines.append(f"{c:8.2f} {x:x}: {ins}")
            r = re.match(r"movabs \$0x([0-9a-f]+),%(\w+)", ins)
            if r:
                regs[r.group(2)] = r.group(1)
            r = re.match(r"call\s+\*%(\w+)", ins)
            if r and c > 0:
                calls[regs.get(r.group(1), "?")] += c
    with open(out + ".annot", "w") as f:
        f.write("\n".join(lines) + "\n")
    print("  calls per period by target (indirect calls through a register loaded by movabs):")
    for t, c in calls.most_common():
        if c < 0.5:
            break
        print(f"  {c:9.1f}  0x{t}")
    print(f"  annotated disassembly: {out}.annot")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
