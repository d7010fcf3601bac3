"""The paper's cascade controller: each loop against hand-computed outputs, the feed-forward
inverse against the table, the phase switch, semi-adaptation and closed-loop precision."""

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

from baselines import (
    CascadeController,
    SwitchRule,
    clamped_model,
    guidance_forward,
    guidance_lateral,
    guidance_vertical,
    paper_gains,
    speed_thrust_inverse,
)
from baselines.cascade import PAPER_MASS_G
from delfly_gym import DISTURBANCES_OFF, ENV_ID
from delfly_gym.metrics import score_flight
from delfly_gym.paper import PAPER

DT = 1.0 / 30.0


def _obs(error=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), age=0.02, wind=1.2):
    o = np.zeros(18, dtype=np.float32)
    o[0:3] = error
    o[3] = age
    o[4:7] = velocity
    o[13] = 3.9
    o[17] = wind
    return o


@pytest.fixture
def env12():
    env = gym.make(ENV_ID, wind_speed_mps=1.2)
    yield env
    env.close()


# -- loops by hand --------------------------------------------------------------------------------
def test_guidance_loops_by_hand():
    g = paper_gains(1.2)  # k_px 1, k_dx 2, k_pz 1, k_dz 2, k_py 4.8, k_dy 1.2, k_iy 0.6
    assert guidance_forward(0.1, -0.02, g) == pytest.approx(1 * 0.1 + 2 * -0.02)
    assert guidance_vertical(-0.05, 0.03, g) == pytest.approx(-0.05 + 2 * 0.03)
    # (pi/4) a_lat / (10 V_W), a_lat = 4.8 * 0.05 + 1.2 * 0.01 + 0.6 * 0.02
    a_lat = 4.8 * 0.05 + 1.2 * 0.01 + 0.6 * 0.02
    assert guidance_lateral(0.05, 0.01, 0.02, 1.2, g) == pytest.approx(math.pi / 4 * a_lat / 12.0)
    # clamped to +-45 deg
    assert guidance_lateral(50.0, 0.0, 0.0, 1.2, g) == pytest.approx(math.pi / 4)
    assert guidance_lateral(-50.0, 0.0, 0.0, 1.2, g) == pytest.approx(-math.pi / 4)


def test_lateral_time_constant_matches_the_firmware_note():
    # lateral drift V sin(dPsi) ~ (pi/40) k_py e: time constant 40 / (pi k_py) = 2.1 s at k_py = 6
    g = paper_gains(0.8)
    e = 0.01
    drift = 0.8 * math.sin(guidance_lateral(e, 0.0, 0.0, 0.8, g))
    assert e / drift == pytest.approx(40.0 / (math.pi * 6.0), rel=1e-3)


def test_feedforward_inverse_reproduces_the_table():
    for v, row in PAPER.force_derivatives.items():
        m = clamped_model(v)
        a = np.array([[row[0], row[1]], [row[2], row[3]]])
        np.testing.assert_allclose(m.a_matrix, a)
        assert m.pitch0_deg == PAPER.clamped_trim_pitch_deg[v]
        d_pitch, d_thr = speed_thrust_inverse(m, 0.3, -0.2)
        # A [dTheta, dT] = m [a_fwd, a_up]: forces in mN from g x m/s^2
        np.testing.assert_allclose(a @ [d_pitch, d_thr], [PAPER_MASS_G * 0.3, PAPER_MASS_G * -0.2], rtol=1e-12)
        pitch, thr = m.feedforward(0.3, -0.2, PAPER_MASS_G)
        assert pitch == pytest.approx(m.pitch0_deg + d_pitch)
        assert thr == pytest.approx(m.throttle0_pct + d_thr)


def test_gain_columns_and_speed_thrust_axes():
    low, mid, high = paper_gains(0.8), paper_gains(1.2), paper_gains(2.4)
    assert (low.k_py, mid.k_py, high.k_py) == (6, 4.8, 6)
    # the paper's k_pF / k_iF act on the forward axis, k_pV / k_iV on the vertical one
    assert (high.k_pf, high.k_if, high.k_pv, high.k_iv) == (1, 0.3, 0.3, 0.5)


# -- the controller step by step ---------------------------------------------------------------
def test_first_command_is_the_clamped_equilibrium(env12):
    c = CascadeController(env12)
    m = clamped_model(1.2)
    cmd = c.step(_obs())
    np.testing.assert_allclose(cmd[0], [m.pitch0_deg, 0.0, m.throttle0_pct], atol=1e-9)
    action, state = c.predict(_obs())
    assert state is None
    expected = env12.unwrapped.command_to_action(pitch_deg=m.pitch0_deg, heading_deg=0.0, throttle_pct=m.throttle0_pct)
    np.testing.assert_allclose(action, expected, atol=1e-6)


