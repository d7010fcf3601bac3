import math

import numpy as np
import pytest

from delfly_gym.plant.turbulence import discretise_dryden, stationary_turbulence_state, turbulence_step


def _simulate(sigma, length, speed, dt, n, seed=0):
    disc = discretise_dryden(sigma, length, speed, dt)
    rng = np.random.default_rng(seed)
    x = stationary_turbulence_state(disc, sigma, rng)
    noise = rng.standard_normal((n, 5))
    out = np.empty((n, 3))
    for k in range(n):
        out[k] = turbulence_step(x, disc.coefficients, noise[k], 1.0)
    return out


@pytest.mark.parametrize("dt", [1 / 480, 1 / 30])
def test_output_variance_is_sigma_squared_at_any_time_step(dt):
    sigma, length, speed = 0.03, 0.3, 1.2
    g = _simulate(sigma, length, speed, dt, 200_000)
    for axis in range(3):
        assert g[:, axis].std() == pytest.approx(sigma, rel=0.05)
        assert abs(g[:, axis].mean()) < 0.1 * sigma


def test_longitudinal_correlation_time_is_length_over_speed():
    sigma, length, speed, dt = 0.03, 0.3, 1.2, 1 / 480
    g = _simulate(sigma, length, speed, dt, 400_000, seed=1)[:, 0]
    lag = int(round(length / speed / dt))
    rho = np.corrcoef(g[:-lag], g[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.04)


def test_lateral_autocorrelation_matches_dryden():
    # Dryden transverse autocorrelation: R(tau)/sigma^2 = (1 - tau/(2T)) exp(-tau/T), T = L/V
    sigma, length, speed, dt = 0.03, 0.3, 1.2, 1 / 480
    g = _simulate(sigma, length, speed, dt, 400_000, seed=2)[:, 1]
    t_scale = length / speed
    for lag_s in (0.5 * t_scale, t_scale, 2 * t_scale):
        lag = int(round(lag_s / dt))
        rho = np.corrcoef(g[:-lag], g[lag:])[0, 1]
        expected = (1 - lag * dt / (2 * t_scale)) * math.exp(-lag * dt / t_scale)
        assert rho == pytest.approx(expected, abs=0.05)


def test_zero_intensity_gives_still_air():
    g = _simulate(0.0, 0.3, 1.2, 1 / 480, 1000)
    assert np.all(g == 0.0)
