"""The calibrated tunnel: the paper's controller with every disturbance on reproduces the
paper's steady-state table (10 episodes of 120 s per speed after 30 s settling)."""

import pytest

from baselines import CascadeController
from delfly_gym.evaluation import PAPER_SPEEDS_MPS, calibration_checks, evaluate
from delfly_gym.plant.simulator import PlantConfig
from delfly_gym.plant.turbulence import TUNNEL_TURBULENCE_INTENSITY, tunnel_turbulence_intensity


def test_calibrated_turbulence_table_is_the_default():
    for v, ti in TUNNEL_TURBULENCE_INTENSITY:
        assert PlantConfig(wind_speed_mps=v).turbulence_intensity == ti
    assert tunnel_turbulence_intensity(1.6) == pytest.approx(0.5 * (0.010 + 0.025))
    assert tunnel_turbulence_intensity(0.4) == TUNNEL_TURBULENCE_INTENSITY[0][1]
    assert PlantConfig(wind_speed_mps=1.2, turbulence_intensity=0.05).turbulence_intensity == 0.05


def test_baseline_reproduces_the_paper_steady_state_table():
    ev = evaluate(CascadeController, wind_speeds_mps=PAPER_SPEEDS_MPS, episodes=10, workers=1, progress=False)
    failures = {}
    for s in ev.summaries():
        checks = calibration_checks(s)
        if not all(checks.values()):
            failures[s["wind_speed_mps"]] = (checks, s["rms_mm"], s["piv_ready_share"], s["attitude_mean_deg"])
    assert not failures, failures
