import numpy as np
import pytest

from delfly_gym.metrics import causal_piv_ready, longest_run, mean_wait, piv_ready_forward, score_flight

DT = 0.1  # 2 s window = 20 samples


def test_constant_small_error_is_always_ready():
    e = np.full((100, 3), 0.010)
    ready = piv_ready_forward(e, DT)
    assert ready.shape == (81,)
    assert ready.all()


def test_error_above_threshold_in_one_axis_is_never_ready():
    e = np.zeros((100, 3))
    e[:, 1] = 0.030
    assert not piv_ready_forward(e, DT).any()


def test_known_ready_stretch():
    # 0 error for 5 s, then 0.1 m for 5 s: windows starting at or before 3 s contain no big error
    # ... but a window may include a few big samples while its rms stays below 25 mm:
    # k big samples of 0.1 m in 20 give rms 0.1 sqrt(k/20) < 0.025  <=>  k <= 1.
    e = np.zeros((100, 3))
    e[50:] = 0.1
    ready = piv_ready_forward(e, DT)
    expected = np.zeros(81, dtype=bool)
    expected[: 50 - 20 + 2] = True  # windows starting at 0..31 contain at most one big sample
    np.testing.assert_array_equal(ready, expected)
    s = score_flight(e, np.full(100, 70.0), DT)
    assert s.piv_ready_share == pytest.approx(32 / 81)
    assert s.longest_ready_s == pytest.approx(3.2)
    assert s.rms_mm[0] == pytest.approx(100 * np.sqrt(0.5))
    assert s.throttle_std_pct == 0.0


def test_mean_wait_and_longest_run():
    flags = np.array([0, 0, 1, 1, 0, 1, 0], dtype=bool)
    assert longest_run(flags) == 2
    # waits: 2, 1, 0, 0, 1, 0 (the last instant has no later ready instant)
    assert mean_wait(flags) == pytest.approx(4 / 6)
    assert mean_wait(np.zeros(5, dtype=bool)) == float("inf")


def test_causal_form():
    assert causal_piv_ready(np.full((60, 3), 0.02))
    assert not causal_piv_ready(np.full((60, 3), 0.03))


def test_short_trajectory_has_no_full_window():
    assert piv_ready_forward(np.zeros((5, 3)), DT).size == 0
    with pytest.raises(ValueError):
        piv_ready_forward(np.zeros((5, 2)), DT)


def test_the_env_reward_uses_the_same_causal_criterion():
    from delfly_gym.envs.kernels import rms_below

    rng = np.random.default_rng(0)
    for scale in (0.01, 0.02, 0.025, 0.03):
        e = scale * rng.standard_normal((60, 3))
        assert rms_below(e, 0.025) == causal_piv_ready(e)
