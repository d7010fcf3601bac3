"""Per-vehicle random streams for compiled code.

Each vehicle of a batch carries its own generator state, so that the plant kernel draws the
random numbers of every vehicle where it needs them, in one compiled call for the whole batch,
and vehicle ``b`` of a batch draws exactly what a lone vehicle seeded alike draws. The state is
seeded from the episode's ``np_random`` at every reset (:func:`stream_seed`, :func:`seed_row`), so that one
generator still feeds every random part of an episode.

* Uniform 64-bit words: xoshiro256** (Blackman & Vigna, "Scrambled linear pseudorandom number
  generators", ACM TOMS 2021), four 64-bit words of state.
* Uniform doubles in [0, 1): the top 53 bits of a word.
* Standard normals: the ziggurat method (Marsaglia & Tsang, "The ziggurat method for generating
  random variables", J. Stat. Softw. 2000) with 256 layers, the layer index and the sign from
  bits of the word that the abscissa does not use (Doornik 2005), and Marsaglia's exact tail.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, uint64

N_STREAM_STATE = 4
ZIGGURAT_LAYERS = 256
ZIGGURAT_R = 3.6541528853610088
"""Start of the tail of the 256-layer normal ziggurat."""
ZIGGURAT_AREA = 4.92867323399e-3
"""Area of each layer (and of the base layer with the tail)."""
_TWO52 = 2.0**52
_MASK52 = np.uint64((1 << 52) - 1)


def ziggurat_tables(r: float = ZIGGURAT_R, area: float = ZIGGURAT_AREA) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The normal ziggurat's tables for 52-bit abscissae: ``k`` (uint64, the fast-acceptance
    bounds), ``w`` (abscissa scale per unit of the 52-bit integer) and ``f`` (the density
    ``exp(-x^2 / 2)`` at each layer's edge)."""
    n = ZIGGURAT_LAYERS
    k = np.zeros(n, dtype=np.uint64)
    w = np.zeros(n)
    f = np.zeros(n)
    dn = tn = r
    q = area / math.exp(-0.5 * dn * dn)
    k[0] = np.uint64(int(dn / q * _TWO52))
    k[1] = np.uint64(0)
    w[0] = q / _TWO52
    w[n - 1] = dn / _TWO52
    f[0] = 1.0
    f[n - 1] = math.exp(-0.5 * dn * dn)
    for i in range(n - 2, 0, -1):
        dn = math.sqrt(-2.0 * math.log(area / dn + math.exp(-0.5 * dn * dn)))
        k[i + 1] = np.uint64(int(dn / tn * _TWO52))
        tn = dn
        f[i] = math.exp(-0.5 * dn * dn)
        w[i] = dn / _TWO52
    return k, w, f


_K, _W, _F = ziggurat_tables()


@njit(cache=True, error_model="numpy", inline="always")
def _rotl(x: uint64, k: int) -> uint64:
    return (x << uint64(k)) | (x >> uint64(64 - k))


@njit(cache=True, error_model="numpy", inline="always")
def _advance(s0: uint64, s1: uint64, s2: uint64, s3: uint64) -> tuple[uint64, uint64, uint64, uint64, uint64]:
    """One xoshiro256** step: the output word and the next state."""
    result = _rotl(s1 * uint64(5), 7) * uint64(9)
    t = s1 << uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    return result, s0, s1, s2, s3


@njit(cache=True, error_model="numpy", inline="always")
def _unit(word: uint64) -> float:
    """The top 53 bits of a word as a double in [0, 1)."""
    return float(np.int64(word >> uint64(11))) * (1.0 / 9007199254740992.0)


@njit(cache=True, error_model="numpy")
def next_word(state: np.ndarray, b: int) -> uint64:
    """The next 64-bit word of row ``b``'s xoshiro256** stream (``state`` (B, 4) uint64)."""
    result, s0, s1, s2, s3 = _advance(state[b, 0], state[b, 1], state[b, 2], state[b, 3])
    state[b, 0], state[b, 1], state[b, 2], state[b, 3] = s0, s1, s2, s3
    return result


@njit(cache=True, error_model="numpy")
def next_uniform(state: np.ndarray, b: int) -> float:
    """A uniform double in [0, 1) from row ``b``'s stream."""
    return _unit(next_word(state, b))


@njit(cache=True, error_model="numpy", inline="always")
def _ziggurat_fast(word: uint64) -> tuple[bool, float, int, float]:
    """The ziggurat's first try with one word: (accepted, x, layer, |x|)."""
    i = int(word & uint64(0xFF))
    word >>= uint64(8)
    negative = (word & uint64(1)) != 0
    rabs = (word >> uint64(1)) & _MASK52
    x = float(np.int64(rabs)) * _W[i]
    return rabs < _K[i], -x if negative else x, i, x


