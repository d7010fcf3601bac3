"""rl-zoo3 trains on the env with the project's hyperparameter files, and its models are scored
by the project's evaluation (normalisation found in rl-zoo3's layout)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents import load_policy
from agents.policy import SB3Policy
from agents.training import HYPERPARAMS_DIR
from delfly_gym.evaluation import evaluate

pytest.importorskip("rl_zoo3")  # the [test] and [zoo] extras install it

ENV = "DelFly-PositionHold-v0"


@pytest.mark.parametrize(
    ("algo", "hyperparams"),
    [("ppo", ["n_envs:2", "n_steps:128", "batch_size:128"]), ("sac", ["n_envs:2", "learning_starts:100"])],
)
def test_rl_zoo3_trains_with_the_hyperparameter_files_and_its_model_flies(tmp_path, algo, hyperparams):
    command = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        algo,
        "--env",
        ENV,
        "--gym-packages",
        "delfly_gym",
        "-conf",
        str(HYPERPARAMS_DIR / f"{algo}.yml"),
        "-n",
        "512",
        "--hyperparams",
        *hyperparams,
        "-f",
        str(tmp_path),
        "--seed",
        "0",
        "--eval-freq",
        "-1",
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    run = tmp_path / algo / f"{ENV}_1"
    model = run / f"{ENV}.zip"
    assert model.is_file() and (run / ENV / "vecnormalize.pkl").is_file()  # normalize: true in the file
    policy = load_policy(model)
    assert isinstance(policy, SB3Policy) and policy.obs_mean is not None  # found in rl-zoo3's folder
    assert policy.model.__class__.__name__ == algo.upper()
    import shutil

    best = shutil.copy(model, run / "best_model.zip")  # rl-zoo3's evaluation writes this one beside
    np.testing.assert_array_equal(load_policy(best).obs_mean, policy.obs_mean)
    ev = evaluate(
        lambda env: load_policy(model), wind_speeds_mps=[1.2], episodes=2, settle_s=1.0, duration_s=2.0, progress=False
    )
    (summary,) = ev.summaries()
    assert summary["episodes"] == 2 and 0.0 <= summary["piv_ready_share"] <= 1.0


def test_the_hyperparameter_files_are_keyed_by_the_env_id():
    import yaml

    for algo in ("ppo", "sac", "td3"):
        data = yaml.safe_load((HYPERPARAMS_DIR / f"{algo}.yml").read_text())
        assert list(data) == [ENV] and Path(HYPERPARAMS_DIR / f"{algo}.yml").is_file()
