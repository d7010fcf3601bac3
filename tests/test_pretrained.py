"""The shipped pretrained policy: it loads, flies the plain env, and its model card reports
the evaluation stored beside it."""

import json

import gymnasium as gym
import numpy as np
import pytest

from agents import (
    SHIPPED_POLICY,
    PolicyLoadError,
    ResidualPolicy,
    load_shipped_policy,
    shipped_policies,
    shipped_policy_path,
)
from agents.evaluate import controller_factory
from baselines import CascadeController
from delfly_gym import ENV_ID
from delfly_gym.evaluation import Evaluation, evaluate, fly_episode, format_comparison


def test_the_shipped_policy_is_there_with_its_card():
    assert SHIPPED_POLICY in shipped_policies()
    d = shipped_policy_path()
    for name in ("policy.json", "policy.pt", "config.json", "MODEL_CARD.md", "evaluation.json"):
        assert (d / name).exists(), name
    info = json.loads((d / "config.json").read_text())
    assert info["command"].startswith("python train.py") and info["wall_clock_s"]
    with pytest.raises(PolicyLoadError, match="no shipped policy"):
        shipped_policy_path("no-such-policy")


def test_the_card_reports_the_stored_evaluation():
    """The card's tables are the measured ones (regenerated from evaluation.json here)."""
    d = shipped_policy_path()
    card = (d / "MODEL_CARD.md").read_text()
    stored = [Evaluation.from_json(e) for e in json.loads((d / "evaluation.json").read_text())]
    assert [e.name for e in stored] == ["paper cascade", "tuned cascade", SHIPPED_POLICY]
    assert format_comparison(stored) in card
    for e in stored:
        for s in e.summaries():
            assert f"| {s['wind_speed_mps']:.1f} | {e.name} | {100 * s['piv_ready_share']:.1f} |" in card


def test_the_shipped_policy_flies_the_plain_env():
    env = gym.make(ENV_ID, wind_speed_mps=2.0, episode_duration_s=20.0)
    policy = load_shipped_policy(env)
    assert isinstance(policy, ResidualPolicy)
    rec = fly_episode(env, policy, seed=123, settle_s=5.0)
    assert not rec.terminated and len(rec.time_s) == 600
    assert np.all(np.isfinite(rec.error_m))
    name, factory = controller_factory("policy")
    assert name == f"{SHIPPED_POLICY} (shipped)" and factory(env) is not None
    env.close()


def test_the_shipped_policy_beats_the_baseline_at_high_speed():
    """A short check of the card's claim (the full table is the model card's): at 2.0 m/s the
    policy, trained on an earlier plant, still flies without crashing and is PIV-ready at least
    three times as often as the paper's cascade (9.7 % against 1.8 % on these seeds)."""
    kw = {"wind_speeds_mps": [2.0], "episodes": 2, "duration_s": 60.0, "progress": False, "seed": 77}
    base = evaluate(CascadeController, name="paper cascade", **kw).summaries()[0]
    policy = evaluate(load_shipped_policy, name="policy", **kw).summaries()[0]
    assert policy["crashes"] == 0
    assert policy["piv_ready_share"] >= 3 * base["piv_ready_share"]
    assert policy["piv_ready_share"] > 0.06
