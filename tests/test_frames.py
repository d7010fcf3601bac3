import math

import numpy as np
import pytest

from delfly_gym.plant.rotations import (
    euler_of_mujoco_matrix,
    euler_rates_to_body,
    euler_to_matrix,
    euler_to_quat,
    matrix_to_euler,
    quat_error,
    quat_to_matrix,
    tunnel_to_mujoco,
)
from delfly_gym.plant.simulator import PlantConfig, TunnelSimulator


def test_tunnel_to_mujoco_is_a_half_turn_about_x():
    # upstream stays upstream; down in the tunnel is -z (down) in MuJoCo's z-up world
    np.testing.assert_array_equal(tunnel_to_mujoco(np.array([1.0, 2.0, 3.0])), [1.0, -2.0, -3.0])
    np.testing.assert_array_equal(tunnel_to_mujoco(tunnel_to_mujoco(np.array([0.3, -0.2, 0.1]))), [0.3, -0.2, 0.1])
    d = np.diag([1.0, -1.0, -1.0])
    assert np.linalg.det(d) == pytest.approx(1.0)  # a proper rotation


def test_pitch_up_points_the_nose_up_and_upstream():
    r = euler_to_matrix(0.0, math.radians(60.0), 0.0)
    nose_w = r[:, 0]
    # z_w is down, so a nose-up body has a negative z_w component
    np.testing.assert_allclose(nose_w, [math.cos(math.radians(60)), 0.0, -math.sin(math.radians(60))], atol=1e-12)


@pytest.mark.parametrize("angles", [(0.1, 0.5, -0.3), (-0.4, 1.2, 2.5), (0.0, -0.3, 0.0)])
def test_euler_matrix_quaternion_round_trips(angles):
    r = euler_to_matrix(*angles)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(matrix_to_euler(r), angles, atol=1e-12)
    q = euler_to_quat(*angles)
    np.testing.assert_allclose(quat_to_matrix(*q), r, atol=1e-12)


def test_quaternion_error_is_half_angle_about_the_body_axis():
    est = euler_to_quat(0.0, 0.5, 0.0)
    ref = euler_to_quat(0.0, 0.6, 0.0)
    ex, ey, ez = quat_error(est, ref)
    assert ex == pytest.approx(0.0, abs=1e-12)
    assert ey == pytest.approx(math.sin(0.05), rel=1e-9)
    assert ez == pytest.approx(0.0, abs=1e-12)


def test_euler_rates_to_body_matches_finite_difference():
    roll, pitch, yaw = 0.2, 0.7, -0.4
    rates = (0.3, -0.5, 0.8)
    h = 1e-6
    r0 = euler_to_matrix(roll, pitch, yaw)
    r1 = euler_to_matrix(roll + h * rates[0], pitch + h * rates[1], yaw + h * rates[2])
    omega_hat = r0.T @ (r1 - r0) / h  # skew matrix of the body rates
    body = (omega_hat[2, 1], omega_hat[0, 2], omega_hat[1, 0])
    np.testing.assert_allclose(euler_rates_to_body(roll, pitch, *rates), body, atol=1e-5)


def test_simulator_reset_sets_the_requested_attitude_in_mujoco():
    sim = TunnelSimulator(PlantConfig(wind_speed_mps=1.2))
    init = sim.reset_vehicle(0, np.random.default_rng(3))
    np.testing.assert_allclose(sim.attitude_rad()[0], init.attitude_rad, atol=1e-12)
    np.testing.assert_allclose(sim.position_m()[0], init.position_m, atol=1e-15)
    # and the MuJoCo orientation is the tunnel one turned half about x
    q = sim.data.qpos[3:7]
    rm = quat_to_matrix(*q)
    np.testing.assert_allclose(np.diag([1.0, -1.0, -1.0]) @ rm, euler_to_matrix(*init.attitude_rad), atol=1e-12)
    np.testing.assert_allclose(euler_of_mujoco_matrix(rm), init.attitude_rad, atol=1e-12)


def test_half_angles_from_the_rotation_matrix_equal_those_of_the_euler_angles():
    """The AHRS's inverse-trigonometry-free half angles are the cosines and sines of half the
    3-2-1 angles, over random attitudes (large roll and yaw included)."""
    from delfly_gym.plant.rotations import half_angles_of_mujoco_matrix

    rng = np.random.default_rng(4)
    for _ in range(2000):
        q = rng.standard_normal(4)
        q /= np.linalg.norm(q)
        rm = quat_to_matrix(*q)
        roll, pitch, yaw = euler_of_mujoco_matrix(rm)
        expected = [f(0.5 * a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin)]
        np.testing.assert_allclose(half_angles_of_mujoco_matrix(rm), expected, atol=1e-14)


def test_the_reference_half_angles_advanced_by_series_stay_exact():
    """The attitude loop advances the references' half-angle cosine and sine by a series
    rotation (re-synchronised each control period in the kernel); over a second of 480 Hz
    ticks without re-synchronising they stay within rounding of the trigonometry of the angle."""
    from delfly_gym.plant.attitude import _half_angle_after

    rng = np.random.default_rng(5)
    angle = 0.3
    c, s = math.cos(0.5 * angle), math.sin(0.5 * angle)
    for _ in range(480):
        step = rng.uniform(-0.014, 0.014)  # up to the reference's 400 deg/s rate limit
        angle += step
        c, s = _half_angle_after(c, s, 0.5 * step, angle, False)
    assert c == pytest.approx(math.cos(0.5 * angle), abs=1e-13)
    assert s == pytest.approx(math.sin(0.5 * angle), abs=1e-13)
