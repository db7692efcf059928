"""A numba IR rewrite: a slot number (``ARC_P.k1``, ``MEAS.t`` of :func:`arfic.declare.slots`) is a constant.

numba types a global namedtuple as a tuple value: every ``params[ARC_P.k1]`` lowered the whole
layout (up to a hundred fields) as a constant, took one field out of it and indexed the array, or a
tuple (``m[MEAS.t]``), with that run-time number.  LLVM folds all of it into the same machine
code, but building it was about a third of the compile time of a controller step.  Before type
inference this rewrite replaces ``SLOTS.name`` by its number, an index by it by a static index, and
drops the global when nothing else uses it.  Registered on import (by :mod:`arfic.cache`, which
every kernel module imports), for every function numba compiles in the process; it touches
only the layouts ``slots()`` made.
"""

from __future__ import annotations

from numba.core import ir
from numba.core.rewrites import Rewrite, register_rewrite


def _is_slots(value) -> bool:
    return isinstance(value, tuple) and getattr(type(value), "__arfic_slots__", False)


@register_rewrite("before-inference")
class SlotConstants(Rewrite):
    """``$s = global(SLOTS)``, ``$i = getattr($s, name)``, ``getitem(a, $i)`` → ``$i = const(n)``, ``a[n]``."""

    def __init__(self, state=None) -> None:
        super().__init__(state)
        self._uses: dict[str, int] | None = None  # uses of each variable in the function (one instance per pass)

    def _use_counts(self, func_ir) -> dict[str, int]:
        if self._uses is None:
            uses: dict[str, int] = {}
            for blk in func_ir.blocks.values():
                for inst in blk.body:
                    if not isinstance(inst, ir.Del):
                        for v in inst.list_vars():
                            uses[v.name] = uses.get(v.name, 0) + 1
            self._uses = uses
        return self._uses

    def match(self, func_ir, block, typemap, calltypes) -> bool:
        layouts: dict[str, tuple] = {}
        self.consts: dict[str, int] = {}
        for inst in block.body:
            if isinstance(inst, ir.Assign):
                v = inst.value
                if isinstance(v, ir.Global) and _is_slots(v.value):
                    layouts[inst.target.name] = v.value
                elif (isinstance(v, ir.Expr) and v.op == "getattr" and v.value.name in layouts
                      and v.attr in type(layouts[v.value.name])._fields):
                    self.consts[inst.target.name] = getattr(layouts[v.value.name], v.attr)
        self.block, self.layouts = block, layouts
        if self.consts:
            self._use_counts(func_ir)
        return bool(self.consts)

    def apply(self):
        uses = self._uses
        n_attr: dict[str, int] = {}  # the rewritten getattrs of each layout variable
        for inst in self.block.body:
            if isinstance(inst, ir.Assign) and inst.target.name in self.consts:
                n_attr[inst.value.value.name] = n_attr.get(inst.value.value.name, 0) + 1
        # the definition is one use: the global goes when the getattrs were all the others
        drop = {name for name in self.layouts if n_attr.get(name, 0) == uses.get(name, 0) - 1}
        new = self.block.copy()
        new.clear()
        for inst in self.block.body:
            if isinstance(inst, ir.Assign):
                v, target = inst.value, inst.target
                if target.name in drop:
                    continue
                if target.name in self.consts:
                    inst = ir.Assign(ir.Const(self.consts[target.name], v.loc), target, inst.loc)
                elif isinstance(v, ir.Expr) and v.op == "getitem" and v.index.name in self.consts:
                    inst = ir.Assign(ir.Expr.static_getitem(v.value, self.consts[v.index.name], v.index, v.loc),
                                     target, inst.loc)
            elif isinstance(inst, ir.Del) and inst.value in drop:
                continue
            new.append(inst)
        for name in drop:
            uses[name] = 0
        return new