@njit(cache=True, error_model="numpy")
def _ziggurat_slow(state: np.ndarray, b: int, i: int, x: float) -> tuple[bool, float]:
    """The ziggurat's rare second stage for a draw ``x`` in layer ``i`` (uniforms from row
    ``b``'s stream): (accepted, x); a rejected draw starts over."""
    if i == 0:  # the tail beyond r (Marsaglia 1964), always accepted in the end
        while True:
            xx = -math.log1p(-next_uniform(state, b)) / ZIGGURAT_R
            yy = -math.log1p(-next_uniform(state, b))
            if yy + yy > xx * xx:
                return True, math.copysign(ZIGGURAT_R + xx, x)
    return (_F[i - 1] - _F[i]) * next_uniform(state, b) + _F[i] < math.exp(-0.5 * x * x), x


@njit(cache=True, error_model="numpy")
def _finish_normal(state: np.ndarray, b: int, i: int, x: float) -> float:
    """The rest of a normal whose first try (layer ``i``, draw ``x``) the fast test rejected:
    the second stage and, while it rejects, fresh tries, all from row ``b``'s stream (kept out
    of line: about one draw in a hundred comes here)."""
    while True:
        accepted, x = _ziggurat_slow(state, b, i, x)
        if accepted:
            return x
        accepted, x, i, _ = _ziggurat_fast(next_word(state, b))
        if accepted:
            return x


@njit(cache=True, error_model="numpy", inline="always")
def _normal(
    state: np.ndarray, b: int, s0: uint64, s1: uint64, s2: uint64, s3: uint64
) -> tuple[float, uint64, uint64, uint64, uint64]:
    """A standard normal from row ``b``'s stream whose state ``(s0, s1, s2, s3)`` is held in
    registers (``state`` is brought up to date only for the rare second stage); returns the
    normal and the next state. The fast test is inline and the rest out of line."""
    word, s0, s1, s2, s3 = _advance(s0, s1, s2, s3)
    accepted, x, i, _ = _ziggurat_fast(word)
    if not accepted:
        state[b, 0], state[b, 1], state[b, 2], state[b, 3] = s0, s1, s2, s3
        x = _finish_normal(state, b, i, x)
        s0, s1, s2, s3 = state[b, 0], state[b, 1], state[b, 2], state[b, 3]
    return x, s0, s1, s2, s3


@njit(cache=True, error_model="numpy")
def next_normal(state: np.ndarray, b: int) -> float:
    """A standard normal from row ``b``'s stream (256-layer ziggurat)."""
    x, s0, s1, s2, s3 = _normal(state, b, state[b, 0], state[b, 1], state[b, 2], state[b, 3])
    state[b, 0], state[b, 1], state[b, 2], state[b, 3] = s0, s1, s2, s3
    return x


@njit(cache=True, error_model="numpy")
def fill_row(state: np.ndarray, b: int, normals: np.ndarray) -> None:
    """Row ``b`` of ``normals`` (B, n) with standard normals from row ``b``'s stream: the
    numbers :func:`next_normal` gives one after the other, with the state held in registers."""
    s0, s1, s2, s3 = state[b, 0], state[b, 1], state[b, 2], state[b, 3]
    for j in range(normals.shape[1]):  # _normal written out: numba's inlining of it ran 6x slower (15 ns a normal)
        word, s0, s1, s2, s3 = _advance(s0, s1, s2, s3)
        accepted, x, i, _ = _ziggurat_fast(word)
        if not accepted:
            state[b, 0], state[b, 1], state[b, 2], state[b, 3] = s0, s1, s2, s3
            x = _finish_normal(state, b, i, x)
            s0, s1, s2, s3 = state[b, 0], state[b, 1], state[b, 2], state[b, 3]
        normals[b, j] = x
    state[b, 0], state[b, 1], state[b, 2], state[b, 3] = s0, s1, s2, s3


def stream_seed(rng: np.random.Generator) -> np.ndarray:
    """Four words from ``rng`` to seed a stream with (:func:`seed_row` keeps the all-zero
    state, which xoshiro cannot leave, out)."""
    return rng.bit_generator.random_raw(N_STREAM_STATE)


@njit(cache=True, error_model="numpy")
def seed_row(state: np.ndarray, b: int, words: np.ndarray) -> None:
    """Row ``b``'s stream seeded with ``words`` (4; all zero, probability 2^-256, becomes 1)."""
    any_set = False
    for i in range(N_STREAM_STATE):
        state[b, i] = words[i]
        any_set = any_set or words[i] != 0
    if not any_set:
        state[b, 0] = uint64(1)
