"""Every point's seed and uniform draws at once, the same bits as numpy's per-point objects ([D30]).

A sweep's point ``i`` takes its scenario seed from ``SeedSequence(root, spawn_key=(i,))`` and the
uniform draw of its ``k``-th ``--sample`` key from ``Generator(PCG64(SeedSequence(root, spawn_key=(i,
k)))).random()`` (:mod:`arfic.sweep.spec`).  Built one by one these cost about 28 µs a point; the
kernels below run numpy's algorithms on plain 32/64-bit integers for all points in one compiled loop:
``SeedSequence``'s entropy mixing and ``generate_state`` (numpy/random/bit_generator.pyx) and PCG64's
seeding, one step and its XSL-RR output (numpy/random/src/pcg64), then ``(next >> 11) · 2⁻⁵³``.
Integer arithmetic only, so the same bytes on every CPU; ``tests/sweep`` compares them with numpy's
objects bit for bit.
"""

from __future__ import annotations

import numpy as np

from arfic.core.cache import entry, njit

_U = np.uint64  # every constant unsigned: numba turns uint64 mixed with int64 into float64
_M32 = _U(0xFFFFFFFF)
_INIT_A, _MULT_A = _U(0x43B0D7E5), _U(0x931E8875)
_INIT_B, _MULT_B = _U(0x8B51F9DD), _U(0x58F38DED)
_MIX_L, _MIX_R = _U(0xCA01F9DD), _U(0x4973F715)
_S16, _S32, _S58, _S63, _S11, _ONE = _U(16), _U(32), _U(58), _U(63), _U(11), _U(1)
_POOL = 4
_PCG_HI, _PCG_LO = _U(2549297995355413924), _U(4865540595714422341)  # PCG_DEFAULT_MULTIPLIER_128


def entropy_words(root: int) -> np.ndarray:
    """``root`` as SeedSequence reads it (32-bit words, least significant first; 0 is one word), padded
    with zeros to the pool size as it is when a spawn key follows."""
    words = []
    while True:
        words.append(root & 0xFFFFFFFF)
        root >>= 32
        if root == 0:
            break
    words += [0] * (_POOL - len(words))
    return np.array(words, dtype=np.uint64)


@njit(cache=True, nogil=True)
def _hashmix(value, h):
    """numpy's ``hashmix``; ``h`` a one-element array holding hash_const (updated)."""
    value = (value ^ h[0]) & _M32
    h[0] = (h[0] * _MULT_A) & _M32
    value = (value * h[0]) & _M32
    return value ^ (value >> _S16)


@njit(cache=True, nogil=True)
def _mix(x, y):
    r = (_MIX_L * x - _MIX_R * y) & _M32
    return r ^ (r >> _S16)


@njit(cache=True, nogil=True)
def _pool(run, key, n_key, pool, h):
    """SeedSequence's pool of ``run`` words followed by the ``n_key`` spawn-key words ``key``."""
    n = run.shape[0] + n_key
    h[0] = _INIT_A
    for i in range(_POOL):
        pool[i] = _hashmix(run[i] if i < run.shape[0] else (key[i - run.shape[0]] if i < n else _U(0)), h)
    for s in range(_POOL):
        for d in range(_POOL):
            if s != d:
                pool[d] = _mix(pool[d], _hashmix(pool[s], h))
    for s in range(_POOL, n):
        w = run[s] if s < run.shape[0] else key[s - run.shape[0]]
        for d in range(_POOL):
            pool[d] = _mix(pool[d], _hashmix(w, h))


@njit(cache=True, nogil=True)
def _state(pool, out):
    """SeedSequence.generate_state of ``out.shape[0]`` 32-bit words."""
    h = _INIT_B
    for i in range(out.shape[0]):
        v = (pool[i % _POOL] ^ h) & _M32
        h = (h * _MULT_B) & _M32
        v = (v * h) & _M32
        out[i] = v ^ (v >> _S16)


@njit(cache=True, nogil=True)
def _mul64(a, b):
    """``(high, low)`` 64-bit words of the 128-bit product of two 64-bit words."""
    a0, a1, b0, b1 = a & _M32, a >> _S32, b & _M32, b >> _S32
    p00, p01, p10, p11 = a0 * b0, a0 * b1, a1 * b0, a1 * b1
    mid = (p00 >> _S32) + (p01 & _M32) + (p10 & _M32)
    return p11 + (p01 >> _S32) + (p10 >> _S32) + (mid >> _S32), (mid << _S32) | (p00 & _M32)


@njit(cache=True, nogil=True)
def _step(sh, sl, ih, il):
    """PCG64's LCG step: state · multiplier + increment (mod 2¹²⁸)."""
    hi, lo = _mul64(sl, _PCG_LO)
    hi = hi + sl * _PCG_HI + sh * _PCG_LO
    lo2 = lo + il
    return hi + ih + (_ONE if lo2 < lo else _U(0)), lo2


@njit(cache=True, nogil=True)
def _first_double(w):
    """``Generator(PCG64(seed)).random()`` for the seed words ``w`` (generate_state(4, uint64) as 8 words)."""
    s_hi, s_lo = w[0] | (w[1] << _S32), w[2] | (w[3] << _S32)
    i_hi, i_lo = w[4] | (w[5] << _S32), w[6] | (w[7] << _S32)
    inc_hi, inc_lo = (i_hi << _ONE) | (i_lo >> _S63), (i_lo << _ONE) | _ONE
    sh, sl = _step(_U(0), _U(0), inc_hi, inc_lo)
    lo = sl + s_lo
    sh, sl = sh + s_hi + (_ONE if lo < sl else _U(0)), lo
    sh, sl = _step(sh, sl, inc_hi, inc_lo)
    sh, sl = _step(sh, sl, inc_hi, inc_lo)  # next64 steps first, then outputs
    v, rot = sh ^ sl, sh >> _S58
    out = (v >> rot) | (v << ((_U(64) - rot) & _S63))
    return float(out >> _S11) * (1.0 / 9007199254740992.0)


@njit(cache=True, nogil=True)
def _seeds_and_uniforms(run, points, n_keys, seeds, u):
    pool, h, key = np.empty(_POOL, np.uint64), np.empty(1, np.uint64), np.empty(2, np.uint64)
    one, eight = np.empty(1, np.uint64), np.empty(8, np.uint64)
    for j in range(points.shape[0]):
        key[0] = points[j]
        _pool(run, key, 1, pool, h)
        _state(pool, one)
        seeds[j] = one[0]
        for k in range(n_keys):
            key[1] = _U(k)
            _pool(run, key, 2, pool, h)
            _state(pool, eight)
            u[j, k] = _first_double(eight)


def seeds_and_uniforms(root: int, points: np.ndarray, n_keys: int) -> tuple[np.ndarray, np.ndarray]:
    """``(seeds, u)``: each point's scenario seed (uint32 words as int64) and its ``n_keys`` uniform
    draws, shape ``(len(points), n_keys)``; ``points`` non-negative integers below 2³²."""
    points = np.ascontiguousarray(points, dtype=np.uint64)
    if points.size and int(points.max()) > _M32:
        raise ValueError("point indices must be below 2**32")
    seeds = np.empty(points.shape[0], np.uint64)
    u = np.empty((points.shape[0], n_keys))
    # through its cached entry point: a sweep's process loads it instead of compiling it (1.8 s of CPU)
    entry(_seeds_and_uniforms)(entropy_words(int(root)), points, int(n_keys), seeds, u)
    return seeds.astype(np.int64), u
