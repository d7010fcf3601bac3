import json

import pytest

from delfly_gym import calibration
from delfly_gym.plant.aero import FITTED_PARAMS_PATH, AeroParams
from delfly_gym.plant.fit import fit


@pytest.fixture(scope="module")
def rows():
    return calibration.calibration_table()


def test_every_calibration_figure_is_within_tolerance(rows):
    failed = [r for r in rows if not r.passed]
    assert not failed, calibration.format_table(failed)


def test_table_covers_the_issue(rows):
    quantities = {(r.quantity.split(" [")[0], r.wind_speed_mps) for r in rows}
    for v in (0.8, 1.2, 2.0, 2.4):
        assert ("trim pitch", v) in quantities
        assert ("rocking pitch amplitude", v) in quantities
    for v in (0.8, 1.2, 2.5):
        assert ("trim throttle", v) in quantities
        assert sum(1 for q in quantities if q[1] == v and q[0].startswith("dF_")) == 4


def test_shipped_parameters_are_what_the_fit_produces():
    fitted, residuals = fit()
    shipped = json.loads(FITTED_PARAMS_PATH.read_text())["params"]
    for name, value in shipped.items():
        assert getattr(fitted, name) == pytest.approx(value, rel=1e-3, abs=1e-9), name
    assert AeroParams.fitted().normal_speed_knee_mps == pytest.approx(shipped["normal_speed_knee_mps"])


def test_cli_json(capsys):
    code = calibration.main(["--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert {"quantity", "simulated", "paper", "passed"} <= set(out[0])
