"""The one core behind both envs: per-row settings (mixed tunnel speeds in one vector env),
the named layouts, the action map, the SB3 adapter's indices, and the trajectory digests that
prove a refactoring changed nothing."""

import importlib.util
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from baselines import CascadeController
from delfly_gym import ENV_ID
from delfly_gym.envs import DelFlyPositionHoldEnv, DelFlyPositionHoldVectorEnv
from delfly_gym.envs.layout import (
    INFO_KEYS,
    OBS_HIGH,
    OBS_LOW,
    OBS_NAMES,
    OBSERVATION,
    ActionMap,
)
from delfly_gym.plant.attitude import AttitudeGains
from delfly_gym.plant.config import PlantConfig, check_compatible
from delfly_gym.sb3 import make_sb3_vec_env

ROOT = Path(__file__).resolve().parents[1]
MIXED = {"wind_speed_mps": [0.8, 2.4, 1.2, 2.4], "domain_randomization": [0.0, 1.0, 0.0, 0.5]}


def _load_digest_script():
    spec = importlib.util.spec_from_file_location("digest", ROOT / "scripts" / "digest.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_trajectories_match_the_recorded_digests():
    """Single and vector envs, nominal and randomised, random actions and the cascade, both
    auto-reset modes: bit for bit the trajectories recorded in tests/data (re-record with
    ``python scripts/digest.py --write tests/data/trajectory_digests.json`` after an intended
    change of the physics or the task, and say why). Compared where MuJoCo, numpy and numba
    are the recorded versions."""
    recorded = json.loads((ROOT / "tests" / "data" / "trajectory_digests.json").read_text())
    script = _load_digest_script()
    if recorded["versions"] != script.versions():  # another library may round differently
        pytest.skip(f"digests recorded with {recorded['versions']}, running {script.versions()}")
    assert script.digests() == recorded["digests"]


def _rollout(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, *_ = env.step(a)
        out.append(obs)
    return np.array(out)


def test_mixed_speeds_in_one_vector_env_fly_like_single_envs():
    n, steps = 4, 120
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **MIXED)
    np.testing.assert_array_equal(venv.unwrapped.wind_speeds_mps, MIXED["wind_speed_mps"])
    obs, _ = venv.reset(seed=40)
    trim = venv.unwrapped.trim_actions()
    rng = np.random.default_rng(1)
    acts = (trim + 0.1 * rng.uniform(-1, 1, (steps, n, 3))).astype(np.float32)
    v_obs, ended = [obs], np.full(n, steps + 1)
    for k, a in enumerate(acts):
        obs, _, terminated, truncated, _ = venv.step(a)
        v_obs.append(obs)
        ended[(terminated | truncated) & (ended > steps)] = k + 2  # compare up to the episode's end
    v_obs = np.array(v_obs)
    for i in range(n):
        single = gym.make(
            ENV_ID, wind_speed_mps=MIXED["wind_speed_mps"][i], domain_randomization=MIXED["domain_randomization"][i]
        )
        m = ended[i]
        np.testing.assert_array_equal(v_obs[:m, i], _rollout(single, acts[: m - 1, i], 40 + i))
        assert v_obs[0, i, OBSERVATION.start("tunnel_speed")] == np.float32(MIXED["wind_speed_mps"][i])


def test_the_cascade_flies_each_row_at_its_own_speed():
    n, steps = 4, 90
    venv = DelFlyPositionHoldVectorEnv(num_envs=n, **MIXED)
    cascade = CascadeController(venv)
    assert cascade.params.shape[0] == n
    obs, _ = venv.reset(seed=3)
    v_obs = [obs]
    for _ in range(steps):
        obs, *_ = venv.step(cascade.predict(obs)[0])
        v_obs.append(obs)
    for i in range(n):
        env = DelFlyPositionHoldEnv(
            wind_speed_mps=MIXED["wind_speed_mps"][i], domain_randomization=MIXED["domain_randomization"][i]
        )
        single = CascadeController(env)
        obs, _ = env.reset(seed=3 + i)
        s_obs = [obs]
        for _ in range(steps):
            obs, *_ = env.step(single.predict(obs)[0])
            s_obs.append(obs)
        np.testing.assert_array_equal(np.array(v_obs)[:, i], np.array(s_obs))
    with pytest.raises(ValueError, match="one row per env row"):
        cascade.predict(np.zeros((2, 18), dtype=np.float32))


def test_per_row_settings_are_checked():
    with pytest.raises(ValueError, match="wind_speed_mps must be one value or a sequence of num_envs = 3"):
        DelFlyPositionHoldVectorEnv(num_envs=3, wind_speed_mps=[0.8, 1.2])
    with pytest.raises(ValueError, match="wind_speed_mps must be a number in"):
        DelFlyPositionHoldVectorEnv(num_envs=2, wind_speed_mps=[0.8, 9.0])
    with pytest.raises(ValueError, match="control_rate_hz"):  # not a per-vehicle setting
        DelFlyPositionHoldVectorEnv(num_envs=2, control_rate_hz=[30.0, 60.0])
    with pytest.raises(ValueError, match="differs from configs\\[0\\] in sensor_noise"):
        check_compatible([PlantConfig(), PlantConfig(sensor_noise=2.0)])
    with pytest.raises(ValueError, match="wind_speed_mps must be a number in"):  # the single env takes one value
        DelFlyPositionHoldEnv(wind_speed_mps=[0.8])
    gains = AttitudeGains.for_wind_speed(2.0)
    v = DelFlyPositionHoldVectorEnv(num_envs=2, attitude_gains=[None, gains])
    np.testing.assert_array_equal(v.sim.gains[1], gains.resolved(1.2).to_array())


def test_the_sb3_adapter_answers_per_index():
    venv = make_sb3_vec_env(num_envs=4, seed=0, wind_speed_mps=[0.8, 1.2, 2.0, 2.4])
    assert venv.get_attr("wind_speed_mps", indices=[1, 3]) == [1.2, 2.4]
    assert [c.wind_speed_mps for c in venv.get_attr("config", indices=2)] == [2.0]
    assert venv.get_attr("action_mode", indices=[0, 1]) == ["attitude", "attitude"]
    venv.reset()
    gains = AttitudeGains.from_firmware(2024, 200, 800, 850, 200, 225)
    before = venv.venv.sim.gains.copy()
    assert venv.env_method("set_attitude_gains", gains, indices=[2]) == [None]
    after = venv.venv.sim.gains
    np.testing.assert_array_equal(after[[0, 1, 3]], before[[0, 1, 3]])
    assert not np.array_equal(after[2], before[2])
    with pytest.raises(ValueError, match="indices must be in"):
        venv.get_attr("config", indices=[7])
    with pytest.raises(AttributeError, match="per-sub-env settings"):
        venv.set_attr("wind_speed_mps", 1.0)


def test_the_layouts_are_declared_once():
    assert len(OBS_NAMES) == OBSERVATION.size == 18 == OBS_LOW.shape[0] == OBS_HIGH.shape[0]
    assert OBS_NAMES[OBSERVATION.start("battery_voltage")] == "battery_voltage_v"
    env = DelFlyPositionHoldEnv()
    np.testing.assert_array_equal(env.observation_space.low, OBS_LOW)
    obs, info = env.reset(seed=0)
    assert set(info) == set(INFO_KEYS)
    # the observation's fields hold what their names say
    np.testing.assert_allclose(obs[OBSERVATION.slice("previous_action")], env.trim_action())
    assert obs[OBSERVATION.start("tunnel_speed")] == np.float32(1.2)
    assert "| 7-9 | `ahrs_attitude` | rad | w->f |" in OBSERVATION.markdown()


def test_the_action_map_round_trips_and_checks_its_commands():
    amap = ActionMap("attitude")
    a = amap.to_action(pitch_deg=60.0, heading_deg=-9.0, throttle_pct=75.0)
    np.testing.assert_allclose(a, [1 / 3, -0.2, 0.5], rtol=1e-6)
    cmd = amap.to_command(a)
    assert cmd == pytest.approx({"pitch_deg": 60.0, "heading_deg": -9.0, "throttle_pct": 75.0}, rel=1e-6)
    np.testing.assert_allclose(amap.offset + amap.scale * a, [60.0, -9.0, 75.0], rtol=1e-6)
    assert amap.to_action(pitch_deg=200.0, heading_deg=0.0, throttle_pct=np.float32(50.0))[0] == 1.0
    with pytest.raises(ValueError, match="heading_deg must be a finite number"):
        amap.to_action(pitch_deg=45.0, heading_deg=float("nan"), throttle_pct=50.0)
    act = ActionMap("actuator", servo_limit_deg=30.0)
    assert act.to_command(np.array([0.5, -1.0, 0.0])) == {
        "elevator_deg": 15.0,
        "rudder_deg": -30.0,
        "throttle_pct": 50.0,
    }
    env = DelFlyPositionHoldEnv(action_mode="actuator")
    assert env.action_map == ActionMap("actuator", np.degrees(env.config.servo.limit_rad))


def test_batches_beyond_one_model_are_sharded_and_fly_the_same(monkeypatch):
    """A vector env split over several MuJoCo models (here 2 vehicles per model) flies every
    sub-env exactly as the single env; 8,192 sub-envs (one model of 4,096 does not allocate)."""
    from delfly_gym.plant import simulator

    monkeypatch.setattr(simulator, "MAX_VEHICLES_PER_MODEL", 2)
    n, steps = 5, 60
    venv = DelFlyPositionHoldVectorEnv(
        num_envs=n,
        **MIXED | {"wind_speed_mps": [0.8, 2.4, 1.2, 2.4, 2.0]} | {"domain_randomization": [0.0, 1.0, 0.0, 0.5, 1.0]},
    )
    assert [(s.lo, s.hi) for s in venv.sim._shards] == [(0, 2), (2, 4), (4, 5)]
    obs, _ = venv.reset(seed=60)
    cascade = CascadeController(venv)
    v_obs, ended = [obs], np.full(n, steps + 1)
    for k in range(steps):
        obs, _, terminated, truncated, _ = venv.step(cascade.predict(obs)[0])
        v_obs.append(obs)
        ended[(terminated | truncated) & (ended > steps)] = k + 2  # compare up to the episode's end
    monkeypatch.undo()
    for i in range(n):
        cfg = venv.unwrapped.configs[i]
        env = DelFlyPositionHoldEnv(wind_speed_mps=cfg.wind_speed_mps, domain_randomization=cfg.domain_randomization)
        single = CascadeController(env)
        obs, _ = env.reset(seed=60 + i)
        s_obs = [obs]
        for _ in range(ended[i] - 1):  # to the episode's end (stepping beyond it raises)
            obs, *_ = env.step(single.predict(obs)[0])
            s_obs.append(obs)
        np.testing.assert_array_equal(np.array(v_obs)[: ended[i], i], np.array(s_obs))
    big = DelFlyPositionHoldVectorEnv(num_envs=8192)
    obs, _ = big.reset(seed=0)
    obs, reward, terminated, truncated, _ = big.step(big.trim_actions())
    assert len(big.sim._shards) == 8 and obs.shape == (8192, 18) and np.all(np.isfinite(obs))
    assert not terminated.any()


@pytest.mark.parametrize("randomisation", [0.0, 1.0])
def test_a_reset_does_not_depend_on_earlier_episodes(randomisation):
    """A reused env reset with seed s flies exactly as a fresh env reset with s, also with
    domain randomisation (the start voltage once came from the previous episode's trim), and
    the simulator's caches stay bounded over many randomised episodes."""
    fresh = DelFlyPositionHoldEnv(domain_randomization=randomisation)
    used = DelFlyPositionHoldEnv(domain_randomization=randomisation)
    used.reset(seed=3)
    for _ in range(30):
        used.step(used.trim_action())
    for seed in range(100):
        used.reset(seed=seed)
    a = [fresh.reset(seed=7)[0]]
    b = [used.reset(seed=7)[0]]
    for _ in range(60):
        a.append(fresh.step(fresh.trim_action())[0])
        b.append(used.step(used.trim_action())[0])
    np.testing.assert_array_equal(np.array(a), np.array(b))
    variant = used.sim._variants[0]
    assert len(variant._voltage_cache) <= 2 and len(variant._nominal_resets) <= 1


def test_stepping_needs_an_episode():
    env = DelFlyPositionHoldEnv()
    with pytest.raises(gym.error.ResetNeeded, match="call reset\\(\\) first"):
        env.step(np.zeros(3, dtype=np.float32))  # the raw class, before any reset
    env.reset(seed=0)
    env.sim.data.qpos[2] = -2.0  # 2 m below the set-point: out of the test section
    env.sim.invalidate_summary()
    _, _, terminated, _, info = env.step(env.trim_action())
    assert terminated and info["out_of_bounds"]
    with pytest.raises(gym.error.ResetNeeded, match="the last episode ended"):
        env.step(env.trim_action())
    env.reset(seed=0)
    env.step(env.trim_action())  # a new episode steps again
    short = DelFlyPositionHoldEnv(episode_duration_s=0.1)  # 3 steps
    short.reset(seed=0)
    for _ in range(3):
        *_, truncated, _ = short.step(short.trim_action())
    assert truncated
    with pytest.raises(gym.error.ResetNeeded):
        short.step(short.trim_action())
    with pytest.raises(gym.error.ResetNeeded, match="call reset\\(\\) first"):
        DelFlyPositionHoldVectorEnv(num_envs=2).step(np.zeros((2, 3), dtype=np.float32))


def test_the_attitude_envelope_is_judged_on_the_rotation():
    """A nose tipped back past vertical with the wings level is in the envelope up to 120 deg
    (its 3-2-1 angles read roll 180, pitch < 90); a vehicle on its back is out."""
    from delfly_gym.envs.kernels import in_envelope
    from delfly_gym.plant.rotations import euler_to_quat

    def angles(roll, pitch, yaw):
        """The 3-2-1 triple MuJoCo's summary reports for this attitude (pitch within +-90)."""
        w, x, y, z = euler_to_quat(*np.radians([roll, pitch, yaw]))
        r20 = 2 * (x * z - w * y)
        r21, r22 = 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
        return np.arctan2(r21, r22), np.arcsin(np.clip(-r20, -1, 1))

    assert in_envelope(*angles(0, 100, 0))  # past vertical by 10 deg: reads roll 180, pitch 80
    assert abs(np.degrees(angles(0, 100, 0)[0])) > 170
    assert not in_envelope(*angles(0, 125, 0))
    assert in_envelope(*angles(85, 45, 10)) and not in_envelope(*angles(95, 45, 10))
    assert not in_envelope(*angles(180, 45, 0))  # on its back
    assert not in_envelope(*angles(0, -35, 0)) and in_envelope(*angles(0, -25, 0))


def test_the_cascade_refuses_speeds_it_cannot_hold():
    for speed in (0.5, 3.5):
        with pytest.raises(ValueError, match=r"holds the vehicle at tunnel speeds 0\.7-2\.6 m/s"):
            CascadeController(DelFlyPositionHoldEnv(wind_speed_mps=speed))
    with pytest.raises(ValueError, match=r"\[1\.2, 3\.0\]"):
        CascadeController(DelFlyPositionHoldVectorEnv(num_envs=2, wind_speed_mps=[1.2, 3.0]))
    CascadeController(DelFlyPositionHoldEnv(wind_speed_mps=3.5), extrapolate=True)