def test_semi_adaptation_command_by_hand(env12):
    c = CascadeController(env12)
    m, g = clamped_model(1.2), paper_gains(1.2)
    c.step(_obs())  # the adaptation starts here, at the set-point
    # the vehicle is now 0.1 m downstream (x = -0.1) and 0.05 m low (z = +0.05)
    cmd = c.step(_obs(error=(-0.1, 0.0, 0.05), velocity=(0.0, 0.0, 0.0)))
    d_pitch, d_thr = speed_thrust_inverse(m, g.gamma * 0.1, g.gamma * 0.05)
    np.testing.assert_allclose(cmd[0, [0, 2]], [m.pitch0_deg + d_pitch, m.throttle0_pct + d_thr], atol=1e-9)


def test_correction_phase_integrates_the_acceleration_error(env12):
    c = CascadeController(env12, switch=SwitchRule(min_adaptation_s=0.0, max_adaptation_s=0.0))
    m, g = clamped_model(1.2), paper_gains(1.2)
    c.step(_obs())  # switches at once: nothing to freeze
    assert c.correcting.all()
    # hold a constant 0.1 m fore/aft error with no motion: a_sp = k_px 0.1 every step, and
    # v_ref - v grows by dt a_sp per step after the first
    n = 30
    obs = _obs(error=(-0.1, 0.0, 0.0))
    for _ in range(n):
        cmd = c.step(obs)
    a_sp = g.k_px * 0.1
    v_err = (n - 1) * DT * a_sp
    u_fwd = a_sp + g.k_pf * (a_sp - 0.0) + g.k_if * v_err
    d_pitch, d_thr = speed_thrust_inverse(m, u_fwd, 0.0)
    np.testing.assert_allclose(cmd[0, [0, 2]], [m.pitch0_deg + d_pitch, m.throttle0_pct + d_thr], atol=1e-6)


def test_switch_rule_waits_for_the_drift_to_stop(env12):
    rule = SwitchRule(min_adaptation_s=6.0, max_adaptation_s=25.0, still_time_s=2.0)
    still = CascadeController(env12, switch=rule)
    moving = CascadeController(env12, switch=rule)
    for _ in range(int(30 / DT)):
        still.step(_obs())
        moving.step(_obs(velocity=(0.1, 0.0, 0.0)))
    assert still.switch_time_s[0] == pytest.approx(6.0, abs=1.5 * DT)
    assert moving.switch_time_s[0] == pytest.approx(25.0, abs=1.5 * DT)


def test_silent_link_holds_zero_acceleration_set_point(env12):
    c = CascadeController(env12, switch=SwitchRule(min_adaptation_s=0.0, max_adaptation_s=0.0))
    m = clamped_model(1.2)
    c.step(_obs())
    cmd = c.step(_obs(error=(-0.3, 0.0, 0.2), age=1.0))  # a one-second-old sample
    np.testing.assert_allclose(cmd[0, [0, 2]], [m.pitch0_deg, m.throttle0_pct], atol=1e-9)


def test_batch_rows_are_independent_and_match_single_rows(env12):
    rng = np.random.default_rng(3)
    obs = np.stack([_obs(error=rng.normal(0, 0.05, 3), velocity=rng.normal(0, 0.05, 3)) for _ in range(4)])
    batch = CascadeController(env12)
    singles = [CascadeController(env12) for _ in range(4)]
    for _ in range(50):
        a, _ = batch.predict(obs)
        for i, s in enumerate(singles):
            ai, _ = s.predict(obs[i])
            np.testing.assert_array_equal(ai, a[i])
    # episode_start resets one row only
    a_reset, _ = batch.predict(obs, episode_start=np.array([False, True, False, False]))
    fresh, _ = CascadeController(env12).predict(obs[1])
    np.testing.assert_array_equal(a_reset[1], fresh)
    assert not np.array_equal(a_reset[0], fresh)


def test_invalid_arguments_raise(env12):
    with pytest.raises(ValueError, match="action_mode"):
        CascadeController(gym.make(ENV_ID, action_mode="actuator"))
    with pytest.raises(ValueError, match="accel_filter_hz"):
        CascadeController(env12, accel_filter_hz=0.0)
    with pytest.raises(ValueError, match="max_adaptation_s"):
        SwitchRule(min_adaptation_s=10.0, max_adaptation_s=5.0)
    c = CascadeController(env12)
    with pytest.raises(ValueError, match="shape"):
        c.predict(np.zeros(5))
    with pytest.raises(ValueError, match="finite"):
        c.predict(np.full(18, np.nan))
    with pytest.raises(ValueError, match="DelFlyPositionHoldEnv"):
        CascadeController(object())


