"""train.py and agents.training: smoke runs per algorithm, resume, residual mode, configs."""

import functools
import json

import gymnasium as gym
import numpy as np
import pytest

from agents import PolicyLoadError, ResidualPolicy, load_policy
from agents.residual import combine
from agents.shaping import ThrottleSmoothingReward
from agents.training import (
    TrainConfig,
    _policy_kwargs,
    latest_checkpoint,
    load_hyperparams,
    make_train_env,
    resume,
    train,
)
from delfly_gym import ENV_ID
from delfly_gym.evaluation import fly_episode
from delfly_gym.sb3 import make_sb3_vec_env

FAST = {"eval_episodes": 1, "eval_duration_s": 2.0, "episode_duration_s": 5.0}


@pytest.mark.parametrize(
    ("algorithm", "steps", "hp", "residual"),
    [
        ("PPO", 1024, {"n_steps": 128, "batch_size": 256}, False),
        ("SAC", 400, {"learning_starts": 100, "buffer_size": 2000}, True),
        ("TD3", 400, {"learning_starts": 100, "buffer_size": 2000}, True),
    ],
)
def test_training_smoke_run_per_algorithm(tmp_path, algorithm, steps, hp, residual):
    cfg = TrainConfig(
        algorithm=algorithm,
        residual=residual,
        timesteps=steps,
        n_envs=4 if algorithm == "PPO" else 2,
        wind_speeds_mps=(0.8, 1.2, 2.0, 2.4) if algorithm == "PPO" else (0.8, 2.4),
        out_dir=str(tmp_path / algorithm),
        eval_freq=steps // 2,
        checkpoint_freq=steps // 2,
        hyperparams=hp,
        **FAST,
    )
    run_dir, evals = train(cfg)
    for name in ("model.zip", "best_model.zip", "vecnormalize.pkl", "config.json", "evaluation.json"):
        assert (run_dir / name).exists(), name
    info = json.loads((run_dir / "config.json").read_text())
    assert info["config"]["algorithm"] == algorithm and info["git_revision"]
    assert info["timesteps"] == steps and len(info["wall_clock_s"]) == 1
    # the throughput: env steps over the learning time, the periodic evaluations left out
    (session,) = info["sessions"]
    assert session["env_steps"] == steps and info["env_steps_per_s"] == session["env_steps_per_s"] > 0
    assert 0 < session["evaluation_s"] < session["wall_s"] <= info["wall_clock_s"][0]
    assert session["env_steps_per_s"] >= steps / session["wall_s"]
    assert info["torch_threads"] >= 1 and info["cpu_cores"] >= 1
    assert info["command"].startswith("agents.training.train(TrainConfig(")
    assert list((run_dir).glob("tb_*")), "TensorBoard logs"
    assert [e.name for e in evals] == ["paper cascade", f"{algorithm} (this run)"]
    # the saved policy flies the plain env through the evaluation code
    env = gym.make(ENV_ID, wind_speed_mps=1.2, episode_duration_s=1.0)
    rec = fly_episode(env, load_policy(run_dir, env), seed=0, settle_s=0.0)
    assert len(rec.time_s) >= 1


def test_resume_continues_the_step_count(tmp_path):
    cfg = TrainConfig(
        timesteps=1024,
        n_envs=4,
        out_dir=str(tmp_path / "run"),
        eval_freq=0,
        checkpoint_freq=512,
        hyperparams={"n_steps": 128, "batch_size": 256},
        **FAST,
    )
    run_dir, _ = train(cfg)
    assert latest_checkpoint(run_dir)[1] == 1024
    run_dir, _ = resume(run_dir, timesteps=2048)
    assert latest_checkpoint(run_dir)[1] == 2048
    from stable_baselines3 import PPO

    assert PPO.load(run_dir / "model.zip").num_timesteps == 2048
    info = json.loads((run_dir / "config.json").read_text())
    assert len(info["wall_clock_s"]) == 2 and [x["env_steps"] for x in info["sessions"]] == [1024, 1024]
    with pytest.raises(ValueError, match="already holds a run"):
        train(cfg)
    with pytest.raises(ValueError, match=r"no config\.json"):
        resume(tmp_path / "nothing")
    # a warm start takes the saved weights (learning rate 0: they stay as loaded)
    import dataclasses

    import torch

    warm = dataclasses.replace(
        cfg,
        out_dir=str(tmp_path / "warm"),
        init_from=str(run_dir / "model.zip"),
        timesteps=512,
        checkpoint_freq=0,
        hyperparams={"n_steps": 128, "batch_size": 256, "learning_rate": 0.0},
    )
    warm_dir, _ = train(warm)
    a = PPO.load(run_dir / "model.zip").policy.state_dict()
    b = PPO.load(warm_dir / "model.zip").policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    other = dataclasses.replace(
        warm,
        out_dir=str(tmp_path / "other"),
        hyperparams={"n_steps": 128, "batch_size": 256, "policy_kwargs": "dict(net_arch=[8])"},
    )
    with pytest.raises(ValueError, match="cannot start from"):
        train(other)
    with pytest.raises(ValueError, match="init_from"):
        TrainConfig(init_from=str(tmp_path / "missing.zip"))


