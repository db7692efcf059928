"""C99 from the compiled kernels' own source: each equation stays written once, in Python ([D26]).

:func:`translate` reads the Python source of a numba kernel and of every compiled function it calls
(``inspect`` and ``ast``), infers the type of every local (float64, int64, bool, a tuple of those, a
float64 array) from the arguments, and writes each function as a ``static`` C function with the same
statements in the same order.  Every arithmetic expression is written fully parenthesised from the
syntax tree, so C evaluates the same IEEE operations in the same order; numba's ``min``/``max`` and
numpy's ``np.minimum``/``np.maximum`` are small helpers with their exact semantics.

The subset (what the kernels use; anything else is a :class:`TranslateError` naming the file and line):
assignments (tuple targets and values evaluated before any store, as in Python; ``a = b = v``), ``+=`` and
friends, ``if``/``elif``/``else``, ``for … in range(…)``, ``while``, ``break``, ``continue``, ``return``;
numbers, names, tuples and lists of numbers, arrays indexed and sliced, tuples sliced by constants,
namedtuples built (by keyword too) and read by attribute, ``len``, ``.shape[0]``, ``.copy()`` of an array
no longer than the state, calls of other compiled functions (their default arguments filled in),
``float ** float`` (libm's ``pow``, as numba's ``llvm.pow``), the float-valued ``math`` functions of
libm (:data:`_MATH`), ``math.isfinite``, ``math.nan``, ``math.inf``, ``abs``, ``min``, ``max``, ``int``,
``float``, ``np.isfinite``, ``np.round`` of a float (``rint``), ``np.nan``, ``np.intp``; slot constants
(``ARC_P.k1``) become the enum names of ``arfic_ctrl_layout.h``, other
module-level numbers their values.  A call that writes to an array must be a whole statement, a whole
right-hand side or one element of a tuple on the right (C leaves the order of other operands open).
"""

from __future__ import annotations

import ast
import inspect
import math
import textwrap
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np
from numba.core.registry import CPUDispatcher

from arfic.core.declare import slot_values

D, I, B, A = "double", "long", "int", "ax_arr"  # float64, int64, bool, float64 array (pointer and length)
A2 = "ax_arr2"  # a C-contiguous 2-D float64 array (pointer and shape): a[i, j], and a[i] as a row
#: math functions that return a float, by C name (the same libm in both: numba calls it too)
_MATH = {
    n: n
    for n in (
        "sqrt",
        "exp",
        "log",
        "log10",
        "log1p",
        "expm1",
        "sin",
        "cos",
        "tan",
        "asin",
        "acos",
        "atan",
        "atan2",
        "sinh",
        "cosh",
        "tanh",
        "hypot",
        "copysign",
        "fabs",
    )
}
#: C keywords and <math.h> names a Python local must not take (it gets a trailing underscore)
_RESERVED = set(_MATH) | {
    "auto",
    "break",
    "case",
    "char",
    "const",
    "continue",
    "default",
    "do",
    "double",
    "else",
    "enum",
    "extern",
    "float",
    "for",
    "goto",
    "if",
    "inline",
    "int",
    "long",
    "register",
    "restrict",
    "return",
    "short",
    "signed",
    "sizeof",
    "static",
    "struct",
    "switch",
    "typedef",
    "union",
    "unsigned",
    "void",
    "volatile",
    "while",
    "y0",
    "y1",
    "yn",
    "j0",
    "j1",
    "jn",
    "isnan",
    "isfinite",
    "NAN",
    "INFINITY",
    "abs",
    "div",
    "time",
    "signal",
    "gamma",
    "round",
    "trunc",
    "floor",
    "ceil",
    "pow",
    "fmin",
    "fmax",
    "labs",
    "rint",
}


class TranslateError(ValueError):
    """Python the translator does not take (file:line and what)."""


@dataclass(frozen=True)
class Tup:
    """A tuple type: its element types (homogeneous ones become a C array inside a struct)."""

    items: tuple
    names: tuple = field(default=(), compare=False)  # a namedtuple's fields (read as attributes)

    @property
    def uniform(self) -> bool:
        return len(set(self.items)) == 1

    @property
    def cname(self) -> str:
        if self.uniform:
            return f"ax_u{len(self.items)}{_code(self.items[0])}"
        return "ax_t_" + "_".join(_code(t) for t in self.items)


def _code(t) -> str:
    return {D: "d", I: "l", B: "b", A: "a"}[t] if isinstance(t, str) else t.cname[3:]


def _unify(a, b, where):
    if a is None or a == b:
        return a if getattr(a, "names", None) else b
    if b is None:
        return a
    nums = {B: 0, I: 1, D: 2}
    if a in nums and b in nums:
        return a if nums[a] > nums[b] else b
    if isinstance(a, Tup) and isinstance(b, Tup) and len(a.items) == len(b.items):
        return Tup(tuple(_unify(x, y, where) for x, y in zip(a.items, b.items)), a.names or b.names)
    raise TranslateError(f"{where}: types {a} and {b} do not unify")


@dataclass
class _Func:
    py: Callable
    args: tuple
    cname: str
    tree: ast.FunctionDef = None
    glb: Mapping[str, Any] = None
    where: str = ""
    locals: dict = field(default_factory=dict)
    ret: Any = None
    reads: set = field(default_factory=set)
    aliases: dict = field(default_factory=dict)
    impure: bool = False
    assigned: set = field(default_factory=set)