# -- closed loop ------------------------------------------------------------------------------------
def _fly(env, controller, seed, seconds):
    obs, _ = env.reset(seed=seed)
    controller.reset()
    errors, throttle = [], []
    for _ in range(int(round(seconds / DT))):
        action, _ = controller.predict(obs)
        obs, _, term, trunc, info = env.step(action)
        errors.append(info["position_error_m"])
        throttle.append(info["throttle_pct"])
        assert not term
    return np.array(errors), np.array(throttle)


def test_semi_adaptation_removes_an_injected_trim_error():
    env = gym.make(ENV_ID, wind_speed_mps=1.2, episode_duration_s=120.0, **DISTURBANCES_OFF)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    trim_pitch = math.degrees(sim.trims[0].pitch_rad)
    trim_throttle = sim.throttle_for(0, sim.trims[0].flap_hz)
    # a feed-forward model whose equilibrium is the flying airframe's trim plus an injected error
    model = dataclasses.replace(clamped_model(1.2), pitch0_deg=trim_pitch + 4.0, throttle0_pct=trim_throttle - 6.0)
    c = CascadeController(env, model=model)
    errors, _ = _fly(env, c, seed=0, seconds=90.0)
    assert c.correcting[0]
    # the injected error drives the vehicle off its point during the adaptation ...
    assert np.abs(errors[: int(10 / DT)]).max() > 0.05
    # ... the adapted equilibrium [Theta0*, T0*] = [Theta0, T0] + m A^-1 gamma dp undoes it ...
    from baselines.cascade import X_FROZEN

    x = c.state[0]
    d_pitch, d_thr = speed_thrust_inverse(model, x[X_FROZEN], x[X_FROZEN + 1])
    assert d_pitch == pytest.approx(-4.0, abs=1.0)
    assert d_thr == pytest.approx(6.0, abs=1.5)
    # ... and the correction phase holds the set-point
    assert np.abs(errors[-int(10 / DT) :]).max() < 0.005


def test_closed_loop_precision_at_1p2_with_every_disturbance_on():
    # scored as the evaluation scores (120 s after 30 s of settling): the lateral error wanders
    # slowly, so one 30 s window's rms spreads over ~18-50 mm from seed to seed
    env = gym.make(ENV_ID, wind_speed_mps=1.2, episode_duration_s=150.0)
    c = CascadeController(env)
    errors, throttle = _fly(env, c, seed=11, seconds=150.0)
    score = score_flight(errors[int(30 / DT) :], throttle[int(30 / DT) :], DT)
    assert max(score.rms_mm) < 40.0, score


def test_the_flown_kernel_is_the_documented_loops(env12):
    """``cascade_step`` in the correction phase (integrators, filters and the frozen term at
    zero) commands exactly what the documented loop functions give: guidance PD/PID, the
    lateral heading law and the speed-thrust inverse."""
    from baselines.cascade import X_CORRECTING, X_LAST_CAPTURE, X_PREV_V, X_TIME

    ctrl = CascadeController(env12)
    g, m = ctrl.gains, ctrl.model
    error, velocity, age = (0.04, -0.03, 0.02), (0.1, -0.05, 0.08), 0.02
    obs = _obs(error, velocity, age)
    x = ctrl.state
    x[:, X_CORRECTING] = 1.0
    x[:, X_TIME] = 40.0
    x[:, X_LAST_CAPTURE] = 40.0 - age  # the same sample: no new acceleration measurement
    v_f, v_u = velocity[0], -velocity[2]
    x[:, X_PREV_V], x[:, X_PREV_V + 1] = v_f, v_u  # no velocity change: the v_ref error stays 0
    cmd = ctrl.step(obs)[0]
    e = [float(v) for v in np.float32(error)]  # what the observation carries, in float64
    v = [float(x) for x in np.float32(velocity)]
    dx, dy, dh = -e[0], -e[1], e[2]
    a_f = guidance_forward(dx, -v[0], g)
    a_u = guidance_vertical(dh, v[2], g)
    d_pitch, d_throttle = speed_thrust_inverse(m, a_f, a_u)
    assert cmd[0] == pytest.approx(m.pitch0_deg + d_pitch, abs=1e-7)  # deg; rounding of m A^-1
    assert cmd[2] == pytest.approx(m.throttle0_pct + d_throttle, abs=1e-7)
    d_psi = guidance_lateral(dy, -v[1], dy * DT, 1.2, g)
    assert cmd[1] == pytest.approx(math.degrees(d_psi), abs=1e-7)
