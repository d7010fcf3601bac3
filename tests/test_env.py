import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

from delfly_gym import DISTURBANCES_OFF, ENV_ID
from delfly_gym.envs import DelFlyPositionHoldEnv


def _rollout(env, seed, n=90):
    obs, _ = env.reset(seed=seed)
    traj = [obs]
    rng = np.random.default_rng(0)
    for _ in range(n):
        obs, r, term, trunc, info = env.step(
            0.2 * rng.uniform(-1, 1, 3).astype(np.float32) + env.unwrapped.trim_action()
        )
        traj.append(obs)
        if term or trunc:
            break
    return np.array(traj), info


def test_gymnasium_and_sb3_check_env_without_warnings():
    env = gym.make(ENV_ID, wind_speed_mps=1.2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)


def test_same_seed_same_trajectory_bit_for_bit_and_different_seeds_differ():
    a, info_a = _rollout(gym.make(ENV_ID), seed=7)
    b, info_b = _rollout(gym.make(ENV_ID), seed=7)
    c, _ = _rollout(gym.make(ENV_ID), seed=8)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(info_a["position_error_m"], info_b["position_error_m"])
    assert not np.array_equal(a, c)


def test_reset_with_seed_restarts_the_same_episode():
    env = gym.make(ENV_ID)
    a, _ = _rollout(env, seed=3, n=30)
    b, _ = _rollout(env, seed=3, n=30)
    np.testing.assert_array_equal(a, b)


def test_pickled_env_continues_identically():
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=1)
    for _ in range(10):
        env.step(env.trim_action())
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        o1, r1, *_ = env.step(env.trim_action())
        o2, r2, *_ = clone.step(clone.trim_action())
    np.testing.assert_array_equal(o1, o2)
    assert r1 == r2


def test_subproc_vec_env_and_gymnasium_vector_envs():
    venv = make_vec_env("delfly_gym:" + ENV_ID, n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    obs = venv.reset()
    assert obs.shape == (2, 18)
    obs, rew, done, info = venv.step(np.zeros((2, 3), dtype=np.float32))
    assert obs.shape == (2, 18) and rew.shape == (2,)
    venv.close()
    for mode in ("sync", "async"):
        v = gym.make_vec("delfly_gym:" + ENV_ID, num_envs=2, vectorization_mode=mode, wind_speed_mps=2.0)
        o, _ = v.reset(seed=0)
        o, r, te, tr, _ = v.step(np.zeros((2, 3), dtype=np.float32))
        assert o.shape == (2, 18) and np.all(np.isfinite(o))
        v.close()


def test_reward_terms_sum_to_the_reward():
    """In still air from an exact trim the vehicle holds the set-point: the piv term is w_piv
    exactly when the info says PIV-ready, never within the first 2 s window, and then always."""
    env = gym.make(ENV_ID, **DISTURBANCES_OFF)
    env.reset(seed=0, options={"exact_trim": True})
    window = round(2.0 * env.unwrapped.config.control_rate_hz)
    ready = []
    for _ in range(200):
        _, r, term, trunc, info = env.step(env.unwrapped.trim_action())
        assert r == pytest.approx(sum(info["reward_terms"].values()), abs=1e-12)
        assert info["reward_terms"]["piv"] == (1.0 if info["piv_ready"] else 0.0)
        assert info["reward_terms"]["alive"] == 0.5
        ready.append(info["piv_ready"])
        assert not (term or trunc)
    assert not any(ready[: window - 1]) and all(ready[window:])
    assert set(info["reward_terms"]) == {"piv", "alive", "position", "throttle"}


def test_info_carries_the_true_state():
    env = gym.make(ENV_ID)
    _, info = env.reset(seed=0)
    for key in (
        "position_error_m",
        "velocity_mps",
        "attitude_deg",
        "throttle_pct",
        "flap_frequency_hz",
        "battery_voltage_v",
        "sim_time_s",
        "piv_ready",
        "reward_terms",
    ):
        assert key in info
    _, _, _, _, info = env.step(env.unwrapped.trim_action())
    assert info["sim_time_s"] == pytest.approx(1 / 30)
    assert 40 < info["attitude_deg"][1] < 62


def test_command_conversions_round_trip():
    env = gym.make(ENV_ID).unwrapped
    a = env.command_to_action(pitch_deg=50.0, heading_deg=-5.0, throttle_pct=76.0)
    cmd = env.action_to_command(a)
    assert cmd["pitch_deg"] == pytest.approx(50.0, abs=1e-5)
    assert cmd["heading_deg"] == pytest.approx(-5.0, abs=1e-5)
    assert cmd["throttle_pct"] == pytest.approx(76.0, abs=1e-4)
    act = gym.make(ENV_ID, action_mode="actuator").unwrapped
    a = act.command_to_action(elevator_deg=6.0, rudder_deg=-3.0, throttle_pct=70.0)
    assert act.action_to_command(a)["elevator_deg"] == pytest.approx(6.0, abs=1e-5)
    with pytest.raises(ValueError, match="pitch_deg"):
        act.command_to_action(pitch_deg=1.0, heading_deg=0.0, throttle_pct=50.0)


def test_actuator_mode_flies():
    env = gym.make(ENV_ID, action_mode="actuator")
    env.reset(seed=0)
    _, _, term, _, info = env.step(env.unwrapped.trim_action())
    assert not term and np.all(np.isfinite(info["position_error_m"]))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"wind_speed_mps": 9.0}, "wind_speed_mps"),
        ({"wind_speed_mps": float("nan")}, "wind_speed_mps"),
        ({"turbulence_intensity": -0.1}, "turbulence_intensity"),
        ({"control_rate_hz": 500.0}, "control_rate_hz"),
        ({"physics_substeps": 2.5}, "physics_substeps"),
        ({"initial_charge": 1.5}, "initial_charge"),
        ({"action_mode": "joystick"}, "action_mode"),
        ({"episode_duration_s": -1.0}, "episode_duration_s"),
        ({"reward_weights": {"piv": -1.0}}, "reward_weights"),
        ({"safety_box_m": (1.0, 1.0)}, "safety_box_m"),
        ({"link_loss_probability": 2.0}, "link_loss_probability"),
        ({"no_such_option": 1}, "no_such_option"),
    ],
)
def test_invalid_arguments_raise_value_error_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name):
        DelFlyPositionHoldEnv(**kwargs)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises(bad):
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, bad, 0.0], dtype=np.float32))