def test_residual_mode_flies_the_baseline_plus_a_bounded_correction(tmp_path):
    cfg = TrainConfig(
        residual=True,
        residual_scale=0.1,
        timesteps=512,
        n_envs=4,
        out_dir=str(tmp_path / "res"),
        eval_freq=0,
        checkpoint_freq=0,
        hyperparams={"n_steps": 128, "batch_size": 256},
        **FAST,
    )
    run_dir, _ = train(cfg)
    env = gym.make(ENV_ID, wind_speed_mps=1.2)
    policy = load_policy(run_dir, env)
    assert isinstance(policy, ResidualPolicy) and policy.scale == 0.1
    obs, _ = env.reset(seed=0)
    policy.reset()
    a, _ = policy.predict(obs, episode_start=np.ones(1, dtype=bool))
    from baselines import CascadeController

    base, _ = CascadeController(env).predict(obs)
    assert np.all(np.abs(a - base) <= 0.1 + 1e-6)
    with pytest.raises(PolicyLoadError, match="residual"):
        load_policy(run_dir)
    # the evaluation command accepts a residual run directory
    from agents.evaluate import controller_factory

    name, factory = controller_factory(str(run_dir))
    assert name == "res" and isinstance(factory(env), ResidualPolicy)
    np.testing.assert_allclose(combine([0.95, 0.0, -0.5], [1.0, -1.0, 0.5], 0.1), [1.0, -0.1, -0.45], rtol=1e-6)
    # the correction is held at its last fresh value while the tracking link is silent
    from agents.residual import CorrectionHold

    hold = CorrectionHold(0.25)
    fresh, stale = np.zeros(18), np.zeros(18)
    fresh[3], stale[3] = 0.03, 1.5
    np.testing.assert_allclose(hold(np.stack([fresh, fresh]), np.array([[0.5] * 3, [0.2] * 3])), [[0.5] * 3, [0.2] * 3])
    held = hold(np.stack([stale, fresh]), np.array([[-1.0] * 3, [0.1] * 3]))
    np.testing.assert_allclose(held, [[0.5] * 3, [0.1] * 3])


def test_speed_mix_splits_the_sub_envs():
    venv = make_train_env(TrainConfig(wind_speeds_mps=(0.8, 2.0, 2.4), n_envs=7), 7)
    obs = venv.reset()
    assert obs.shape == (7, 18)
    np.testing.assert_allclose(obs[:, 17], [0.8, 0.8, 0.8, 2.0, 2.0, 2.4, 2.4])
    obs, rew, done, infos = venv.step(np.zeros((7, 3), dtype=np.float32))
    assert rew.shape == (7,) and len(infos) == 7


def test_initial_charges_cycle_over_the_sub_envs():
    """Each speed block starts its batteries at every listed charge: the lower, the lower the
    first observation's voltage."""
    config = TrainConfig(wind_speeds_mps=(0.8, 2.4), n_envs=6, initial_charges=[0.85, 0.55, 0.3])
    venv = make_train_env(config, 6)
    charges = [c.initial_charge for c in venv.get_attr("config")]
    assert charges == [0.85, 0.55, 0.3, 0.85, 0.55, 0.3]
    volts = venv.reset()[:, 13]
    assert volts[0] > volts[1] > volts[2] and volts[3] > volts[4] > volts[5]
    for bad in ((), (0.0,), (0.5, float("nan")), "0.5", (True,)):
        with pytest.raises(ValueError, match="initial_charges"):
            TrainConfig(initial_charges=bad)
    with pytest.raises(ValueError, match="initial_charges excludes"):
        TrainConfig(initial_charges=(0.5,), env_kwargs={"initial_charge": 0.7})


