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


def test_the_shipped_policy_beats_both_cascades_at_high_speed():
    """A short check of the card's claim (the full table is the model card's): at 2.0 m/s the
    policy flies without crashing, is PIV-ready at least 3x as often as the paper's cascade (the
    competition's target there) and more often than the tuned cascade, on seeds the card does
    not use. (Its throttle std on these 60 s windows is 2.6x the paper's cascade's: the card's
    caveat.)"""
    from baselines import tuned_cascade
    from delfly_gym.evaluation import competition_checks

    kw = {"wind_speeds_mps": [2.0], "episodes": 3, "duration_s": 60.0, "progress": False, "seed": 77}
    base = evaluate(CascadeController, name="paper cascade", **kw)
    tuned = evaluate(tuned_cascade, name="tuned cascade", **kw).summaries()[0]
    policy = evaluate(load_shipped_policy, name="policy", **kw)
    check = competition_checks(policy, base)[2.0]
    assert check["crashes"] and check["piv_ready"] and policy.summaries()[0]["crashes"] == 0
    assert policy.summaries()[0]["piv_ready_share"] > tuned["piv_ready_share"]


def test_the_stored_nominal_evaluation_has_the_policy_ahead_of_both_cascades_everywhere():
    from delfly_gym.evaluation import beats_the_paper

    d = shipped_policy_path()
    paper, tuned, policy = (Evaluation.from_json(e) for e in json.loads((d / "evaluation.json").read_text()))
    assert beats_the_paper(policy, paper)
    for t, p in zip(tuned.summaries(), policy.summaries(), strict=True):
        assert p["piv_ready_share"] > t["piv_ready_share"] and p["crashes"] == 0, p["wind_speed_mps"]


def test_the_stored_randomised_evaluation_crashes_no_more_than_the_cascades():
    """On domain-randomised airframes (the card's second table) the policy is ahead of both
    cascades at every speed, crashes no more often than the tuned cascade it corrects at any,
    and no more often than the paper's controller over all speeds (on the 0.3 plant it loses
    one 0.8 m/s airframe at 110 s that the paper's controller keeps, and the tuned cascade
    loses too: the card)."""
    d = shipped_policy_path()
    paper, tuned, policy = (Evaluation.from_json(e) for e in json.loads((d / "evaluation_randomized.json").read_text()))
    assert policy.settings["env_kwargs"] == {"domain_randomization": 1.0}
    for a, t, p in zip(paper.summaries(), tuned.summaries(), policy.summaries(), strict=True):
        assert p["crashes"] <= t["crashes"], p["wind_speed_mps"]
        assert p["piv_ready_share"] > max(a["piv_ready_share"], t["piv_ready_share"]), p["wind_speed_mps"]
    assert sum(p["crashes"] for p in policy.summaries()) <= sum(a["crashes"] for a in paper.summaries())


def test_the_model_cards_robustness_table_counts_the_flights_that_stayed_in_the_section():
    from dataclasses import replace

    from agents.model_card import STRESS_CONDITIONS, stress_table
    from baselines import CascadeController
    from delfly_gym.evaluation import Evaluation, evaluate

    assert [c[0] for c in STRESS_CONDITIONS] == [
        "tracking outage 2 s",
        "tracking outage 5 s",
        "sensor noise x3",
        "turbulence x2",
        "link latency x2",
    ]
    ev = evaluate(CascadeController, wind_speeds_mps=[1.2], episodes=2, settle_s=1.0, duration_s=2.0, progress=False)
    crashed = Evaluation.from_json(ev.to_json())
    crashed.name = "other"
    crashed.speeds[0].scores[1] = replace(crashed.speeds[0].scores[1], crashed=True, piv_ready_share=0.25)
    text = stress_table({"tracking outage 5 s": [ev, crashed]})
    share = 100 * ev.summaries()[0]["piv_ready_share"]
    other = 100 * crashed.summaries()[0]["piv_ready_share"]
    expected = f"| tracking outage 5 s | 1.2 | {share:.1f} / {other:.1f} | 2/2 / 1/2 |"
    assert expected in text.splitlines(), text
