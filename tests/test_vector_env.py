"""The native batched vector env: the same trajectories as the single env, Gymnasium's vector
API and auto-reset modes, per-env blow-ups, and the SB3 adapter."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from delfly_gym import ENV_ID
from delfly_gym.envs import DelFlyPositionHoldVectorEnv
from delfly_gym.plant.sensors import AhrsParams
from delfly_gym.sb3 import SB3VecEnv, make_sb3_vec_env

KW = {"episode_duration_s": 1.0, "wind_speed_mps": 2.0}  # 30-step episodes: several auto-resets


def _actions(n_steps, n_envs, seed=0):
    return (np.random.default_rng(seed).uniform(-1, 1, (n_steps, n_envs, 3)) * 0.2).astype(np.float32)


def _single_env_run(seed, actions, trim, mode, kw=KW):
    """The single env under the vector env's auto-reset convention."""
    env = gym.make(ENV_ID, **kw)
    obs, _ = env.reset(seed=seed)
    out, rew = [obs], []
    done = False
    for a in actions:
        if mode is AutoresetMode.NEXT_STEP and done:
            obs, _ = env.reset()
            r, te, tr, done = 0.0, False, False, False
        else:
            obs, r, te, tr, _ = env.step(a + trim)
            done = te or tr
            if mode is AutoresetMode.SAME_STEP and done:
                obs, _ = env.reset()
                done = False
        out.append(obs)
        rew.append([r, te, tr])
    return np.array(out), np.array(rew, dtype=float)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_env_i_with_seed_s_flies_like_the_single_env_with_seed_s(mode):
    n, steps = 3, 100
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **KW)
    assert isinstance(venv.unwrapped, DelFlyPositionHoldVectorEnv)
    assert venv.metadata["autoreset_mode"] is mode
    acts = _actions(steps, n)
    obs, _ = venv.reset(seed=20)
    trim = venv.unwrapped.trim_actions()
    v_obs, v_rew = [obs], []
    for a in acts:
        obs, r, te, tr, _ = venv.step(a + trim)
        v_obs.append(obs)
        v_rew.append(np.stack([r, te, tr], axis=1))
    v_obs, v_rew = np.array(v_obs), np.array(v_rew, dtype=float)
    for i in range(n):
        s_obs, s_rew = _single_env_run(20 + i, acts[:, i], trim[i], mode)
        np.testing.assert_array_equal(v_obs[:, i], s_obs)
        np.testing.assert_array_equal(v_rew[:, i], s_rew)
        assert s_rew[:, 2].sum() >= 3  # the comparison spans several auto-resets


SPELLS = {"intermittency_calm_s": 1.0, "intermittency_gusty_s": 1.5, "intermittency_calm_scale": 0.2}
STARTUP = {"ahrs": AhrsParams(startup_roll_error_rad=-0.26, startup_pitch_error_rad=-0.2, startup_error_std_rad=0.035)}
MEANDER = {"lateral_gust_floor_mps": 0.05, "lateral_gust_floor_time_s": 0.5, **SPELLS}
RATE_LOW_PASS = {"ahrs": AhrsParams(rate_low_pass=10.0)}