def test_config_validation_and_hyperparameter_files():
    for bad, match in (
        ({"algorithm": "DQN"}, "algorithm"),
        ({"wind_speeds_mps": (9.0,)}, "wind_speeds_mps"),
        ({"timesteps": 0}, "timesteps"),
        ({"residual_scale": 0.0}, "residual_scale"),
        ({"throttle_smoothing": -0.1}, "throttle_smoothing"),
        ({"n_envs": 1, "wind_speeds_mps": (0.8, 1.2)}, "n_envs"),
        ({"torch_threads": 0}, "torch_threads"),
        ({"torch_threads": True}, "torch_threads"),
        ({"torch_threads": 1.5}, "torch_threads"),
    ):
        with pytest.raises(ValueError, match=match):
            TrainConfig(**bad)
    assert TrainConfig(torch_threads=np.int64(2)).torch_threads == 2
    # the defaults train on the paper's four speeds mixed in one vector env, sized for throughput
    assert TrainConfig().wind_speeds_mps == (0.8, 1.2, 2.0, 2.4)
    ppo = load_hyperparams("PPO")
    assert ppo["n_envs"] * ppo["n_steps"] % ppo["batch_size"] == 0 and ppo["batch_size"] >= 4096
    for algo in ("PPO", "SAC", "TD3"):
        hp = load_hyperparams(algo)
        assert hp["policy"] == "MlpPolicy" and hp["n_timesteps"] > 0
        assert isinstance(_policy_kwargs(hp["policy_kwargs"]), dict)
    with pytest.raises(ValueError, match="policy_kwargs"):
        _policy_kwargs("__import__('os').system('true')")


def test_train_command_line_reports_errors(capsys, tmp_path):
    from train import main

    assert main(["--algorithm", "PPO", "--speeds", "9.0"]) == 2
    assert "wind_speeds_mps" in capsys.readouterr().err
    assert main(["--reward-weight", "alive"]) == 2
    assert "--reward-weight takes KEY=VALUE" in capsys.readouterr().err
    assert main(["--reward-weight", "speed=1.0", "--out", str(tmp_path / "bad")]) == 2
    assert "reward_weights keys must be among" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()  # nothing written for a run that cannot start


def test_train_command_line_builds_the_from_scratch_recipe():
    from train import _default_out, _env_kwargs, parse_args

    args = parse_args(["--residual-base", "trim", "--reward-weight", "alive=2.0", "--randomize", "0.5"])
    assert args.residual_scale is None and _env_kwargs(args) == {
        "domain_randomization": 0.5,
        "reward_weights": {"alive": 2.0},
    }
    assert TrainConfig(residual_base="trim").residual_scale == 1.0  # the whole action's range around the trim
    assert (
        TrainConfig().residual_scale == 0.2
        and TrainConfig(residual_base="trim", residual_scale=0.5).residual_scale == 0.5
    )
    assert _default_out("PPO", True, "trim").startswith("runs/ppo_trim_")
    for bad in (True, "0.2", float("nan"), 0.0, 3.0):
        with pytest.raises(ValueError, match="residual_scale"):
            TrainConfig(residual_scale=bad)


