"""The disk cache never serves stale or another variant's compiled code ([D29]).

Two bug classes of the locator this design replaced, each a wrong number without an error: a loop
served after a function it calls had changed (numba #1833: numba keys a function on its own file
only), and a cold run that executed another kernel's step (two variants' code under one symbol).
A :func:`arfic.core.cache.variant` is a generated module named by the digest of everything it reaches,
so an edit gives another module, and each variant's symbols are its own module's.  Each step runs
in a fresh process, as a user would, with the cache in a folder of the test's own.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import pytest

from arfic.core.cache import njit

# A kernel module and the helper module it calls, as a user's extension would be laid out: the loop
# template binds the kernel; the kernel calls the helper's function (a call LLVM links, not inlined).
HELPER = textwrap.dedent("""
    from arfic.core.cache import njit

    @njit(cache=True)
    def gain(x):
        return {value} * x
""")
KERNEL = textwrap.dedent("""
    from arfic.core.cache import njit
    from helper import gain

    @njit(cache=True)
    def kernel(x):
        return gain(x) + 1.0
""")
LOOP = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, sys.argv[1])
    from arfic.core.cache import generated_file, njit, variant
    import kernel

    @njit(cache=True)
    def loop(x, n):
        s = 0.0
        for i in range(n):
            s += STEP(x)
        return s

    STEP = None
    v = variant(loop, "the test's kernel", {"STEP": kernel.kernel})
    print(json.dumps({"value": v(1.0, 2), "hits": sum(v.stats.cache_hits.values()), "file": str(generated_file(v))}))
""")


def _edit(path: Path, text: str) -> None:
    """``path`` rewritten as an editor would, its mtime moved on: Python's own .pyc is keyed on the
    source's whole-second mtime and size, which an edit of the same length within the second keeps."""
    old = path.stat().st_mtime_ns
    path.write_text(text)
    os.utime(path, ns=(old + 2_000_000_000, old + 2_000_000_000))


def _run(src: Path, cache: Path, script: str, *args: str) -> dict:
    """``src/script src *args`` in a fresh process with arfic's cache in ``cache``: its last JSON line."""
    env = {**os.environ, "XDG_CACHE_HOME": str(cache)}
    env.pop("NUMBA_CACHE_DIR", None)
    p = subprocess.run(
        [sys.executable, str(src / script), str(src), *args], capture_output=True, text=True, env=env, timeout=300
    )
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_an_edit_of_a_function_the_loop_calls_rebuilds_the_loop(tmp_path):
    src, cache = tmp_path / "src", tmp_path / "cache"
    src.mkdir()
    (src / "loop.py").write_text(LOOP)
    (src / "kernel.py").write_text(KERNEL)
    (src / "helper.py").write_text(HELPER.format(value="2.0"))
    first = _run(src, cache, "loop.py")
    assert first["value"] == 6.0 and first["hits"] == 0  # 2 × (2·1 + 1)
    again = _run(src, cache, "loop.py")
    assert again == {**first, "hits": 1}  # served from the disk cache, from the same generated file
    _edit(src / "helper.py", HELPER.format(value="3.0"))  # loop.py and kernel.py unchanged
    edited = _run(src, cache, "loop.py")
    assert edited["value"] == 8.0, "the loop compiled against the old helper was served"
    assert edited["hits"] == 0 and edited["file"] != first["file"]
    _edit(src / "helper.py", HELPER.format(value="2.0"))
    back = _run(src, cache, "loop.py")
    assert back == {**first, "hits": 1}  # the first version's module and code, still valid
    # the library functions themselves are never in numba's per-file cache (they could be linked stale)
    assert not list(src.rglob("*.nbi"))
    text = Path(first["file"]).read_text()
    assert "from kernel import kernel as STEP" in text and "s += STEP(x)" in text  # the loop that ran, readable


LONG_LIVED = textwrap.dedent("""
    import json, os, pathlib, sys
    sys.path.insert(0, sys.argv[1])
    from arfic.core.cache import njit, variant
    import helper

    @njit(cache=True)
    def scaled(x):
        return GAIN(x)

    GAIN = None
    if sys.argv[2] == "edit":  # the source changes on disk while this process runs
        p = pathlib.Path(sys.argv[1], "helper.py")
        t = p.stat().st_mtime_ns + 2_000_000_000  # moved on, as an editor's write (.pyc: mtime and size)
        p.write_text(sys.argv[3])
        os.utime(p, ns=(t, t))
    loop = variant(scaled, "v", {"GAIN": helper.gain})  # made after the edit, from the imported code
    print(json.dumps({"value": loop(1.0), "hits": sum(loop.stats.cache_hits.values())}))
""")


def test_a_process_that_outlives_an_edit_never_keys_its_old_code_on_the_new_source(tmp_path):
    src, cache = tmp_path / "src", tmp_path / "cache"
    src.mkdir()
    (src / "main.py").write_text(LONG_LIVED)
    (src / "helper.py").write_text(HELPER.format(value="2.0"))
    during = _run(src, cache, "main.py", "edit", HELPER.format(value="3.0"))
    assert during["value"] == 2.0  # it runs the code it imported
    after = _run(src, cache, "main.py", "keep")  # a fresh process imports 3.0
    assert after["value"] == 3.0, "the old code was served under the edited source's digest"