@pytest.mark.parametrize(
    "extra",
    [{}, SPELLS, STARTUP, MEANDER, RATE_LOW_PASS],
    ids=[
        "steady-tunnel",
        "calm-and-gusty-spells",
        "ahrs-start-up-error",
        "jet-meander-in-spells",
        "ahrs-rate-low-pass",
    ],
)
def test_staggered_resets_of_randomised_airframes_match_the_single_env(extra):
    """Sub-envs whose episodes end at different steps (a tight box, so they leave it at
    different times) restart from their own trims (domain randomisation: every airframe trims
    differently), as the single env does; also with the tunnel's calm and gusty spells, whose
    chain restarts with each episode and draws from the vehicle's own stream, with the AHRS's
    start-up error, whose spread each reset draws from it, and with the jet's meander (in
    spells), whose start each reset and whose steps each period draw from it."""
    kw = {**KW, "episode_duration_s": 3.0, "domain_randomization": 1.0, "safety_box_m": (0.06, 0.06, 0.06), **extra}
    n, steps = 4, 150
    venv = DelFlyPositionHoldVectorEnv(num_envs=n, **kw)
    acts = _actions(steps, n, seed=3) * 3.0
    obs, _ = venv.reset(seed=40)
    trims = venv.trim_actions()
    v_obs, v_rew, ends = [obs], [], []
    for a in acts:
        obs, r, te, tr, _ = venv.step(a + trims)
        v_obs.append(obs)
        v_rew.append(np.stack([r, te, tr], axis=1))
        ends.append(te | tr)
    v_obs, v_rew, ends = np.array(v_obs), np.array(v_rew, dtype=float), np.array(ends)
    assert len({tuple(np.flatnonzero(e)) for e in ends if e.any()}) > 1  # not all at once
    for i in range(n):
        s_obs, s_rew = _single_env_run(40 + i, acts[:, i], trims[i], AutoresetMode.NEXT_STEP, kw)
        np.testing.assert_array_equal(v_obs[:, i], s_obs)
        np.testing.assert_array_equal(v_rew[:, i], s_rew)


def test_spaces_registration_and_default_vectorization():
    venv = gym.make_vec(ENV_ID, num_envs=5)  # the vector entry point is the default
    assert isinstance(venv.unwrapped, DelFlyPositionHoldVectorEnv)
    assert venv.observation_space.shape == (5, 18) and venv.action_space.shape == (5, 3)
    assert venv.single_observation_space == gym.make(ENV_ID).observation_space
    obs, info = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    assert info["position_error_m"].shape == (5, 3) and info["_position_error_m"].all()
    obs, r, te, tr, info = venv.step(venv.action_space.sample())
    assert (
        r.shape == (5,) and te.dtype == bool and set(info["reward_terms"]) == {"piv", "alive", "position", "throttle"}
    )
    total = sum(info["reward_terms"][k] for k in info["reward_terms"])
    np.testing.assert_allclose(total, r)


def test_seed_lists_masks_and_invalid_input():
    v = DelFlyPositionHoldVectorEnv(num_envs=3)
    a, _ = v.reset(seed=[5, 6, 7])
    b, _ = DelFlyPositionHoldVectorEnv(num_envs=3).reset(seed=5)
    np.testing.assert_array_equal(a, b)
    v.step(np.zeros((3, 3), dtype=np.float32))
    before = v.core.task.obs.copy()
    obs, _ = v.reset(seed=[None, 9, None], options={"reset_mask": [False, True, False]})
    np.testing.assert_array_equal(obs[[0, 2]], before[[0, 2]])
    c, _ = DelFlyPositionHoldVectorEnv(num_envs=2).reset(seed=8)
    np.testing.assert_array_equal(obs[1], c[1])  # seed 9 = seed 8 + 1 for row 1
    with pytest.raises(ValueError, match="finite"):
        v.step(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="shape"):
        v.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="num_envs"):
        DelFlyPositionHoldVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        DelFlyPositionHoldVectorEnv(num_envs=2, autoreset_mode="Disabled")
    with pytest.raises(ValueError, match="wind_speed_mps"):
        DelFlyPositionHoldVectorEnv(num_envs=2, wind_speed_mps=9.0)


def test_a_blow_up_ends_only_its_own_episode():
    n = 3
    v = DelFlyPositionHoldVectorEnv(num_envs=n)
    ref = DelFlyPositionHoldVectorEnv(num_envs=n)
    v.reset(seed=1)
    ref.reset(seed=1)
    trim = v.trim_actions()
    v.sim.data.qvel[6:12] = np.nan  # vehicle 1 blows up inside the physics
    v.sim.invalidate_summary()
    obs, r, te, tr, info = v.step(trim)
    obs_ref, *_ = ref.step(trim)
    assert te.tolist() == [False, True, False] and info["numerical_error"].tolist() == [False, True, False]
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(r))
    np.testing.assert_array_equal(obs[[0, 2]], obs_ref[[0, 2]])  # the others fly on untouched
    obs, r, te, tr, info = v.step(trim)  # NEXT_STEP: the blown sub-env starts over
    assert not te[1] and r[1] == 0.0 and np.all(np.isfinite(obs))


