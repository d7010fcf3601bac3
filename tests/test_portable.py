"""Policies in the portable format: the same actions as the SB3 archive they came from, and
loading runs no code from the files (issue 13)."""

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.policy import PolicyLoadError, load_policy
from agents.portable import PortableFormatError, export_policy, load_portable
from delfly_gym import ENV_ID


@pytest.mark.parametrize("algorithm", ["PPO", "SAC", "TD3"])
def test_a_portable_policy_acts_as_its_archive(tmp_path, algorithm):
    import stable_baselines3 as sb3

    env = gym.make(ENV_ID)
    kwargs = {"policy_kwargs": {"net_arch": [32, 32]}}
    if algorithm == "PPO":
        kwargs["policy_kwargs"] = {"net_arch": {"pi": [32], "vf": [16]}, "activation_fn": torch.nn.ReLU}
    model = getattr(sb3, algorithm)("MlpPolicy", env, seed=0, device="cpu", **kwargs)
    mean, var = np.linspace(-1, 1, 18), np.linspace(0.5, 2.0, 18)
    export_policy(model, tmp_path, (mean, var, 5.0, 1e-8), {"residual": False})
    network, spec = load_portable(tmp_path)
    assert spec["algorithm"] == algorithm and spec["normalisation"]["clip_obs"] == 5.0
    obs = np.random.default_rng(0).normal(size=(20, 18)).astype(np.float32)
    np.testing.assert_array_equal(
        network.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )
    policy = load_policy(tmp_path, env)
    np.testing.assert_array_equal(policy.obs_mean, mean)
    z = np.clip((obs - mean) / np.sqrt(var + 1e-8), -5.0, 5.0).astype(np.float32)
    np.testing.assert_array_equal(policy.predict(obs)[0], model.predict(z, deterministic=True)[0])


def _portable(tmp_path):
    from stable_baselines3 import PPO

    export_policy(PPO("MlpPolicy", gym.make(ENV_ID), seed=0, device="cpu"), tmp_path)
    return tmp_path


class _Payload:
    ran = False

    def __reduce__(self):
        return (exec, ("import builtins; builtins._delfly_payload_ran = True",))


def test_loading_runs_no_code_from_the_files(tmp_path):
    import builtins

    d = _portable(tmp_path)
    torch.save({"weights": _Payload()}, d / "policy.pt")  # a pickle that would run code
    with pytest.raises(PolicyLoadError, match="could not load the weights"):
        load_policy(d)
    assert not getattr(builtins, "_delfly_payload_ran", False)
    spec = json.loads((d / "policy.json").read_text())
    for key, value, message in (
        ("policy_class", "os.system", "does not describe a policy"),
        ("format", "pickle", "is not a delfly-gym-policy/1 file"),
    ):
        bad = dict(spec, **{key: value})
        (d / "policy.json").write_text(json.dumps(bad))
        with pytest.raises(PortableFormatError, match=message):
            load_portable(d)
    bad = dict(spec, policy_kwargs=dict(spec["policy_kwargs"], activation_fn={"torch.nn": "functional"}))
    (d / "policy.json").write_text(json.dumps(bad))
    with pytest.raises(PortableFormatError, match=r"not a torch\.nn module"):
        load_portable(d)


def test_damaged_files_give_readable_errors(tmp_path):
    d = _portable(tmp_path)
    raw = (d / "policy.pt").read_bytes()
    (d / "policy.pt").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(PolicyLoadError, match="could not load the weights"):
        load_policy(d)
    (d / "policy.json").write_text("{not json")
    with pytest.raises(PolicyLoadError, match="could not read"):
        load_policy(d)


def test_the_shipped_policy_needs_no_pickle():
    from agents.policy import shipped_policy_path

    d = shipped_policy_path()
    assert not list(d.glob("*.zip")) and not list(d.glob("*.pkl"))
    network, spec = load_portable(d)  # torch.load(weights_only=True): tensors only
    assert spec["flying"]["residual"] and network.observation_space.shape == (18,)