class Translator:
    """Translate ``root`` (a numba dispatcher) and its callees; ``replace`` swaps globals (the shell's KERNEL),
    ``layouts`` maps slot tuples to their C names, ``copy_max`` is the C length bound of ``.copy()``."""

    def __init__(
        self, layouts: Mapping[str, Any], replace: Mapping[str, Any] | None = None, copy_max: str = "ARFIC_CTRL_N_STATE"
    ) -> None:
        self.layouts = {id(v): k for k, v in layouts.items()}
        self.replace = dict(replace or {})
        self.copy_max = copy_max
        self.funcs: dict[tuple, _Func] = {}
        self.order: list[_Func] = []
        self.tuples: list[Tup] = []
        self._names: dict[str, int] = {}

    # ------------------------------------------------------------------ collecting and typing
    def function(self, disp, args: tuple) -> _Func:
        py = disp.py_func if isinstance(disp, CPUDispatcher) else disp
        key = (py, args)
        if key in self.funcs:
            return self.funcs[key]
        base = py.__name__.lstrip("_")
        n = self._names.get(base, 0)
        self._names[base] = n + 1
        f = _Func(py, args, f"ax_{base}" + (f"_{n + 1}" if n else ""))
        self.funcs[key] = f
        src = textwrap.dedent(inspect.getsource(py))
        f.tree = next(n for n in ast.parse(src).body if isinstance(n, ast.FunctionDef))
        f.glb = {**py.__globals__, **self.replace}
        f.where = f"{inspect.getsourcefile(py)}:{inspect.getsourcelines(py)[1]}"
        params = [a.arg for a in f.tree.args.args]
        if len(params) != len(args):
            raise TranslateError(f"{f.where}: {py.__name__} takes {len(params)} arguments, called with {len(args)}")
        f.locals = dict(zip(params, args))
        f.assigned = {n.id for n in ast.walk(f.tree) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)}
        for _ in range(8):  # to a fixed point: a local's type is the union of what it is given
            before = (dict(f.locals), f.ret)
            self._type_body(f, f.tree.body)
            if (dict(f.locals), f.ret) == before:
                break
        f.reads = {n.id for n in ast.walk(f.tree) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load)}
        f.impure = any(
            isinstance(n, (ast.Assign, ast.AugAssign))
            and any(
                isinstance(t, ast.Subscript)
                or (isinstance(t, ast.Tuple) and any(isinstance(e, ast.Subscript) for e in t.elts))
                for t in (n.targets if isinstance(n, ast.Assign) else [n.target])
            )
            for n in ast.walk(f.tree)
        )
        f.impure = f.impure or any(
            self._callee(f, c) is not None and self._callee(f, c).impure
            for c in ast.walk(f.tree)
            if isinstance(c, ast.Call)
        )
        self.order.append(f)
        return f

    def _err(self, f: _Func, node, msg: str):
        return TranslateError(f"{f.where.rsplit(':', 1)[0]}:{int(f.where.rsplit(':', 1)[1]) + node.lineno - 1}: {msg}")

    def _global(self, f: _Func, name: str):
        if name in f.glb:
            return f.glb[name]
        import builtins

        if hasattr(builtins, name):
            return getattr(builtins, name)
        raise self._err(f, f.tree, f"unknown name {name!r}")

    def _resolve(self, f: _Func, node):
        """The Python object a Name/Attribute chain of globals denotes (None for a local)."""
        if isinstance(node, ast.Name):
            if node.id in f.aliases:
                return f.aliases[node.id]
            if node.id in f.locals:
                return None
            return self._global(f, node.id)
        if isinstance(node, ast.Attribute):
            base = self._resolve(f, node.value)
            if base is None:
                return None
            return getattr(base, node.attr)
        return None

    def _callee(self, f: _Func, call: ast.Call):
        obj = self._resolve(f, call.func) if isinstance(call.func, (ast.Name, ast.Attribute)) else None
        if isinstance(obj, CPUDispatcher):
            return self.funcs.get((obj.py_func, tuple(self.type_of(f, a) for a in self._call_args(call, obj))))
        return None

    def _assign_type(self, f: _Func, target, t, node):
        if isinstance(target, ast.Name):
            if isinstance(t, str) and t == "slots":
                return
            f.locals[target.id] = _unify(f.locals.get(target.id), t, f.where)
        elif isinstance(target, ast.Tuple):
            if not (isinstance(t, Tup) and len(t.items) == len(target.elts)):
                raise self._err(f, node, f"cannot unpack {t} into {len(target.elts)} names")
            for e, et in zip(target.elts, t.items):
                self._assign_type(f, e, et, node)
        elif isinstance(target, ast.Subscript):
            bt = self.type_of(f, target.value)
            if not (bt in (A, A2) or (isinstance(bt, Tup) and bt.uniform)):
                raise self._err(f, node, "stores go to arrays and lists")
        else:
            raise self._err(f, node, f"cannot assign to {ast.dump(target)}")

    def _type_body(self, f: _Func, body):
        for st in body:
            if isinstance(st, ast.Assign):
                v = st.value
                if len(st.targets) > 1:
                    if not all(isinstance(t, ast.Name) for t in st.targets):
                        raise self._err(f, st, "a chained assignment stores to names only")
                    for t in st.targets:
                        self._assign_type(f, t, self.type_of(f, v), st)
                    continue
                obj = self._resolve(f, v) if isinstance(v, ast.Name) else None
                if isinstance(st.targets[0], ast.Name) and obj is not None and id(obj) in self.layouts:
                    f.aliases[st.targets[0].id] = obj  # P = CTRL_P: a name for the slot tuple
                    continue
                if isinstance(st.targets[0], ast.Tuple) and isinstance(v, ast.Tuple):
                    t = Tup(tuple(self.type_of(f, e) for e in v.elts))
                else:
                    t = self.type_of(f, v)
                self._assign_type(f, st.targets[0], t, st)
            elif isinstance(st, ast.AugAssign):
                t = self.type_of(f, ast.BinOp(st.target, st.op, st.value))
                if isinstance(st.target, ast.Name):
                    self._assign_type(f, st.target, t, st)
            elif isinstance(st, ast.If):
                self.type_of(f, st.test)
                self._type_body(f, st.body)
                self._type_body(f, st.orelse)
            elif isinstance(st, ast.For):
                it = st.iter
                if not (
                    isinstance(it, ast.Call)
                    and isinstance(it.func, ast.Name)
                    and it.func.id == "range"
                    and isinstance(st.target, ast.Name)
                    and not st.orelse
                ):
                    raise self._err(f, st, "only `for NAME in range(...)`")
                for a in st.iter.args:
                    if self.type_of(f, a) not in (I, B):
                        raise self._err(f, st, "range() of integers")
                self._assign_type(f, st.target, I, st)
                self._type_body(f, st.body)
            elif isinstance(st, ast.While):
                if st.orelse:
                    raise self._err(f, st, "no while ... else")
                self.type_of(f, st.test)
                self._type_body(f, st.body)
            elif isinstance(st, ast.Return):
                if st.value is not None:
                    f.ret = _unify(f.ret, self.type_of(f, st.value), f.where)
            elif isinstance(st, ast.Expr):
                if not (isinstance(st.value, ast.Constant) and isinstance(st.value.value, str)):
                    self.type_of(f, st.value)
            elif not isinstance(st, (ast.Break, ast.Continue, ast.Pass)):
                raise self._err(f, st, f"statement {type(st).__name__} is not translated")

    def type_of(self, f: _Func, e):
        if isinstance(e, ast.Constant):
            v = e.value
            if isinstance(v, bool):
                return B
            if isinstance(v, int):
                return I
            if isinstance(v, float):
                return D
            raise self._err(f, e, f"constant {v!r}")
        if isinstance(e, ast.Name):
            if e.id in f.locals:
                return f.locals[e.id]
            if e.id in f.aliases:
                return "slots"
            if e.id in f.assigned:
                return None  # typed on a later pass
            return self._value_type(f, e, self._global(f, e.id))
        if isinstance(e, ast.Attribute):
            if e.attr == "shape":
                return "shape"
            if isinstance(e.value, ast.Name) and e.value.id in f.locals:
                return self._field(f, e)[1]
            obj = self._resolve(f, e)
            if obj is None:
                raise self._err(f, e, f"attribute {e.attr} of a local")
            return self._value_type(f, e, obj)
        if isinstance(e, (ast.Tuple, ast.List)):
            return Tup(tuple(self.type_of(f, x) for x in e.elts))
        if isinstance(e, ast.BinOp):
            a, b = self.type_of(f, e.left), self.type_of(f, e.right)
            if not isinstance(
                e.op, (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.FloorDiv, ast.Mod, ast.BitOr, ast.BitAnd, ast.Pow)
            ):
                raise self._err(f, e, f"operator {type(e.op).__name__} is not translated")
            if isinstance(e.op, ast.Pow):
                if (a, b) != (D, D):  # numba's float ** int multiplies; only llvm.pow (libm's pow) is taken
                    raise self._err(f, e, "operator Pow: ** of two floats only")
                return D
            if isinstance(e.op, (ast.FloorDiv, ast.Mod)) and D in (a, b):
                raise self._err(f, e, f"{type(e.op).__name__} of floats is not translated (integers only)")
            if isinstance(e.op, ast.Div):
                return D
            if isinstance(e.op, (ast.BitOr, ast.BitAnd)):
                return I if I in (a, b) else B
            return D if D in (a, b) else I
        if isinstance(e, ast.UnaryOp):
            t = self.type_of(f, e.operand)
            return B if isinstance(e.op, ast.Not) else (I if t == B else t)
        if isinstance(e, (ast.Compare, ast.BoolOp)):
            for x in [e.left] + e.comparators if isinstance(e, ast.Compare) else e.values:
                self.type_of(f, x)
            return B
        if isinstance(e, ast.IfExp):
            self.type_of(f, e.test)
            return _unify(self.type_of(f, e.body), self.type_of(f, e.orelse), f.where)
        if isinstance(e, ast.Subscript):
            bt = self.type_of(f, e.value)
            if bt == "shape":
                return I
            if isinstance(e.slice, ast.Slice):
                if isinstance(bt, Tup):
                    lo, hi = self._tuple_bounds(f, e, bt)
                    return Tup(bt.items[lo:hi])
                if bt != A:
                    raise self._err(f, e, "slices of arrays and tuples only")
                return A
            it = self.type_of(f, e.slice)
            if bt == A2:
                return D if isinstance(e.slice, ast.Tuple) and len(e.slice.elts) == 2 else A
            if bt == A:
                return D
            if isinstance(bt, Tup):
                if bt.uniform:
                    return bt.items[0]
                k = self._const_int(f, e.slice)
                return bt.items[k]
            raise self._err(f, e, f"subscript of {bt} with {it}")
        if isinstance(e, ast.Call):
            return self._call_type(f, e)
        raise self._err(f, e, f"expression {type(e).__name__} is not translated")

    def _value_type(self, f, e, obj):
        if isinstance(obj, bool):
            return B
        if isinstance(obj, (int, np.integer)):
            return I
        if isinstance(obj, (float, np.floating)):
            return D
        if id(obj) in self.layouts:
            return "slots"
        return "object"

    def _field(self, f: _Func, e: ast.Attribute) -> tuple:
        """(index, type) of the field ``e.attr`` of a local namedtuple ``e.value``."""
        t = f.locals[e.value.id]
        if t is None:
            return 0, None  # typed on a later pass
        if not (isinstance(t, Tup) and e.attr in t.names):
            raise self._err(f, e, f"attribute {e.attr} of a local that is not a namedtuple with that field")
        i = t.names.index(e.attr)
        return i, t.items[i]

    def _tuple_bounds(self, f: _Func, e: ast.Subscript, t: Tup) -> tuple:
        sl = e.slice
        if sl.step is not None:
            raise self._err(f, e, "slices without a step")
        lo = self._const_int(f, sl.lower) if sl.lower is not None else 0
        hi = self._const_int(f, sl.upper) if sl.upper is not None else len(t.items)
        return range(len(t.items))[lo:hi].start, range(len(t.items))[lo:hi].stop

    def _call_args(self, call: ast.Call, obj) -> list:
        """The arguments of ``call``, a compiled function's defaults filled in for those left out."""
        args = list(call.args)
        if isinstance(obj, CPUDispatcher):
            py = obj.py_func
            missing = py.__code__.co_argcount - len(args)
            defaults = py.__defaults__ or ()
            if 0 < missing <= len(defaults):
                for v in defaults[len(defaults) - missing :]:
                    node = ast.parse(repr(v), mode="eval").body
                    for sub in ast.walk(node):
                        sub.lineno, sub.col_offset = call.lineno, call.col_offset
                    args.append(node)
        return args

    @staticmethod
    def _namedtuple(obj) -> bool:
        return isinstance(obj, type) and issubclass(obj, tuple) and hasattr(obj, "_fields")

    def _expand(self, f: _Func, args: list) -> list:
        """``*slot_values(a, LAYOUT)`` in a call's arguments as ``a[LAYOUT.name]``, one per slot."""
        out = []
        for x in args:
            call = x.value if isinstance(x, ast.Starred) else None
            if call is None:
                out.append(x)
                continue
            obj = self._resolve(f, call.func) if isinstance(call, ast.Call) else None
            lay = self._resolve(f, call.args[1]) if obj is slot_values and len(call.args) == 2 else None
            if lay is None or id(lay) not in self.layouts:
                raise self._err(f, x, "*args only as *slot_values(array, LAYOUT)")
            for name in lay._fields:
                node = ast.Subscript(
                    value=call.args[0],
                    slice=ast.Attribute(value=call.args[1], attr=name, ctx=ast.Load()),
                    ctx=ast.Load(),
                )
                out.append(ast.copy_location(node, x))
                ast.copy_location(node.slice, x)
        return out

    def _fields_of(self, f: _Func, e: ast.Call, obj) -> list:
        """The arguments of a namedtuple's construction in its fields' order."""
        by_name = dict(zip(obj._fields, self._expand(f, e.args)))
        for k in e.keywords:
            if k.arg not in obj._fields or k.arg in by_name:
                raise self._err(f, e, f"{obj.__name__}: field {k.arg!r} unknown or given twice")
            by_name[k.arg] = k.value
        if len(by_name) != len(obj._fields):
            raise self._err(f, e, f"{obj.__name__}: every field must be given")
        return [by_name[n] for n in obj._fields]

    def _const_int(self, f, e) -> int:
        if isinstance(e, ast.Constant) and isinstance(e.value, int):
            return e.value
        if isinstance(e, ast.UnaryOp) and isinstance(e.op, ast.USub):
            return -self._const_int(f, e.operand)
        obj = self._resolve(f, e) if isinstance(e, (ast.Name, ast.Attribute)) else None
        if isinstance(obj, (int, np.integer)) and not isinstance(obj, bool):
            return int(obj)
        raise self._err(f, e, "an index into a mixed tuple must be a constant")

    def _call_type(self, f: _Func, e: ast.Call):
        fn = e.func
        obj = self._resolve(f, fn) if isinstance(fn, (ast.Name, ast.Attribute)) else None
        if self._namedtuple(obj):
            return Tup(tuple(self.type_of(f, a) for a in self._fields_of(f, e, obj)), tuple(obj._fields))
        if e.keywords:
            raise self._err(f, e, "no keyword arguments (but to build a namedtuple)")
        if isinstance(fn, ast.Attribute) and fn.attr == "copy" and not e.args:
            if self.type_of(f, fn.value) != A:
                raise self._err(f, e, ".copy() of arrays only")
            return A
        args = [self.type_of(f, a) for a in self._call_args(e, obj)]
        if isinstance(obj, CPUDispatcher):
            g = self.function(obj, tuple(args))
            if g.ret is None:
                return "void"
            return g.ret
        if obj is len:
            return I
        if obj in (min, max):
            t = None
            for a in args:
                t = _unify(t, a, f.where)
            return t
        if obj is abs:
            return args[0]
        if obj is int or obj is np.intp:
            return I
        if obj is float:
            return D
        if obj in (np.isfinite, np.isnan, math.isfinite, math.isnan):
            return B
        if obj in (np.minimum, np.maximum):
            return D
        if obj is np.round and len(args) == 1 and args[0] == D:
            return D
        if (
            obj is not None
            and getattr(obj, "__module__", None) == "math"
            or (obj is not None and getattr(math, getattr(obj, "__name__", ""), None) is obj)
        ):
            if obj.__name__ not in _MATH:
                raise self._err(f, e, f"math.{obj.__name__} is not translated")
            return D
        raise self._err(f, e, f"call of {ast.unparse(fn)} is not translated")

    # ------------------------------------------------------------------ emitting C
    def _tuple_c(self, t: Tup) -> str:
        for x in t.items:
            if isinstance(x, Tup):
                self._tuple_c(x)
        if t not in self.tuples:
            self.tuples.append(t)
        return t.cname

    def ctype(self, t) -> str:
        if isinstance(t, Tup):
            return self._tuple_c(t)
        if t == "void":
            return "void"
        return t

    def _name(self, n: str) -> str:
        return n + "_" if n in _RESERVED else n

    def emit(self) -> str:
        """The C of every function reached, callees first, after the helpers they use."""
        bodies = [self._emit_func(f) for f in self.order]
        protos = [self._proto(f) + ";" for f in self.order]
        structs = []
        for t in self.tuples:
            if t.uniform:
                structs.append(f"typedef struct {{ {self.ctype(t.items[0])} a[{len(t.items)}]; }} {t.cname};")
            else:
                fields = " ".join(f"{self.ctype(x)} v{i};" for i, x in enumerate(t.items))
                structs.append(f"typedef struct {{ {fields} }} {t.cname};")
        code = "\n".join(structs + [""] + protos + [""] + bodies)
        helpers = [
            h
            for h in PRELUDE.split("\n\n")
            if (h.startswith("typedef") and (A2 not in h or A2 in code))
            or (not h.startswith("typedef") and _defines(h) in code)
        ]
        return "\n\n".join(helpers) + "\n\n" + code

    def _proto(self, f: _Func) -> str:
        params = [a.arg for a in f.tree.args.args]
        args = ", ".join(f"{self.ctype(t)} {self._name(p)}" for p, t in zip(params, f.args))
        return f"static {self.ctype(f.ret) if f.ret is not None else 'void'} {f.cname}({args or 'void'})"

    def _emit_func(self, f: _Func) -> str:
        self._f = f
        self._tmp = 0
        self._copies = 0
        self._tmp_decls = []
        params = [a.arg for a in f.tree.args.args]
        body = []
        for st in f.tree.body:
            body += self._stmt(st, 1)
        head = [f"/* {f.py.__module__}.{f.py.__qualname__} ({f.where.split('/src/')[-1]}) */", self._proto(f), "{"]
        unused = []
        for n, t in f.locals.items():
            if n not in params and t is not None:
                init = "{0}" if isinstance(t, Tup) or t in (A, A2) else "0"
                head.append(f"    {self.ctype(t)} {self._name(n)} = {init};")
            if n not in f.reads:
                unused.append(n)
        for k in range(self._copies):
            head.append(f"    double ax_copy{k}[{self.copy_max}];")
        tmps = [f"    {decl}" for decl in self._tmp_decls]
        voids = [f"    (void){self._name(n)};" for n in unused]  # an argument or name the function never reads
        return "\n".join(head + tmps + voids + body + ["}", ""])

    def _new_tmp(self, t) -> str:
        name = f"ax_t{self._tmp}"
        self._tmp += 1
        init = "{0}" if isinstance(t, Tup) or t in (A, A2) else "0"
        self._tmp_decls.append(f"{self.ctype(t)} {name} = {init};")
        return name

    def _stmt(self, st, d: int) -> list[str]:
        f, ind = self._f, "    " * d
        if isinstance(st, ast.Assign):
            tgt, v = st.targets[0], st.value
            if isinstance(tgt, ast.Name) and tgt.id in f.aliases:
                return []
            if len(st.targets) > 1:  # a = b = v: v once, then the stores left to right
                tmp = self._new_tmp(self.type_of(f, v))
                out = [f"{ind}{tmp} = {_bare(self._expr(v, whole=True))};"]
                for t_ in st.targets:
                    out += self._store(t_, tmp, d)
                return out
            if isinstance(tgt, ast.Tuple):
                if isinstance(v, ast.Tuple) and self._independent(tgt, v):  # a, b = x, y: one store after another
                    out = []
                    for t_, e in zip(tgt.elts, v.elts):
                        out += self._store(t_, self._expr(e, whole=True), d)
                    return out
                if isinstance(v, ast.Tuple):  # every value first, in order, then the stores
                    out, tmps = [], []
                    for e in v.elts:
                        t = self.type_of(f, e)
                        tmp = self._new_tmp(t)
                        out.append(f"{ind}{tmp} = {self._expr(e, whole=True)};")
                        tmps.append(tmp)
                    for e, tmp in zip(tgt.elts, tmps):
                        out += self._store(e, tmp, d)
                    return out
                t = self.type_of(f, v)
                tmp = self._new_tmp(t)
                out = [f"{ind}{tmp} = {self._expr(v, whole=True)};"]
                for i, e in enumerate(tgt.elts):
                    out += self._store(e, self._member(tmp, t, i), d)
                return out
            return self._store(tgt, self._expr(v, whole=True), d)
        if isinstance(st, ast.AugAssign):
            op = self._binop_c(st.op)
            if isinstance(st.target, ast.Name):
                n = self._name(st.target.id)
                v = self._binop_expr(
                    st.op, n, self._expr(st.value), self.type_of(f, st.target), self.type_of(f, st.value)
                )
                return [f"{ind}{n} = {_bare(v)};"]
            if isinstance(st.target, ast.Subscript):
                base = self._expr(st.target.value)
                idx = self._expr(st.target.slice)
                tmp = self._new_tmp(I)
                ref = f"{base}.{'p' if self.type_of(f, st.target.value) == A else 'a'}[{tmp}]"
                tv = self.type_of(f, st.value)
                return [
                    f"{ind}{tmp} = {idx};",
                    f"{ind}{ref} = {_bare(self._binop_expr(st.op, ref, self._expr(st.value), D, tv))};",
                ]
            raise self._err(f, st, f"augmented assignment {op}")
        if isinstance(st, ast.If):
            out = [f"{ind}if ({_bare(self._expr(st.test))}) {{"]
            for s in st.body:
                out += self._stmt(s, d + 1)
            if st.orelse:
                out.append(f"{ind}}} else {{")
                for s in st.orelse:
                    out += self._stmt(s, d + 1)
            out.append(f"{ind}}}")
            return out
        if isinstance(st, ast.For):
            a = [self._expr(x) for x in st.iter.args]
            lo, hi = ("0", a[0]) if len(a) == 1 else (a[0], a[1])
            if len(a) == 3:
                raise self._err(f, st, "range() with a step")
            k, end = self._new_tmp(I), self._new_tmp(I)
            v = self._name(st.target.id)
            out = [f"{ind}{end} = {hi};", f"{ind}for ({k} = {lo}; {k} < {end}; {k}++) {{", f"{ind}    {v} = {k};"]
            for s in st.body:
                out += self._stmt(s, d + 1)
            out.append(f"{ind}}}")
            return out
        if isinstance(st, ast.While):
            test = _bare(self._expr(st.test))
            out = [f"{ind}while ({test}) {{" if test != "1" else f"{ind}for (;;) {{"]
            for s in st.body:
                out += self._stmt(s, d + 1)
            out.append(f"{ind}}}")
            return out
        if isinstance(st, ast.Return):
            if st.value is None:
                return [f"{ind}return;"]
            v = self._expr(st.value, whole=True, as_type=f.ret)
            return [f"{ind}return {_bare(v)};"]
        if isinstance(st, ast.Expr):
            if isinstance(st.value, ast.Constant) and isinstance(st.value.value, str):
                return []
            return [f"{ind}(void){self._expr(st.value, whole=True)};"]
        if isinstance(st, ast.Break):
            return [f"{ind}break;"]
        if isinstance(st, ast.Continue):
            return [f"{ind}continue;"]
        if isinstance(st, ast.Pass):
            return []
        raise self._err(f, st, f"statement {type(st).__name__}")

    def _independent(self, tgt: ast.Tuple, v: ast.Tuple) -> bool:
        """No value reads what a target writes and no value calls a function that writes arrays."""
        written = set()
        for t in tgt.elts:
            n = t.value if isinstance(t, ast.Subscript) else t
            if not isinstance(n, ast.Name):
                return False
            written.add(n.id)
        for e in v.elts:
            for n in ast.walk(e):
                if isinstance(n, ast.Name) and n.id in written:
                    return False
                if isinstance(n, ast.Call):
                    g = self._callee(self._f, n)
                    if g is not None and g.impure:
                        return False
        return True

    def _member(self, base: str, t, i: int) -> str:
        return f"{base}.a[{i}]" if t.uniform else f"{base}.v{i}"

    def _store(self, tgt, value: str, d: int) -> list[str]:
        f, ind = self._f, "    " * d
        if isinstance(tgt, ast.Name):
            if tgt.id not in f.reads:
                return [f"{ind}(void)({value});"] if "(" in value else []
            return [f"{ind}{self._name(tgt.id)} = {_bare(value)};"]
        if isinstance(tgt, ast.Subscript):
            bt = self.type_of(f, tgt.value)
            base = self._expr(tgt.value)
            if bt == A2 and isinstance(tgt.slice, ast.Tuple):
                i, j = (_bare(self._expr(x)) for x in tgt.slice.elts)
                return [f"{ind}{base}.p[({i}) * {base}.n1 + ({j})] = {_bare(value)};"]
            if bt == A:
                return [f"{ind}{base}.p[{_bare(self._expr(tgt.slice))}] = {_bare(value)};"]
            return [f"{ind}{base}.a[{_bare(self._expr(tgt.slice))}] = {_bare(value)};"]
        raise self._err(f, tgt, "store")

    @staticmethod
    def _binop_c(op) -> str:
        ops = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.BitOr: "|", ast.BitAnd: "&"}
        if type(op) not in ops:
            raise TranslateError(f"operator {type(op).__name__} is not translated")
        return ops[type(op)]

    def _binop_expr(self, op, a: str, b: str, ta, tb) -> str:
        if isinstance(op, ast.Pow):
            return f"pow({a}, {b})"
        if isinstance(op, ast.FloorDiv):
            return f"ax_floordiv({a}, {b})"
        if isinstance(op, ast.Mod):
            return f"ax_mod({a}, {b})"
        c = self._binop_c(op)
        if c == "/" and ta != D and tb != D:
            return f"((double)({a}) / (double)({b}))"
        return f"({a} {c} {b})"

    def _expr(self, e, whole: bool = False, as_type=None) -> str:
        f = self._f
        if isinstance(e, ast.Constant):
            v = e.value
            if isinstance(v, bool):
                return "1" if v else "0"
            if isinstance(v, int):
                return f"{v}L" if abs(v) > 2**31 - 1 else str(v)
            return _c_float(v)
        if isinstance(e, ast.Name):
            if e.id in f.locals:
                return self._name(e.id)
            obj = f.aliases.get(e.id) or self._global(f, e.id)
            if id(obj) in self.layouts:
                return self.layouts[id(obj)]
            return self._const(e, obj)
        if isinstance(e, ast.Attribute):
            if isinstance(e.value, ast.Name) and e.value.id in f.locals:
                return self._member(self._name(e.value.id), f.locals[e.value.id], self._field(f, e)[0])
            obj = self._resolve(f, e)
            base = self._resolve(f, e.value)
            if base is not None and id(base) in self.layouts:
                return f"{self.layouts[id(base)]}_{e.attr}"
            return self._const(e, obj)
        if isinstance(e, (ast.Tuple, ast.List)):
            t = self.type_of(f, e) if as_type is None else as_type
            parts = [
                self._expr(x, as_type=t.items[i] if isinstance(t.items[i], Tup) else None) for i, x in enumerate(e.elts)
            ]
            for x in e.elts:
                self._check_pure(x)
            inner = ", ".join(parts)
            return f"(({t.cname}){{{{{inner}}}}})" if t.uniform else f"(({t.cname}){{{inner}}})"
        if isinstance(e, ast.BinOp):
            self._check_pure(e.left), self._check_pure(e.right)
            return self._binop_expr(
                e.op, self._expr(e.left), self._expr(e.right), self.type_of(f, e.left), self.type_of(f, e.right)
            )
        if isinstance(e, ast.UnaryOp):
            self._check_pure(e.operand)
            x = self._expr(e.operand)
            if isinstance(e.op, ast.Not):
                return f"(!{x})"
            if isinstance(e.op, ast.USub):
                return f"(-{x})"
            if isinstance(e.op, ast.UAdd):
                return x
            raise self._err(f, e, "unary operator")
        if isinstance(e, ast.Compare):
            ops = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}
            parts, left = [], e.left
            for op, right in zip(e.ops, e.comparators):
                if type(op) not in ops:
                    raise self._err(f, e, f"comparison {type(op).__name__}")
                self._check_pure(left), self._check_pure(right)
                parts.append(f"({self._expr(left)} {ops[type(op)]} {self._expr(right)})")
                left = right
            return parts[0] if len(parts) == 1 else "(" + " && ".join(parts) + ")"
        if isinstance(e, ast.BoolOp):
            c = " && " if isinstance(e.op, ast.And) else " || "
            for x in e.values:
                self._check_pure(x)
                if self.type_of(f, x) != B:
                    raise self._err(f, e, "and/or of truth values only")
            return "(" + c.join(self._expr(x) for x in e.values) + ")"
        if isinstance(e, ast.IfExp):
            t = self.type_of(f, e) if as_type is None else as_type
            for x in (e.test, e.body, e.orelse):
                self._check_pure(x)
            return f"({self._expr(e.test)} ? {self._cast(e.body, t)} : {self._cast(e.orelse, t)})"
        if isinstance(e, ast.Subscript):
            bt = self.type_of(f, e.value)
            if bt == "shape":
                if self._const_int(f, e.slice) != 0:
                    raise self._err(f, e, "shape[0] only")
                rows = "n0" if self.type_of(f, e.value.value) == A2 else "n"  # a 2-D array: its rows
                return f"{self._expr(e.value.value)}.{rows}"
            base = self._expr(e.value)
            if isinstance(e.slice, ast.Slice) and isinstance(bt, Tup):  # a new tuple of the members
                self._check_pure(e.value)
                lo, hi = self._tuple_bounds(f, e, bt)
                t = Tup(bt.items[lo:hi])
                pre = ""
                if not isinstance(e.value, ast.Name):  # evaluated once, into a temporary
                    tmp = self._new_tmp(bt)
                    pre, base = f"{tmp} = {_bare(base)}, ", tmp
                inner = ", ".join(self._member(base, bt, i) for i in range(lo, hi))
                lit = self._literal(t, inner)
                return f"(({pre}{lit}))" if pre else lit
            if isinstance(e.slice, ast.Slice):
                if e.slice.step is not None:
                    raise self._err(f, e, "slices without a step")
                lo = self._expr(e.slice.lower) if e.slice.lower is not None else "0"
                hi = self._expr(e.slice.upper) if e.slice.upper is not None else f"{base}.n"
                return f"ax_slice({base}, {lo}, {hi})"
            if bt == A2:
                if isinstance(e.slice, ast.Tuple):
                    i, j = (_bare(self._expr(x)) for x in e.slice.elts)
                    return f"{base}.p[({i}) * {base}.n1 + ({j})]"
                return f"ax_row({base}, {_bare(self._expr(e.slice))})"
            if bt == A:
                return f"{base}.p[{self._expr(e.slice)}]"
            if bt.uniform:
                return f"{base}.a[{self._expr(e.slice)}]"
            return f"{base}.v{self._const_int(f, e.slice)}"
        if isinstance(e, ast.Call):
            return self._call(e, whole)
        raise self._err(f, e, f"expression {type(e).__name__}")

    def _literal(self, t: Tup, inner: str) -> str:
        """A compound literal of the tuple type ``t`` from its members' C, ``inner``."""
        return f"(({self._tuple_c(t)}){{{{{inner}}}}})" if t.uniform else f"(({self._tuple_c(t)}){{{inner}}})"

    def _cast(self, e, t) -> str:
        s = self._expr(e, as_type=t if isinstance(t, Tup) else None)
        et = self.type_of(self._f, e)
        if t == D and et in (I, B):
            return f"(double)({s})"
        return s

    def _check_pure(self, e):
        if isinstance(e, ast.Call):
            g = self._callee(self._f, e)
            if g is not None and g.impure:
                raise self._err(
                    self._f,
                    e,
                    f"{ast.unparse(e.func)} writes to an array: call it as a statement or the whole right-hand side",
                )

    def _const(self, e, obj) -> str:
        if isinstance(obj, bool):
            return "1" if obj else "0"
        if isinstance(obj, (int, np.integer)):
            return str(int(obj))
        if isinstance(obj, (float, np.floating)):
            return _c_float(float(obj))
        raise self._err(self._f, e, f"{ast.unparse(e)} is not a number")

    def _call(self, e: ast.Call, whole: bool) -> str:
        f, fn = self._f, e.func
        if not whole:
            self._check_pure(e)
        if isinstance(fn, ast.Attribute) and fn.attr == "copy":
            k = self._copies
            self._copies += 1
            return f"ax_copy({self._expr(fn.value)}, ax_copy{k}, {self.copy_max})"
        obj = self._resolve(f, fn)
        if self._namedtuple(obj):
            t = self._call_type(f, e)
            vals = self._fields_of(f, e, obj)
            for a in vals:
                self._check_pure(a)
            parts = [self._cast(a, ti) for a, ti in zip(vals, t.items)]
            return self._literal(t, ", ".join(parts))
        nodes = self._call_args(e, obj)
        if obj is len and isinstance(nodes[0], (ast.Name, ast.Attribute)):
            slot_tuple = self._resolve(f, nodes[0])
            if isinstance(slot_tuple, tuple):  # len() of a module-level slot tuple: a number
                return str(len(slot_tuple))
        args = [self._expr(a) for a in nodes]
        for a in nodes:
            self._check_pure(a)
        types = [self.type_of(f, a) for a in nodes]
        if isinstance(obj, CPUDispatcher):
            g = self.function(obj, tuple(types))
            return f"{g.cname}({', '.join(args)})"
        if obj is len:
            t = types[0]
            if isinstance(t, Tup):
                return str(len(t.items))
            if t == "slots":
                return str(len(self._resolve(f, e.args[0])))
            return f"{args[0]}.n"
        if obj in (min, max):
            t = self._call_type(f, e)
            cast = [f"(double)({a})" if t == D and ty != D else a for a, ty in zip(args, types)]
            name = ("ax_min" if obj is min else "ax_max") + ("" if t == D else "_l")
            out = cast[0]
            for a in cast[1:]:
                out = f"{name}({out}, {a})"
            return out
        if obj is abs:
            return f"fabs({args[0]})" if types[0] == D else f"labs({args[0]})"
        if obj is int or obj is np.intp:
            return f"((long)({args[0]}))"
        if obj is float:
            return f"((double)({args[0]}))"
        if obj is np.isfinite or obj is math.isfinite:
            return f"(isfinite({args[0]}) != 0)"
        if obj is np.isnan or obj is math.isnan:
            return f"(isnan({args[0]}) != 0)"
        if obj is np.minimum:
            return f"ax_np_minimum({args[0]}, {args[1]})"
        if obj is np.maximum:
            return f"ax_np_maximum({args[0]}, {args[1]})"
        if obj is np.round:  # numba's np.round of a float is llvm.rint: to nearest, ties to even
            return f"rint({args[0]})"
        return f"{_MATH[obj.__name__]}({', '.join(args)})"


