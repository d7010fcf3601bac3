import dataclasses
import math

import numpy as np
import pytest

from delfly_gym.plant.aero import AeroParams, aero_wrench, flapping_thrust, longitudinal_forces
from delfly_gym.plant.drive import DriveParams
from delfly_gym.plant.trim import GRAVITY_MPS2, force_derivatives, solve_trim

AP = AeroParams.fitted()
A = AP.to_array()


def test_hover_in_still_air_is_pure_thrust():
    f = 14.0
    fx, fy, fz, mx, my, mz = aero_wrench(0, 0, 0, 0, 0, 0, f, 0.0, 0.0, 0.0, 0.0, A)
    expected = AP.thrust_f2_n_per_hz2 * f * f + AP.thrust_f1_n_per_hz * f
    assert fx == pytest.approx(expected, rel=1e-12)
    assert fy == 0.0 and fz == 0.0
    assert mx == pytest.approx(AP.roll_moment_bias_nm)
    assert my == pytest.approx(AP.pitch_offset_nm)


def test_cross_flow_gives_the_saturating_normal_force():
    f, w = 12.0, 1.0
    _, _, fz, _, _, _ = aero_wrench(0, 0, w, 0, 0, 0, f, 0.0, 0.0, 0.0, 0.0, A)
    n = AP.normal_flap_n_per_hz_mps * f + AP.normal_speed_max_n_per_mps * (
        1 - math.exp(-((1.0 / AP.normal_speed_knee_mps) ** AP.normal_speed_exponent))
    )
    assert fz == pytest.approx(-n * w * (1 - AP.normal_aoa_saturation), rel=1e-12)  # alpha = 90 deg


def test_elevator_moment_in_the_tail_flow():
    u, f, de = 1.0, 12.0, 0.1
    _, _, _, _, my0, _ = aero_wrench(u, 0, 0, 0, 0, 0, f, 0.0, 0.0, 0.0, 0.0, A)
    _, _, _, _, my1, _ = aero_wrench(u, 0, 0, 0, 0, 0, f, 0.0, de, 0.0, 0.0, A)
    v_tail = u + AP.tail_induced_mps_per_hz * f
    assert my1 - my0 == pytest.approx(AP.pitch_elevator_nm_per_mps2_rad * v_tail**2 * de, rel=1e-12)


def test_rates_are_damped_and_sideslip_is_stable():
    args = (1.0, 0.0, 0.3)
    base = np.array(aero_wrench(*args, 0, 0, 0, 12.0, 0.0, 0.0, 0.0, 0.0, A))
    for i, axis in ((3, 0), (4, 1), (5, 2)):
        rates = [0.0, 0.0, 0.0]
        rates[axis] = 1.0
        w = np.array(aero_wrench(*args, *rates, 12.0, 0.0, 0.0, 0.0, 0.0, A))
        assert w[i] < base[i]  # damping opposes the rate
    side = np.array(aero_wrench(1.0, 0.2, 0.3, 0, 0, 0, 12.0, 0.0, 0.0, 0.0, 0.0, A))
    assert side[1] < 0.0  # side force opposes sideslip
    assert side[3] < base[3]  # dihedral: sideslip rolls away from it
    assert side[5] > base[5]  # fin: nose into the relative wind


def test_rocking_averages_out_over_a_cycle():
    phases = np.linspace(0, 2 * math.pi, 400, endpoint=False)
    w = np.array([aero_wrench(1.0, 0.0, 0.5, 0, 0, 0, 12.0, p, 0.0, 0.0, 1.0, A) for p in phases]).mean(axis=0)
    mean = np.array(aero_wrench(1.0, 0.0, 0.5, 0, 0, 0, 12.0, 0.0, 0.0, 0.0, 0.0, A))
    np.testing.assert_allclose(w, mean, atol=1e-12)


def test_longitudinal_forces_rotate_the_body_forces_into_the_tunnel():
    v, th, f = 1.2, math.radians(50), 13.0
    fx, _, fz, _, _, _ = aero_wrench(v * math.cos(th), 0, v * math.sin(th), 0, 0, 0, f, 0.0, 0.0, 0.0, 0.0, A)
    ff, fl = longitudinal_forces(v, th, f, A)
    assert ff == pytest.approx(fx * math.cos(th) + fz * math.sin(th), rel=1e-12)
    assert fl == pytest.approx(fx * math.sin(th) - fz * math.cos(th), rel=1e-12)


def test_trim_is_an_equilibrium_and_derivatives_match_finite_differences():
    drive = DriveParams()
    tr = solve_trim(1.2, A, 0.023, 3.7, drive)
    ff, fl = longitudinal_forces(1.2, tr.pitch_rad, tr.flap_hz, A)
    assert ff == pytest.approx(0.0, abs=1e-9)
    assert fl == pytest.approx(0.023 * GRAVITY_MPS2, abs=1e-9)
    _, _, _, _, my, _ = aero_wrench(
        1.2 * math.cos(tr.pitch_rad),
        0,
        1.2 * math.sin(tr.pitch_rad),
        0,
        0,
        0,
        tr.flap_hz,
        0.0,
        tr.elevator_rad,
        0.0,
        0.0,
        A,
    )
    assert my == pytest.approx(0.0, abs=1e-12)
    d = force_derivatives(tr, A, drive)
    # one-sided differences with a smaller step agree with the central ones
    h = 1e-4
    ffp, flp = longitudinal_forces(1.2, tr.pitch_rad + math.radians(h), tr.flap_hz, A)
    assert (ffp - ff) / h * 1e3 == pytest.approx(d[0], rel=1e-2)
    assert (flp - fl) / h * 1e3 == pytest.approx(d[2], rel=1e-2)
    df = drive.gain_hz_per_pct_v * 3.7 * h
    ffq, flq = longitudinal_forces(1.2, tr.pitch_rad, tr.flap_hz + df, A)
    assert (ffq - ff) / h * 1e3 == pytest.approx(d[1], rel=1e-2)
    assert (flq - fl) / h * 1e3 == pytest.approx(d[3], rel=1e-2)


def test_thrust_falls_with_inflow_and_never_goes_negative():
    assert flapping_thrust(2.0, 12.0, A) < flapping_thrust(0.0, 12.0, A)
    assert flapping_thrust(50.0, 1.0, A) == 0.0


def test_parameters_keep_their_physical_sign():
    with pytest.raises(ValueError, match="normal_flap_n_per_hz_mps"):
        dataclasses.replace(AP, normal_flap_n_per_hz_mps=-1e-3)
    with pytest.raises(ValueError, match="normal_aoa_saturation"):
        dataclasses.replace(AP, normal_aoa_saturation=1.2)
