"""The whole closed loop in C: the reference the compiled loop's speed is held to ([D31]).

:func:`loop_source` translates (:mod:`arfic.export.translate`) the compiled loop itself,
:func:`arfic.simulation.simulate._run_compiled`, with everything it calls for one controller kernel and
one load kind: the load force, the sensors (:func:`arfic.plant.sensors.sense`), the controller in its
shell (the default ARC law, ARFIC's fuzzy layer), the record and the plant's RK4 step (the entrained-air
model included), each function numba inlines ``always_inline`` in C too (gcc then folds the RK4 steps'
literal bulk model and valve as LLVM does); a C entry point ``arfic_loop`` wraps the caller's arrays in
views.  Built with ``gcc -O2 -ffp-contract=off`` (no fast-math), it computes the compiled loop's numbers bit for bit
(``tests/export/test_loop_c.py``); ``arfic bench`` times both on the Fig 9 run (:mod:`benchmarks.loop`).

Injected sensor faults are not ported (their noise draws 64-bit unsigned integers): a profile with
faults is refused.
"""

from __future__ import annotations

import ctypes
import tempfile
from pathlib import Path

import numpy as np

from arfic.core.cache import njit
from arfic.control.base import N_MEAS, N_REF
from arfic.control.shell import controller_step
from arfic.export.build import compile_c
from arfic.export.c import _LAYOUTS, _layout_header
from arfic.export.translate import A, A2, D, I, Translator
from arfic.plant.dynamics import N_EXO, N_STATE
from arfic.plant.loads import load_bindings, refuse_load_states
from arfic.plant.params import PLANT
from arfic.plant.sensors import N_NOISE, N_SENSOR_STATE, SENSOR_P

from arfic.simulation.simulate import _run_compiled


@njit(cache=True)
def _no_faults(t, m, sp, sstate):
    """What the C port's sensors call instead of :func:`~arfic.plant.sensors.apply_faults` (no faults)."""
    return m


_MAIN = """
static ax_arr ax_view(const double *p, long n)
{
    ax_arr a;
    a.p = (double *)p;
    a.n = n;
    return a;
}

static ax_arr2 ax_view2(const double *p, long n0, long n1)
{
    ax_arr2 a;
    a.p = (double *)p;
    a.n0 = n0;
    a.n1 = n1;
    return a;
}

/* The translated arfic.simulation.simulate._run_compiled over the caller's arrays: periods k0 .. k0 + n_steps - 1;
 * *rows the periods done, returns the event.  R, E, noise: (n_steps, N_REF / N_EXO / N_NOISE) row-major;
 * rec: (columns, stride) row-major. */
long arfic_loop(double *x, const double *p, long np_, const double *load, long nload, const double *R,
                const double *E, const double *sp, long nsp, const double *noise, const double *cp, long ncp,
                double *cs, long ncs, const double *fz, long nfz, long k0, long n_steps, long n_sub, double dt,
                double *rec, long nrec, long stride, double *meas, double *diag, long ndiag, double *ss, double *rig,
                long nrig, long *rows)
{
    @RET@ r = ax_run_compiled(ax_view(x, @N_STATE@), ax_view(p, np_), ax_view(load, nload),
                              ax_view2(R, n_steps, @N_REF@), ax_view2(E, n_steps, @N_EXO@), ax_view(sp, nsp),
                              ax_view2(noise, n_steps, @N_NOISE@), ax_view(cp, ncp), ax_view(cs, ncs),
                              ax_view(fz, nfz), k0, n_steps, n_sub, dt, ax_view2(rec, nrec, stride),
                              ax_view(meas, @N_MEAS@), ax_view(diag, ndiag), ax_view(ss, @N_SENSOR_STATE@),
                              ax_view(rig, nrig));
    *rows = r.a[0];
    return r.a[1];
}
"""


def loop_source(kernel, load_cls: type) -> str:
    """The C99 of the closed loop of controller ``kernel`` (e.g. ``ARFIC.kernel``) and load kind ``load_cls``."""
    refuse_load_states(load_cls)
    own = {"KERNEL": kernel, **load_bindings(load_cls, compiled=False), "apply_faults": _no_faults}
    t = Translator({**_LAYOUTS, "ARFIC_PLANT_P": PLANT}, {**own, "STEP": controller_step}, "64", inline_as_numba=True)
    run = t.function(_run_compiled, (A, A, A, A2, A2, A, A2, A, A, A, I, I, I, D, A2, A, A, A, A))
    subs = {
        "RET": t.ctype(run.ret),
        "N_STATE": N_STATE,
        "N_MEAS": N_MEAS,
        "N_SENSOR_STATE": N_SENSOR_STATE,
        "N_EXO": N_EXO,
        "N_NOISE": N_NOISE,
        "N_REF": N_REF,
    }
    main = _MAIN
    for k, v in subs.items():
        main = main.replace(f"@{k}@", str(v))
    plant = "\n".join(f"#define ARFIC_PLANT_P_{name} {i}" for i, name in enumerate(PLANT._fields))
    head = (
        "/* The closed loop of arfic's compiled simulator, translated by arfic.export.loop_c. */\n#include <math.h>\n\n"
    )
    head += _layout_header(_LAYOUTS) + "\n" + plant + "\n\n"
    return head + t.emit() + "\n" + main


class CLoop:
    """The C loop of ``kernel`` and ``load_cls`` compiled (gcc -O2 -ffp-contract=off) and called through ctypes
    with the arguments of :func:`~arfic.simulation.simulate._run_compiled`: ``run(...) -> (rows, event)``."""

    def __init__(self, kernel, load_cls: type, folder: str | Path | None = None) -> None:
        self._tmp = None if folder is not None else tempfile.TemporaryDirectory()
        d = Path(folder if folder is not None else self._tmp.name)
        (d / "arfic_loop.c").write_text(loop_source(kernel, load_cls), encoding="utf-8")
        self._lib = ctypes.CDLL(str(compile_c([d / "arfic_loop.c"], d / "arfic_loop.so")))
        vec = np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")
        lg, db = ctypes.c_long, ctypes.c_double
        f = self._lib.arfic_loop
        f.argtypes = [vec, vec, lg, vec, lg, vec, vec, vec, lg, vec, vec, lg, vec, lg, vec, lg, lg, lg, lg, db]
        f.argtypes += [vec, lg, lg, vec, vec, lg, vec, vec, lg, ctypes.POINTER(lg)]
        f.restype = lg
        self._f = f

    def run(self, x, p, load, R, E, sp, noise, cparams, cstate, fuzzy, k0, n_steps, n_sub, dt, rec, meas, diag, sstate,
            rig):  # fmt: skip
        if sp[len(SENSOR_P)] > 0.0:
            raise ValueError("the C loop has no sensor faults (see the module's docstring)")
        rows = ctypes.c_long(0)
        ev = self._f(
            x, p, len(p), load, len(load), R, E, sp, len(sp), noise, cparams, len(cparams), cstate, len(cstate),
            fuzzy, len(fuzzy), int(k0), int(n_steps), int(n_sub), float(dt), rec, rec.shape[0], rec.shape[1], meas,
            diag, len(diag), sstate, rig, len(rig), ctypes.byref(rows),
        )  # fmt: skip
        return int(rows.value), int(ev)