def _defines(helper: str) -> str:
    """The name a helper of :data:`PRELUDE` defines."""
    line = next(ln for ln in helper.splitlines() if ln.startswith("static"))
    return line.split("(")[0].split()[-1] + "("


def _bare(c: str) -> str:
    """``c`` without one pair of parentheses around all of it."""
    if not (c.startswith("(") and c.endswith(")")):
        return c
    depth = 0
    for i, ch in enumerate(c):
        depth += ch == "("
        depth -= ch == ")"
        if depth == 0 and i < len(c) - 1:
            return c
    return c[1:-1]


def _c_float(v: float) -> str:
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    r = repr(v)
    return r if any(c in r for c in ".en") else r + ".0"


#: The helpers the translated code calls (numba's and numpy's semantics, Python's slices).
PRELUDE = """\
typedef struct { double *p; long n; } ax_arr;   /* a float64 array: data and length */

typedef struct { double *p; long n0, n1; } ax_arr2;   /* a C-contiguous 2-D float64 array: data and shape */

/* a[i] of a 2-D array: its row i. */
static ax_arr ax_row(ax_arr2 a, long i)
{
    ax_arr r;
    r.p = a.p + i * a.n1;
    r.n = a.n1;
    return r;
}

/* Python's max(a, b) as numba compiles it: a unless b is strictly greater. */
static double ax_max(double a, double b) { return b > a ? b : a; }

/* Python's min(a, b): a unless b is strictly smaller. */
static double ax_min(double a, double b) { return b < a ? b : a; }

static long ax_max_l(long a, long b) { return b > a ? b : a; }

static long ax_min_l(long a, long b) { return b < a ? b : a; }

/* numpy's maximum of two floats: a NaN wins. */
static double ax_np_maximum(double a, double b)
{
    return (isnan(a) || isnan(b)) ? (isnan(a) ? a : b) : (a >= b ? a : b);
}

/* numpy's minimum of two floats: a NaN wins. */
static double ax_np_minimum(double a, double b)
{
    return (isnan(a) || isnan(b)) ? (isnan(a) ? a : b) : (a <= b ? a : b);
}

/* Python's a // b for integers. */
static long ax_floordiv(long a, long b) { long q = a / b; return (q * b != a && ((a < 0) != (b < 0))) ? q - 1 : q; }

/* Python's a % b for integers (the sign of b). */
static long ax_mod(long a, long b) { long r = a % b; return (r != 0 && ((r < 0) != (b < 0))) ? r + b : r; }

/* a[lo:hi] with Python's clamping (lo, hi >= 0). */
static ax_arr ax_slice(ax_arr a, long lo, long hi)
{
    ax_arr s;
    if (hi > a.n)
        hi = a.n;
    if (lo > hi)
        lo = hi;
    s.p = a.p + lo;
    s.n = hi - lo;
    return s;
}

/* a.copy() into buf (at most max entries). */
static ax_arr ax_copy(ax_arr a, double *buf, long max)
{
    ax_arr c;
    long i;
    c.n = a.n < max ? a.n : max;
    for (i = 0; i < c.n; i++)
        buf[i] = a.p[i];
    c.p = buf;
    return c;
}"""
