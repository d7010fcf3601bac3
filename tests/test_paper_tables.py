import numpy as np
import pytest

from baselines import clamped_model, paper_gains
from delfly_gym.paper import PAPER


@pytest.mark.parametrize("v", [0.8, 1.2, 2.5])
def test_clamped_model_reproduces_the_table_at_tabulated_speeds(v):
    m = clamped_model(v)
    d = PAPER.force_derivatives[v]
    np.testing.assert_allclose(m.a_matrix, [[d[0], d[1]], [d[2], d[3]]])
    assert m.pitch0_deg == PAPER.clamped_trim_pitch_deg[v]
    assert m.throttle0_pct == PAPER.clamped_trim_throttle_pct[v]


def test_feedforward_inverts_the_force_model():
    m = clamped_model(1.2)
    theta, thr = m.feedforward(0.3, -0.2, 23.0)
    df = m.a_matrix @ [theta - m.pitch0_deg, thr - m.throttle0_pct]  # mN
    np.testing.assert_allclose(df, [23.0 * 0.3, 23.0 * -0.2], atol=1e-9)
    # hand-computed at 1.2 m/s: A = [[-2.8, 2.4], [0.8, 3.4]], det = -11.44
    a_inv = np.array([[3.4, -2.4], [-0.8, -2.8]]) / -11.44
    np.testing.assert_allclose([theta - 47.2, thr - 78.0], 23.0 * a_inv @ [0.3, -0.2], atol=1e-9)


def test_interpolation_between_and_beyond_the_table():
    mid = clamped_model(1.85)
    assert mid.pitch0_deg == pytest.approx((47.2 + 30.5) / 2)
    assert clamped_model(0.4).pitch0_deg == 65.9 and clamped_model(4.0).pitch0_deg == 30.5


def test_gain_columns():
    assert paper_gains(0.8).k_py == 6 and paper_gains(0.8).k_iv == 2
    assert paper_gains(1.2).k_py == 4.8 and paper_gains(1.2).k_dy == 1.2
    high = paper_gains(2.4)
    assert high.k_dy == 3 and high.k_pv == 0.3 and high.k_if == 0.3 and high.gamma == 2.5
