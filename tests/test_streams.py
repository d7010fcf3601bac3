"""The per-vehicle random streams: the generator against its definition, the normal sampler
against the normal distribution."""

import numpy as np
import pytest
from numba import njit
from scipy import stats

from delfly_gym.plant.streams import (
    ZIGGURAT_AREA,
    ZIGGURAT_R,
    fill_row,
    next_normal,
    next_uniform,
    next_word,
    seed_row,
    ziggurat_tables,
)


@njit(cache=True)
def _normals(state, n):
    out = np.empty(n)
    for i in range(n):
        out[i] = next_normal(state, 0)
    return out


@njit(cache=True)
def _uniforms(state, n):
    out = np.empty(n)
    for i in range(n):
        out[i] = next_uniform(state, 0)
    return out


def _state(seed):
    return np.random.default_rng(seed).bit_generator.random_raw(4).reshape(1, 4)


def test_xoshiro256starstar_known_answers():
    """From state (1, 2, 3, 4) the algorithm's definition gives 11520, 0, 1509978240 (worked by
    hand: out = rotl(5 s1, 7) * 9, then the state update)."""
    state = np.array([[1, 2, 3, 4]], dtype=np.uint64)
    assert [int(next_word(state, 0)) for _ in range(3)] == [11520, 0, 1509978240]


def test_an_all_zero_seed_is_kept_out():
    state = np.zeros((1, 4), dtype=np.uint64)
    seed_row(state, 0, np.zeros(4, dtype=np.uint64))
    assert state.any()
    assert len({int(next_word(state, 0)) for _ in range(10)}) > 1


def test_ziggurat_layers_have_equal_areas():
    """Every layer of the table (rectangle x_i * (f_{i+1} - f_i)) has the common area, the base
    strip included through its virtual width."""
    k, w, f = ziggurat_tables()
    x = w * 2.0**52  # layer edges: x[i] for i >= 1, the base's virtual width at 0
    areas = x[1:-1] * (f[:-2] - f[1:-1])  # layer i spans f[i] .. f[i - 1] at width x[i]
    np.testing.assert_allclose(areas[1:], ZIGGURAT_AREA, rtol=1e-6)
    assert x[-1] == pytest.approx(ZIGGURAT_R)
    assert np.all(np.diff(x[1:]) > 0) and k[1] == 0


def test_normals_are_standard_normal():
    z = _normals(_state(1), 1_000_000)
    assert abs(z.mean()) < 0.005 and abs(z.std() - 1.0) < 0.005
    assert stats.kstest(z, "norm").pvalue > 1e-3
    assert abs(stats.skew(z)) < 0.02 and abs(stats.kurtosis(z)) < 0.03
    # the tail beyond the ziggurat's base (drawn by Marsaglia's method) at its share
    tail = np.mean(np.abs(z) > ZIGGURAT_R)
    assert tail == pytest.approx(2 * stats.norm.sf(ZIGGURAT_R), rel=0.25)
    assert np.mean(np.abs(z) > 3.0) == pytest.approx(2 * stats.norm.sf(3.0), rel=0.08)


def test_uniforms_are_uniform_on_the_half_open_unit_interval():
    u = _uniforms(_state(2), 200_000)
    assert u.min() >= 0.0 and u.max() < 1.0
    assert stats.kstest(u, "uniform").pvalue > 1e-3


def test_filling_a_row_continues_the_same_stream():
    a, b = _state(3), _state(3)
    rows = np.zeros((2, 500))
    fill_row(a, 0, rows)
    np.testing.assert_array_equal(rows[0], _normals(b, 500))
    np.testing.assert_array_equal(a, b)
    assert not rows[1].any()