def test_throttle_smoothing_adds_the_hand_computed_penalty():
    """Reward = the env's reward - w min(((u - u_ema)/1 %)^2, cap), u the throttle flown (%) and
    u_ema its running mean with alpha = dt / 2 s, restarted at each episode's first throttle."""
    w, cap = 0.2, 4.0
    plain = make_sb3_vec_env(num_envs=2, seed=3, wind_speed_mps=1.2, episode_duration_s=1.0)
    shaped = ThrottleSmoothingReward(
        make_sb3_vec_env(num_envs=2, seed=3, wind_speed_mps=1.2, episode_duration_s=1.0), w, cap=cap
    )
    obs_p, obs_s = plain.reset(), shaped.reset()
    np.testing.assert_array_equal(obs_p, obs_s)
    alpha = (1.0 / 30.0) / 2.0
    mean = 50.0 + 50.0 * obs_p[:, 16].astype(np.float64)
    rng = np.random.default_rng(0)
    seen_penalty = seen_done = False
    for _ in range(40):  # past the 1 s episode end: the running mean restarts
        act = np.clip(rng.normal(0.0, 0.5, (2, 3)), -1, 1).astype(np.float32)
        act[:, 2] = rng.choice([-0.2, 0.4], 2)
        obs_p, r_p, d_p, i_p = plain.step(act)
        obs_s, r_s, d_s, i_s = shaped.step(act)
        np.testing.assert_array_equal(obs_p, obs_s)
        flown = 50.0 + 50.0 * act[:, 2].astype(np.float64)  # unclipped here: |a| < 1
        mean += alpha * (flown - mean)
        expected = -w * np.minimum((flown - mean) ** 2, cap)
        np.testing.assert_allclose(r_s - r_p, expected, atol=1e-5)
        assert [i["throttle_smoothing_reward"] for i in i_s] == pytest.approx(expected)
        seen_penalty |= bool(np.any(expected < -0.05))
        seen_done |= bool(d_s.any())
        mean[d_s] = 50.0 + 50.0 * obs_s[d_s, 16]
    assert seen_penalty and seen_done
    with pytest.raises(ValueError, match="scale_pct"):
        ThrottleSmoothingReward(plain, 0.1, scale_pct=0.0)
    with pytest.raises(ValueError, match="weight"):
        ThrottleSmoothingReward(plain, float("nan"))


def test_interrupted_training_keeps_its_work(tmp_path, monkeypatch, capsys):
    """Ctrl-C saves the model (with normalisation) as a checkpoint and names the resume
    command; --resume keeps the best score, skips a truncated newest checkpoint and one
    without its normalisation statistics."""
    from agents import training

    stop_at = 1536

    def interrupt(self):
        if self.model.num_timesteps >= stop_at:
            raise KeyboardInterrupt
        return True

    monkeypatch.setattr(training.ThroughputCallback, "_on_step", interrupt)
    cfg = TrainConfig(
        timesteps=4096,
        n_envs=4,
        out_dir=str(tmp_path / "run"),
        eval_freq=512,
        checkpoint_freq=512,
        hyperparams={"n_steps": 128, "batch_size": 256, "normalize": True},
        **FAST,
    )
    with pytest.raises(training.TrainingInterrupted, match="--resume") as stop:
        train(cfg)
    run_dir = tmp_path / "run"
    assert stop.value.checkpoint == run_dir / "checkpoints" / f"model_{stop_at}_steps.zip"
    assert (run_dir / "checkpoints" / f"model_vecnormalize_{stop_at}_steps.pkl").exists()
    assert [s for _, s in training.checkpoints(run_dir)] == [1536, 1024, 512]
    best = json.loads((run_dir / "best_score.json").read_text())
    assert training.PivEvalCallback(cfg, run_dir).best == best["score"]  # not -inf after a resume
    # the interrupted run's checkpoint flies as the run did: residual, with its normalisation
    import pickle

    env = gym.make(ENV_ID, wind_speed_mps=1.2)
    flown = load_policy(stop.value.checkpoint, env)
    assert isinstance(flown, ResidualPolicy)
    with (run_dir / "checkpoints" / f"model_vecnormalize_{stop_at}_steps.pkl").open("rb") as f:
        np.testing.assert_array_equal(flown.policy.obs_mean, pickle.load(f).obs_rms.mean)
    (run_dir / "best_model.zip").unlink(missing_ok=True)  # a run stopped before any evaluation
    from agents.policy import run_model_path

    assert run_model_path(run_dir) == stop.value.checkpoint and isinstance(load_policy(run_dir, env), ResidualPolicy)
    monkeypatch.undo()
    newest = run_dir / "checkpoints" / "model_1536_steps.zip"
    newest.write_bytes(newest.read_bytes()[:1000])  # killed while writing
    (run_dir / "checkpoints" / "model_vecnormalize_1024_steps.pkl").unlink()
    assert run_model_path(run_dir) == run_dir / "checkpoints" / "model_1024_steps.zip"  # the cut one skipped
    with pytest.raises(PolicyLoadError, match="statistics are missing"):  # not a silent raw-observation policy
        load_policy(run_dir, env)
    run_dir, _ = resume(run_dir, timesteps=1024)
    err = capsys.readouterr().err
    assert "skipped checkpoint model_1536_steps.zip" in err and "model_vecnormalize_1024_steps.pkl" in err
    from stable_baselines3 import PPO

    assert PPO.load(run_dir / "model.zip").num_timesteps == 1024  # resumed from 512


