"""The tuned classical reference: the search space, the shipped gains, the tuner."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest

from baselines import CascadeController, paper_gains, tuned_cascade, tuned_gains
from baselines.tuning import TUNED_FIELDS, gains_from_vector, tune
from delfly_gym import ENV_ID


def test_search_vector_maps_onto_gains():
    ref = paper_gains(0.8)  # k_pv = k_pf = 0 at low speed
    g = gains_from_vector(np.zeros(len(TUNED_FIELDS)), ref)
    assert g == ref
    x = np.zeros(len(TUNED_FIELDS))
    x[TUNED_FIELDS.index("k_py")] = math.log(2.0)
    x[TUNED_FIELDS.index("k_pv")] = 0.4
    x[TUNED_FIELDS.index("k_pf")] = -0.4
    g = gains_from_vector(x, ref)
    assert g.k_py == pytest.approx(2 * ref.k_py) and g.k_pv == pytest.approx(0.4) and g.k_pf == 0.0


def test_tuned_gains_follow_the_speed_split(tmp_path):
    data = {"speeds": {}}
    for v, k in ((0.8, 1.0), (1.2, 2.0), (2.0, 3.0), (2.4, 4.0)):
        g = paper_gains(v).__dict__ | {"k_px": k}
        data["speeds"][str(v)] = {"gains": g}
    path = tmp_path / "tuned.json"
    path.write_text(json.dumps(data))
    assert [tuned_gains(v, path).k_px for v in (0.5, 0.9, 1.0, 1.5, 1.7, 2.1, 2.3, 3.0)] == [1, 1, 2, 2, 3, 3, 4, 4]


def test_shipped_tuned_gains_and_factory():
    for v in (0.8, 1.2, 2.0, 2.4):
        g = tuned_gains(v)
        assert all(getattr(g, f) >= 0 for f in TUNED_FIELDS)
    env = gym.make(ENV_ID, wind_speed_mps=2.0)
    c = tuned_cascade(env)
    assert isinstance(c, CascadeController) and c.gains == tuned_gains(2.0)
    obs, _ = env.reset(seed=0)
    assert env.action_space.contains(c.predict(obs)[0])


def test_tuner_never_returns_worse_than_the_paper():
    r = tune(1.2, budget=2, episodes=1, duration_s=3.0, progress=False)
    assert r["objective"] >= r["paper_objective"]
    assert r["evaluations"] == 3
    assert set(r["gains"]) == set(TUNED_FIELDS)


def test_the_objective_pools_randomised_episodes_and_charges_throttle_over_its_limit():
    from baselines.paper_tables import paper_gains
    from baselines.tuning import flight_figures, objective

    g = paper_gains(1.2)
    score, throttle = flight_figures(g, 1.2, 1, 3.0)
    import functools

    from delfly_gym.evaluation import evaluate

    # the randomised episode: the next seed, on a randomised airframe, pooled with the nominal one
    dr = evaluate(
        functools.partial(CascadeController, gains=g),
        wind_speeds_mps=[1.2],
        episodes=1,
        seed=10_001,
        duration_s=3.0,
        env_kwargs={"domain_randomization": 1.0},
        progress=False,
    ).summaries()[0]
    both_score, both_throttle = flight_figures(g, 1.2, 1, 3.0, randomized_episodes=1)
    assert both_score == pytest.approx((score + dr["piv_ready_share"] - 0.5 * dr["crashes"]) / 2)
    assert both_throttle == pytest.approx((throttle + dr["throttle_std_pct"]) / 2)
    assert objective(g, 1.2, 1, 3.0, throttle_limit_pct=2 * throttle) == pytest.approx(score)
    assert objective(g, 1.2, 1, 3.0, throttle_limit_pct=throttle / 2) == pytest.approx(score - 1.0)
    r = tune(1.2, budget=2, episodes=1, duration_s=3.0, progress=False, randomized_episodes=1)
    assert r["throttle_std_limit_pct"] == pytest.approx(1.5 * r["paper_throttle_std_pct"])
    assert r["improvements"][0] == [0, round(r["paper_objective"], 4)]