def test_numerical_blow_up_ends_the_episode_with_a_flag_and_a_finite_observation():
    env = gym.make(ENV_ID).unwrapped
    obs0, _ = env.reset(seed=0)
    env.sim.data.qvel[0] = np.nan  # a blow-up inside the physics
    obs, reward, terminated, truncated, info = env.step(env.trim_action())
    assert terminated and info["numerical_error"]
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)
    assert env.observation_space.contains(obs)


def test_episode_truncates_at_its_duration_and_terminates_out_of_the_box():
    env = gym.make(ENV_ID, episode_duration_s=1.0)
    env.reset(seed=0)
    n = 0
    trunc = term = False
    while not (trunc or term):
        _, _, term, trunc, _ = env.step(env.unwrapped.trim_action())
        n += 1
    assert trunc and not term and n == 30
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    env.sim.data.qpos[2] = -2.0  # 2 m below the set-point (MuJoCo z up)
    _, _, term, _, info = env.step(env.trim_action())
    assert term and info["out_of_bounds"]


def test_observation_is_what_the_autopilot_sees():
    env = gym.make(ENV_ID).unwrapped
    obs, info = env.reset(seed=2)
    for _ in range(60):
        obs, _, _, _, info = env.step(env.trim_action())
    # the tracked error lags the truth by the sample age but stays close; the age is positive
    assert 0.0 < obs[3] < 0.2
    assert np.all(np.abs(obs[0:3] - info["position_error_m"]) < 0.02)
    assert obs[8] == pytest.approx(np.radians(info["attitude_deg"][1]), abs=np.radians(4.0))
    assert obs[17] == pytest.approx(1.2)


@pytest.mark.parametrize("mode", ["attitude", "actuator"])
def test_trim_action_is_the_command_of_the_trim(mode):
    env = DelFlyPositionHoldEnv(wind_speed_mps=2.0, action_mode=mode)
    env.reset(seed=4)
    trim = env.sim.trims[0]
    throttle = env.sim.throttle_for(0, trim.flap_hz)
    if mode == "attitude":
        expected = env.command_to_action(pitch_deg=math.degrees(trim.pitch_rad), heading_deg=0.0, throttle_pct=throttle)
    else:
        expected = env.command_to_action(elevator_deg=0.0, rudder_deg=0.0, throttle_pct=throttle)
    np.testing.assert_array_equal(env.trim_action(), expected)