def test_the_train_command_reports_an_interruption(tmp_path, monkeypatch, capsys):
    import train as command
    from agents.training import TrainingInterrupted

    def stopped(config, command=None):
        raise TrainingInterrupted(tmp_path, tmp_path / "checkpoints" / "model_64_steps.zip")

    monkeypatch.setattr(command, "train", stopped)
    assert command.main(["--out", str(tmp_path)]) == 130
    err = capsys.readouterr().err
    assert "model_64_steps.zip" in err and f"python train.py --resume {tmp_path}" in err


def _script(name):
    import runpy
    from pathlib import Path

    return runpy.run_path(str(Path(__file__).parent.parent / "scripts" / name), run_name="script")


def test_time_to_target_script_trains_checks_and_reports(tmp_path, capsys):
    bench = _script("train_benchmark.py")
    argv = ["--seeds", "0", "--check-every", "512", "--budget", "0.01", "--episodes", "1", "--duration", "2"]
    argv += ["--hp", "n_steps=32", "--hp", "batch_size=256", "--out", str(tmp_path)]
    # train.py's defaults (64 envs) but tiny rollouts; one chunk, then the budget is spent
    assert bench["main"](argv) == 0
    out = capsys.readouterr().out
    assert "| seed | met |" in out
    data = json.loads((tmp_path / "train_benchmark.json").read_text())
    (result,) = data["results"]
    (check,) = result["history"]
    assert check["env_steps"] >= 512 and set(check["checks"]) == {"0.8", "1.2", "2.0", "2.4"}
    assert result["met"] == all(c["all"] for c in check["checks"].values())
    with pytest.raises(SystemExit):
        bench["parse_args"](["--budget", "0"])


def test_throughput_script_measures_the_defaults(capsys):
    assert _script("train_throughput.py")["main"](["--steps", "2048", "--defaults-only"]) == 0
    line = capsys.readouterr().out.splitlines()[-1]
    assert line.startswith("train.py defaults") and float(line.split()[-1].replace(",", "")) > 0


def _tiny_run(tmp_path, name: str, **config):
    """A 512-step PPO run on 4 envs with ``config``; returns its directory and config.json."""
    cfg = TrainConfig(
        timesteps=512,
        n_envs=4,
        out_dir=str(tmp_path / name),
        eval_freq=0,
        checkpoint_freq=0,
        hyperparams={"n_steps": 128, "batch_size": 256},
        **FAST,
        **config,
    )
    run_dir, _ = train(cfg)
    return run_dir, json.loads((run_dir / "config.json").read_text())


def _zero_correction_flies_as(reference_factory, run_dir, tmp_path) -> dict:
    """Zero the run's action head (its correction is then exactly 0), export it as a portable
    policy, and check that the run and the portable policy fly as ``reference_factory``'s
    controller, bit for bit; returns the portable policy's ``flying`` record."""
    import torch
    from stable_baselines3 import PPO

    from agents.portable import export_run
    from delfly_gym.evaluation import evaluate

    model = PPO.load(run_dir / "model.zip")
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()
    model.save(run_dir / "best_model.zip")
    portable = export_run(run_dir, tmp_path / "portable")
    kwargs = {"wind_speeds_mps": [0.8, 2.4], "episodes": 2, "settle_s": 1.0, "duration_s": 3.0, "progress": False}
    reference = evaluate(reference_factory, keep_records=2, **kwargs)
    for path in (run_dir, portable):
        ev = evaluate(functools.partial(load_policy, path), keep_records=2, **kwargs)
        for a, b in zip(reference.speeds, ev.speeds, strict=True):
            for ra, rb in zip(a.records, b.records, strict=True):
                np.testing.assert_array_equal(ra.error_m, rb.error_m)
    return json.loads((portable / "policy.json").read_text())["flying"]


