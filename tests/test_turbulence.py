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


def test_lateral_gusts_have_their_own_std():
    """The lateral component's std is its own (the open jet's lateral floor), the others keep
    sigma; and the plant's configuration combines the floor with the turbulence intensity."""
    from delfly_gym.plant.simulator import PlantConfig

    sigma, sigma_v, length, speed, dt = 0.02, 0.05, 0.3, 1.2, 1 / 120
    disc = discretise_dryden(sigma, length, speed, dt, sigma_lateral_mps=sigma_v)
    rng = np.random.default_rng(3)
    x = stationary_turbulence_state(disc, sigma, rng)
    noise = rng.standard_normal((200_000, 5))
    g = np.array([turbulence_step(x, disc.coefficients, n, 1.0) for n in noise])
    assert g[:, 1].std() == pytest.approx(sigma_v, rel=0.05)
    assert g[:, 0].std() == pytest.approx(sigma, rel=0.05) and g[:, 2].std() == pytest.approx(sigma, rel=0.05)
    c = PlantConfig(wind_speed_mps=0.8, turbulence_intensity=0.02, lateral_gust_floor_mps=0.012)
    assert c.lateral_gust_std_mps == pytest.approx(math.hypot(0.02 * 0.8, 0.012))