VARIANTS = textwrap.dedent("""
    import json, math, sys
    sys.path.insert(0, sys.argv[1])
    from arfic.core.cache import njit, variant
    from kernels import k_a, k_b

    @njit(cache=True)
    def step(x):  # big enough that LLVM keeps it a call in the loop, which links it by symbol
        y = x
    {body}
        return KERNEL(x) + y

    @njit(cache=True)
    def loop(x):
        return STEP(x)

    KERNEL = STEP = None
    out = {{}}
    for tag in sys.argv[2:]:  # each process compiles or loads only the variants it is given
        kernel = {{"a": k_a, "b": k_b}}[tag]
        v = variant(loop, tag, {{"STEP": variant(step, tag, {{"KERNEL": kernel}})}})
        out[tag] = v(0.5)
    print(json.dumps(out))
""").format(body="\n".join(f"    y = math.sin(y) * 1.{i:02d} + 0.{i:02d}" for i in range(60)))
KERNELS = textwrap.dedent("""
    from arfic.core.cache import njit

    @njit(cache=True)
    def k_a(x):
        return x + 1.0

    @njit(cache=True)
    def k_b(x):
        return x + 2.0
""")


@pytest.fixture
def two_kernels(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    (src / "main.py").write_text(VARIANTS)
    (src / "kernels.py").write_text(KERNELS)
    return src, tmp_path / "cache"


def test_two_kernels_compiled_cold_in_one_process_give_their_own_results(two_kernels):
    src, cache = two_kernels
    both = _run(src, cache, "main.py", "a", "b")  # an empty cache: both compiled here
    assert both["b"] - both["a"] == pytest.approx(1.0, abs=1e-12)  # k_b(x) - k_a(x): the rest is common
    assert _run(src, cache, "main.py", "b", "a") == both  # both loaded from the cache, in the other order


def test_variants_compiled_in_different_processes_keep_their_own_code(two_kernels):
    # each of the first two processes compiles one variant as its first compile, so numba numbers both
    # alike; a process loading both from the cache must link each to its own step
    src, cache = two_kernels
    alone = {**_run(src, cache, "main.py", "a"), **_run(src, cache, "main.py", "b")}
    assert alone["b"] - alone["a"] == pytest.approx(1.0, abs=1e-12)
    assert _run(src, cache, "main.py", "a", "b") == alone, "a variant loaded from the cache ran another variant's code"


def _module(name: str, text: str) -> types.ModuleType:
    mod = types.ModuleType(name)
    exec(compile(textwrap.dedent(text), f"<{name}>", "exec"), mod.__dict__)
    return mod


def test_the_digest_follows_calls_and_constants_and_nothing_else():
    from arfic.core.cache import reach_digest

    def digest(helper_body: str, scale: str = "2.0") -> str:
        helper = _module("helper_t", f"from arfic.core.cache import njit\n@njit\ndef g(x):\n    {helper_body}\n")
        main = _module(
            "main_t",
            f"from arfic.core.cache import njit\nSCALE = {scale}\n@njit\ndef f(x):\n    return SCALE * g(x)\n"
            "def unrelated():\n    return 1\n",
        )
        main.g = helper.g
        return reach_digest(main.f)

    base = digest("return x + 1.0")
    assert digest("return x + 1.0") == base  # the same code in a fresh module: the same digest
    assert digest("return x + 2.0") != base  # a callee's constant
    assert digest("return x - 1.0") != base  # a callee's operation
    assert digest("return x + 1.0", scale="3.0") != base  # a global the function reads


def test_a_namedtuple_class_a_kernel_builds_counts_by_its_fields():
    from arfic.core.cache import reach_digest

    def digest(fields: str) -> str:
        main = _module(
            "nt_t",
            f"import collections\nfrom arfic.core.cache import njit\nNT = collections.namedtuple('NT', '{fields}')\n"
            "@njit\ndef f(x):\n    return NT(x, x)\n",
        )
        return reach_digest(main.f)

    assert digest("a b") == digest("a b") != digest("a c")


def test_a_generated_file_is_written_once_and_a_damaged_one_replaced(tmp_path):
    from arfic.core.cache import _write_once

    path = tmp_path / "loops" / "m.py"
    _write_once(path, "x = 1\n")
    os.utime(path, ns=(1_000_000_000, 1_000_000_000))
    _write_once(path, "x = 1\n")  # numba's key is the file's mtime and size: left as it is
    assert path.stat().st_mtime_ns == 1_000_000_000
    path.write_text("x = ")  # damaged (not by arfic: it writes a whole temporary file, then links it)
    _write_once(path, "x = 1\n")
    assert path.read_text() == "x = 1\n"
    assert [p.name for p in path.parent.iterdir()] == ["m.py"]  # no temporary file left


def test_a_kernel_without_an_importable_name_is_bound_by_its_digest(tmp_path, monkeypatch):
    from arfic.core.cache import generated_file, variant

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)

    def make(k):
        @njit
        def local(x):  # a qualname with <locals>: no module attribute names it
            return k * x

        return local

    loops = [variant(_twice_template, f"k={k}", {"INNER": make(k)}) for k in (2.0, 3.0)]
    assert [loop(1.0) for loop in loops] == [4.0, 6.0]
    texts = [generated_file(loop).read_text() for loop in loops]
    assert all("INNER = arfic.core.cache.bound(" in t for t in texts) and texts[0] != texts[1]


INNER = None


@njit
def _twice_template(x):  # a template of this module: INNER is bound in each variant
    return 2.0 * INNER(x)