def test_a_residual_on_the_tuned_cascade_records_its_base_and_flies_it(tmp_path):
    from agents.residual import check_base_gains, tuned_base_gains
    from baselines import tuned_cascade

    table = tuned_base_gains()
    assert set(table) == {"0.8", "1.2", "2", "2.4"}
    run_dir, info = _tiny_run(tmp_path, "tuned_base", residual_base_gains=table)
    assert info["config"]["residual_base_gains"] == table  # the table itself, not a file name
    # a policy whose correction is exactly zero flies as the tuned cascade, bit for bit
    assert _zero_correction_flies_as(tuned_cascade, run_dir, tmp_path)["residual_base_gains"] == table
    for bad in ({}, {"1.2": {"k_px": 1.0}}, {"fast": table["1.2"]}, [1, 2]):
        with pytest.raises(ValueError, match="base_gains"):
            check_base_gains(bad)
    with pytest.raises(ValueError, match="residual"):
        TrainConfig(residual=False, residual_base_gains=table)


def test_a_whole_action_policy_centred_on_the_trim_records_its_base_and_flies_it(tmp_path):
    from agents.residual import TrimBase
    from baselines.paper_tables import paper_gains

    # the trim base: each episode's trim action, read at the episode's start and then held
    env = gym.make(ENV_ID, wind_speed_mps=0.8)
    obs, _ = env.reset(seed=3)
    base = TrimBase(env)
    first, _ = base.predict(obs, episode_start=np.ones(1, dtype=bool))
    np.testing.assert_array_equal(first, env.unwrapped.trim_action())
    command = env.unwrapped.action_to_command(first)
    assert 60.0 < command["pitch_deg"] < 75.0 and command["heading_deg"] == 0.0 and command["throttle_pct"] > 75.0
    for _ in range(120):
        obs, _, terminated, truncated, _ = env.step(first)
        assert not (terminated or truncated)
    later, _ = base.predict(obs, episode_start=np.zeros(1, dtype=bool))
    np.testing.assert_array_equal(later, first)  # held, although the battery has sagged since
    assert env.unwrapped.trim_action()[2] != first[2]
    venv = gym.make_vec(ENV_ID, num_envs=3, wind_speed_mps=[0.8, 1.2, 2.4])
    obs, _ = venv.reset(seed=0)
    rows = TrimBase(venv)
    trims, _ = rows.predict(obs, episode_start=np.ones(3, dtype=bool))
    np.testing.assert_array_equal(trims, venv.unwrapped.trim_actions())
    assert trims[0, 0] > trims[1, 0] > trims[2, 0]  # the trim pitch falls with the tunnel speed
    # under Gymnasium's next-step auto-reset a row resets one step after it reported its end:
    # the base follows the env's trims of the episode being flown, not the one that ended
    venv = gym.make_vec(ENV_ID, num_envs=2, episode_duration_s=0.5, domain_randomization=1.0)
    obs, _ = venv.reset(seed=3)
    rows, starts, seen = TrimBase(venv), np.ones(2, dtype=bool), []
    for _ in range(40):
        action, _ = rows.predict(obs, episode_start=starts)
        np.testing.assert_array_equal(action, venv.unwrapped.trim_actions())
        seen.append(action[0].copy())
        obs, _, terminated, truncated, _ = venv.step(action)
        starts = terminated | truncated
    assert len({tuple(a) for a in seen}) >= 3  # several randomised episodes, each its own trim
    with pytest.raises(ValueError, match="stale_after_s"):
        TrimBase(env, stale_after_s=float("nan"))

    # trained with the trim base: recorded in the run and the portable policy, and a policy whose
    # correction is exactly zero flies as the trim alone, bit for bit
    run_dir, info = _tiny_run(
        tmp_path, "trim_base", residual_base="trim", residual_scale=1.0, env_kwargs={"reward_weights": {"alive": 2.0}}
    )
    assert info["config"]["residual_base"] == "trim" and info["config"]["residual_scale"] == 1.0
    assert _zero_correction_flies_as(TrimBase, run_dir, tmp_path)["residual_base"] == "trim"
    with pytest.raises(ValueError, match="residual base"):
        TrainConfig(residual_base="pid")
    with pytest.raises(ValueError, match="trim"):
        TrainConfig(residual_base="trim", residual_base_gains={"1.2": vars(paper_gains(1.2))})
    with pytest.raises(ValueError, match="residual"):
        TrainConfig(residual=False, residual_base="trim")
    with pytest.raises(ValueError, match="DelFly env"):
        TrimBase(object())
