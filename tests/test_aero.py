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


def test_the_pitch_rockings_phase_against_the_roll_rocking():
    """``rock_pitch_phase_rad`` delays the pitch harmonic's fundamental (``r_m X_T sin(phi +
    delta_m)``) and leaves the roll harmonic (``r_l X_T sin phi``) and the second harmonic as they
    are; at 0 it is the model of before, entry for entry."""
    f = 14.0
    thrust = flapping_thrust(0.0, f, A)
    late = dataclasses.replace(AP, rock_pitch_phase_rad=-math.pi / 2)
    lat = late.to_array()
    assert len(lat) == len(A) and lat[-2:] == pytest.approx([0.0, -1.0], abs=1e-15)
    for phase in (0.0, 0.7, 2.0, 4.5):
        base = np.array(aero_wrench(0, 0, 0, 0, 0, 0, f, 0.0, 0.0, 0.0, 0.0, A))
        now = np.array(aero_wrench(0, 0, 0, 0, 0, 0, f, phase, 0.0, 0.0, 1.0, A))
        shifted = np.array(aero_wrench(0, 0, 0, 0, 0, 0, f, phase, 0.0, 0.0, 1.0, lat))
        second = AP.rock_second_harmonic * math.sin(2 * phase)
        # sin(phase - pi / 2) = -cos(phase)
        assert now[4] - base[4] == pytest.approx(thrust * AP.rock_pitch_arm_m * (math.sin(phase) + second), abs=1e-15)
        assert shifted[4] - base[4] == pytest.approx(
            thrust * AP.rock_pitch_arm_m * (-math.cos(phase) + second), abs=1e-15
        )
        assert shifted[3] == now[3] and shifted[0] == now[0] and shifted[2] == now[2]
    for bad in (4.0, math.nan):
        with pytest.raises(ValueError, match="rock_pitch_phase_rad"):
            dataclasses.replace(AP, rock_pitch_phase_rad=bad)


@pytest.mark.parametrize("phase_deg", [0.0, -90.0])
def test_rocking_in_phase_rectifies_into_a_yaw_moment(phase_deg):
    """Euler's equation ``I_zz r' = (I_xx - I_yy) p q + N``: roll and pitch rocking in phase leave a
    mean yaw moment ``(I_xx - I_yy) mean(p q)`` on the fuselage, which the rudder's trim must carry;
    in quadrature (the pitch rocking 90 deg late) it averages out. Measured on the plant flying
    its trim open loop for 3 s (the attitude loop holding pitch and heading)."""
    from delfly_gym.plant.simulator import PlantConfig, TunnelSimulator

    aero = dataclasses.replace(AP, rock_pitch_phase_rad=math.radians(phase_deg))
    cfg = PlantConfig(
        wind_speed_mps=0.8,
        control_rate_hz=120.0,
        physics_substeps=4,
        aero=aero,
        turbulence_intensity=0.0,
        sensor_noise=0.0,
    )
    sim = TunnelSimulator(cfg)
    sim.reset_vehicle(0, np.random.default_rng(0), exact_trim=True)
    trim = sim.trims[0]
    rates = []
    for k in range(120 * 4):
        sim.set_commands(0, trim.pitch_rad, 0.0, trim.throttle_pct)
        sim.step()
        if k >= 120:
            rates.append(sim.body_rates_rad_s()[0].copy())
    p, q = np.array(rates)[:, 0], np.array(rates)[:, 1]
    ixx, iyy, _ = cfg.airframe.inertia_kgm2
    moment = (ixx - iyy) * float(np.mean(p * q))
    rocking = 0.5 * np.std(p) * np.std(q) * 2 * abs(ixx - iyy)  # the product's amplitude scale
    assert rocking > 3e-4  # the rocking itself is there either way
    if phase_deg == 0.0:
        assert moment < -0.8 * rocking  # nearly the whole product (-6.4e-4 N m with the shipped rocking)
    else:
        assert abs(moment) < 0.15 * rocking