def test_same_step_final_observation_and_pickling():
    v = DelFlyPositionHoldVectorEnv(num_envs=2, autoreset_mode="SameStep", **KW)
    v.reset(seed=3)
    trim = v.trim_actions()
    for _ in range(29):
        _, _, te, tr, info = v.step(trim)
        assert not (te | tr).any()
    last_obs, _, te, tr, info = v.step(trim)
    assert tr.all() and info["_final_obs"].all()
    assert info["final_info"]["sim_time_s"][0] == pytest.approx(1.0) and info["final_info"]["_sim_time_s"].all()
    assert info["sim_time_s"][0] == pytest.approx(0.0)  # the new episode's info
    assert not np.array_equal(info["final_obs"][0], last_obs[0])  # last_obs is the new episode's first
    clone = pickle.loads(pickle.dumps(v))
    a = v.step(trim)[0]
    b = clone.step(trim)[0]
    np.testing.assert_array_equal(a, b)


def test_sb3_adapter_terminal_observation_and_training():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    venv = make_sb3_vec_env(num_envs=2, seed=0, **KW)
    obs = venv.reset()
    assert obs.shape == (2, 18)
    trim = venv.venv.trim_actions()
    for _ in range(30):
        obs, rew, dones, infos = venv.step(trim)
    assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert infos[0]["terminal_observation"].shape == (18,)
    # seeding through SB3's seed() reproduces the first observations
    a = make_sb3_vec_env(num_envs=2, seed=4).reset()
    b = make_sb3_vec_env(num_envs=2, seed=4).reset()
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="SameStep"):
        SB3VecEnv(DelFlyPositionHoldVectorEnv(num_envs=2))
    model = PPO("MlpPolicy", VecMonitor(venv), n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(128)
    assert model.num_timesteps == 128


def test_same_step_info_layout_matches_gymnasiums_sync_vector_env():
    """Same seeds, same actions: the native env's SameStep info (final_obs, final_info and
    their masks included) has Gymnasium's SyncVectorEnv layout and values."""
    from gymnasium.vector import AutoresetMode

    kw = {**KW, "episode_duration_s": 0.5}
    native = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", autoreset_mode="SameStep", **kw)
    sync = gym.make_vec(
        ENV_ID, num_envs=2, vectorization_mode="sync", vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}, **kw
    )
    native.reset(seed=5)
    sync.reset(seed=5)
    act = np.tile(native.unwrapped.trim_actions()[:1], (2, 1))
    ended = False
    for _ in range(16):
        on, rn, ten, trn, inf_n = native.step(act)
        os_, rs, tes, trs, inf_s = sync.step(act)
        np.testing.assert_array_equal(on, os_)
        np.testing.assert_array_equal(rn, rs)
        if (ten | trn).any():
            ended = True
            assert set(inf_n) == set(inf_s)
            assert set(inf_n["final_info"]) == set(inf_s["final_info"])
            for k in ("sim_time_s", "piv_ready", "position_error_m", "_sim_time_s"):
                np.testing.assert_array_equal(inf_n["final_info"][k], inf_s["final_info"][k])
            np.testing.assert_array_equal(
                inf_n["final_info"]["reward_terms"]["piv"], inf_s["final_info"]["reward_terms"]["piv"]
            )
            for i in range(2):
                np.testing.assert_array_equal(inf_n["final_obs"][i], inf_s["final_obs"][i])
            np.testing.assert_array_equal(inf_n["sim_time_s"], inf_s["sim_time_s"])
    assert ended
