import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

from delfly_gym import DISTURBANCES_OFF, ENV_ID
from delfly_gym.plant.battery import BatteryParams, battery_step, open_circuit_voltage
from delfly_gym.plant.dynamics import S_FLAP_HZ, S_SOC, S_VOLT
from delfly_gym.plant.simulator import PlantConfig, TunnelSimulator

# AhrsParams arguments that switch off its random errors (the slow ones, gyro bias and noise)
QUIET_AHRS = {
    "roll_error_std_rad": 0.0,
    "pitch_error_std_rad": 0.0,
    "heading_error_std_rad": 0.0,
    "gyro_bias_std_rad_s": 0.0,
    "gyro_noise_std_rad_s": 0.0,
}


@pytest.mark.parametrize("wind_speed_mps", [0.8, 1.2, 2.0, 2.4])
def test_open_loop_trim_hold_with_disturbances_off(wind_speed_mps):
    env = gym.make(ENV_ID, wind_speed_mps=wind_speed_mps, **DISTURBANCES_OFF).unwrapped
    env.reset(seed=0, options={"exact_trim": True})
    action = env.trim_action()
    for _ in range(150):  # 5 s
        _, _, terminated, truncated, info = env.step(action)
        assert not terminated
    assert np.linalg.norm(info["velocity_mps"]) < 0.003  # below a few mm/s
    assert np.linalg.norm(info["position_error_m"]) < 0.01


def test_battery_sags_over_a_three_minute_flight_and_the_flap_frequency_with_it():
    off = {k: v for k, v in DISTURBANCES_OFF.items() if k != "battery"}
    sim = TunnelSimulator(PlantConfig(wind_speed_mps=1.2, **off))
    rng = np.random.default_rng(0)
    sim.reset_vehicle(0, rng, exact_trim=True)  # then a constant throttle, as an open loop
    volts, freqs = [], []
    for k in range(180 * 30):
        sim.step()
        if k % 30 == 29:
            volts.append(sim.state[0, S_VOLT])
            freqs.append(sim.state[0, S_FLAP_HZ])
    assert volts[-1] < volts[0] - 0.08
    assert freqs[-1] < freqs[0] - 0.3
    assert np.all(np.diff(volts) < 0.0)  # monotone sag
    assert np.all(np.diff(freqs) < 1e-9)


def test_battery_model_hand_computed():
    p = BatteryParams()
    dt, i = 1.0, 0.4
    soc, v1, v = battery_step(0.8, 0.0, i, dt, p.capacity_mah, p.r0_ohm, p.r1_ohm, p.c1_f)
    assert soc == pytest.approx(0.8 - i * dt / (180 * 3.6))
    assert v1 == pytest.approx(p.r1_ohm * i * (1 - math.exp(-dt / (p.r1_ohm * p.c1_f))))
    assert v == pytest.approx(open_circuit_voltage(soc) - v1 - p.r0_ohm * i)
    assert open_circuit_voltage(1.0) == pytest.approx(4.20)
    assert open_circuit_voltage(0.0) == pytest.approx(3.27)


def test_compiled_and_python_stepping_agree_bit_for_bit():
    sims = [TunnelSimulator(PlantConfig(wind_speed_mps=1.2)) for _ in range(2)]
    for sim, compiled in zip(sims, (True, False), strict=True):
        rng = np.random.default_rng(5)
        sim.reset_vehicle(0, rng)
        for _ in range(20):
            sim.step(compiled=compiled)
    np.testing.assert_array_equal(sims[0].data.qpos, sims[1].data.qpos)
    np.testing.assert_array_equal(sims[0].state, sims[1].state)


def test_the_compiled_period_skips_mujocos_profiler_and_puts_it_back():
    """The compiled period steps with MuJoCo's profiler callback switched off (its timers count
    none of the substeps) and leaves the callback as it found it: other models keep timing."""
    import ctypes

    import mujoco

    from delfly_gym.plant import dynamics

    if not (dynamics.HAVE_COMPILED_STEP and dynamics._MJCB_TIME_ADDR):
        pytest.skip("MuJoCo's library does not export mjcb_time here")
    slot = ctypes.c_void_p.from_address(dynamics._MJCB_TIME_ADDR)
    callback = slot.value
    assert callback  # importing mujoco installs it
    sim = TunnelSimulator(PlantConfig(wind_speed_mps=1.2))
    sim.reset_vehicle(0, np.random.default_rng(0))
    step_timer = sim.data.timer[mujoco.mjtTimer.mjTIMER_STEP]  # MuJoCo counts calls either way
    for _ in range(5):
        sim.step()
    assert slot.value == callback
    assert step_timer.number == 5 * sim.config.physics_substeps and step_timer.duration == 0.0  # untimed
    sim.step(compiled=False)  # Python's mujoco.mj_step: timed as usual
    assert step_timer.duration > 0.0
    other = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    data = mujoco.MjData(other)
    mujoco.mj_step(other, data, nstep=3)
    assert data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration > 0.0


def test_physics_rate_must_resolve_the_flapping():
    with pytest.raises(ValueError, match="physics_substeps"):
        PlantConfig(control_rate_hz=30.0, physics_substeps=4)
    PlantConfig(control_rate_hz=30.0, physics_substeps=11)  # 330 Hz >= 16 x 20 Hz


def test_disturbance_switches_are_effective():
    sim = TunnelSimulator(PlantConfig(**DISTURBANCES_OFF))
    rng = np.random.default_rng(0)
    sim.reset_vehicle(0, rng, exact_trim=True)
    f0, soc0 = sim.state[0, S_FLAP_HZ], sim.state[0, S_SOC]
    for _ in range(30):
        sim.step()
    assert sim.state[0, S_FLAP_HZ] == pytest.approx(f0, abs=1e-12)
    assert sim.state[0, S_SOC] == soc0  # battery off


def test_open_circuit_voltage_equals_numpy_interp_bit_for_bit():
    from delfly_gym.plant.battery import OCV_SOC, OCV_VOLT, open_circuit_voltage

    socs = np.concatenate([np.linspace(-0.1, 1.1, 20001), OCV_SOC, np.random.default_rng(0).uniform(0, 1, 10000)])
    ours = np.array([open_circuit_voltage(s) for s in socs])
    np.testing.assert_array_equal(ours, np.interp(np.clip(socs, 0.0, 1.0), OCV_SOC, OCV_VOLT))


def test_reset_state_from_its_drawn_numbers():
    """A reset takes four words from the generator to seed the vehicle's stream, then draws
    five uniforms and N_RESET_NORMALS normals from that stream; the turbulence filters start at
    the stationary draw of turbulence.stationary_turbulence_state and the attitude firmware at
    attitude.initial_attitude_state, the position offsets uniform in +-0.05 m."""
    import copy

    from delfly_gym.plant.attitude import N_ATT_STATE, initial_attitude_state
    from delfly_gym.plant.dynamics import S_ATT, S_TURB, P
    from delfly_gym.plant.simulator import N_RESET_NORMALS, N_RESET_UNIFORMS
    from delfly_gym.plant.streams import next_normal, next_uniform
    from delfly_gym.plant.turbulence import N_TURB_STATE, stationary_turbulence_state

    sim = TunnelSimulator(PlantConfig(wind_speed_mps=2.0))
    rng = np.random.default_rng(11)
    twin = copy.deepcopy(rng)
    init = sim.reset_vehicle(0, rng, position_offset_m=0.05)
    stream = twin.bit_generator.random_raw(4).reshape(1, 4)
    assert rng.random() == twin.random()  # the reset took exactly these words from the generator
    u = np.array([next_uniform(stream, 0) for _ in range(N_RESET_UNIFORMS)])
    z = np.array([next_normal(stream, 0) for _ in range(N_RESET_NORMALS)])
    np.testing.assert_array_equal(sim.stream[0], stream[0])  # the kernel goes on from here
    np.testing.assert_array_equal(init.position_m, -0.05 + 0.1 * u[:3])
    np.testing.assert_allclose(sim.position_m()[0], init.position_m, atol=1e-15)
    np.testing.assert_array_equal(init.velocity_mps, 0.02 * z[:3])
    c = sim.config
    expected = stationary_turbulence_state(
        sim.turbulence_filter(0), c.turbulence_intensity * c.wind_speed_mps, z[5 : 5 + N_TURB_STATE]
    )
    np.testing.assert_allclose(sim.state[0, S_TURB : S_TURB + N_TURB_STATE], expected, rtol=1e-14, atol=1e-18)
    trim = init.trim
    elev_cmd = (trim.elevator_rad - sim.plant[0, P["elevator_trim_rad"]]) / c.servo.limit_rad
    att = initial_attitude_state(init.attitude_rad[1], init.attitude_rad[2], elev_cmd, c.gains())
    np.testing.assert_allclose(sim.state[0, S_ATT : S_ATT + N_ATT_STATE], att, rtol=1e-14)


def test_precomputed_constants_follow_each_vehicles_lags():
    """The kernel's precomputed decay factors are the step functions' own expressions, also for
    domain-randomised vehicles whose lags differ (derive_plant after the randomisation)."""
    import math

    from delfly_gym.plant.dynamics import P

    sim = TunnelSimulator(PlantConfig(wind_speed_mps=1.2, domain_randomization=1.0), num_vehicles=3)
    for b in range(3):
        sim.reset_vehicle(b, np.random.default_rng(b))
    dt = sim.config.physics_dt_s
    assert len({float(sim.plant[b, P["servo_lag_s"]]) for b in range(3)}) == 3
    for b in range(3):
        pp = sim.plant[b]
        assert pp[P["servo_gain"]] == 1.0 - math.exp(-dt / pp[P["servo_lag_s"]])
        assert pp[P["servo_max_step_rad"]] == pp[P["servo_rate_limit_rad_s"]] * dt
        assert pp[P["motor_decay"]] == math.exp(-dt / pp[P["motor_lag_s"]])
        # the battery steps once per control period
        control_dt = sim.config.control_dt_s
        assert pp[P["battery_decay"]] == math.exp(-control_dt / (pp[P["battery_r1_ohm"]] * pp[P["battery_c1_f"]]))


def test_attitude_loop_frame_and_firmware_gains():
    """The loop runs in the Paparazzi body frame: its pitch offset is the firmware setting (the
    logs' 70 deg at 0.8 m/s and 50 deg at 1.2 m/s; 5-deg rounding of the trim pitch elsewhere),
    and firmware gains convert with prescaler x gain / 9600."""
    from delfly_gym.plant.attitude import AttitudeGains, default_pitch_offset_rad

    assert math.degrees(default_pitch_offset_rad(0.8)) == pytest.approx(70.0)
    assert math.degrees(default_pitch_offset_rad(1.2)) == pytest.approx(50.0)
    assert math.degrees(default_pitch_offset_rad(2.4)) == pytest.approx(30.0)
    g = PlantConfig(wind_speed_mps=0.8).gains()
    assert g.pitch_offset_rad == pytest.approx(math.radians(70.0)) and g.k_p_theta == 2.53
    fw = AttitudeGains.from_firmware(2024, 200, 800, 1300, 300, 60)
    assert (fw.k_p_theta, fw.k_d_theta, fw.k_i_theta) == pytest.approx((12 * 2024 / 9600, 3 * 200 / 9600, 0.25))
    assert AttitudeGains.from_array(g.to_array()) == g
    with pytest.raises(ValueError, match="psi_d"):
        AttitudeGains.from_firmware(2024, 200, 800, 1300, -1, 60)
    with pytest.raises(ValueError, match="pitch offset"):
        AttitudeGains.paper_low_speed().to_array()


def test_the_attitude_loops_integrators_start_with_the_trim_and_carry_the_steady_moments():
    """``TunnelSimulator.attitude_integrators``: at reset the pitch integrator holds the trim
    elevator command over the I gain (as after a stabilised take-off), the yaw one nothing; in
    flight they carry what the loop holds against the airframe's steady moments, within the clamp."""
    cfg = PlantConfig(wind_speed_mps=0.8, **DISTURBANCES_OFF)
    sim = TunnelSimulator(cfg)
    sim.reset_vehicle(0, np.random.default_rng(0), exact_trim=True)
    trim, gains = sim.trims[0], cfg.gains()
    pitch0, yaw0 = sim.attitude_integrators(0)
    assert yaw0 == 0.0 and 0.0 < pitch0 < gains.integrator_limit
    elevator = []
    for _ in range(60):  # 2 s at the trim: the loop's elevator command is its preloaded I term
        sim.set_commands(0, trim.pitch_rad, 0.0, trim.throttle_pct)
        sim.step()
        elevator.append(sim.surface_commands(0)[0])
    assert np.mean(elevator) == pytest.approx(gains.k_i_theta * pitch0, abs=0.01)
    pitch, yaw = sim.attitude_integrators(0)
    assert pitch == pytest.approx(pitch0, rel=0.05) and 0.0 < abs(yaw) <= gains.integrator_limit


def test_the_attitude_loop_counts_in_firmware_ticks_at_its_call_rate():
    """The firmware's reference model and integrator count in nominal 512 Hz ticks: called at
    256 Hz (the campaign's speed control) they run at half speed in real time. So a loop at 256
    Hz ticking every dt goes exactly (bit for bit) as one at 512 Hz ticking every dt / 2, and
    its reference takes twice as long to follow a step; with a reference held above the
    estimate the integrator accumulates ``4 q_err dt`` at 512 Hz and ``2 q_err dt`` at 256 Hz."""
    from delfly_gym.plant.attitude import (
        A_INT_TH,
        A_TH,
        AttitudeGains,
        attitude_step,
        initial_attitude_state,
    )

    slow = dataclasses.replace(AttitudeGains.paper_low_speed(), pitch_offset_rad=0.0)
    assert slow.call_rate_hz == 256.0  # the campaign firmware's, the default
    base = dataclasses.replace(slow, call_rate_hz=512.0)
    with pytest.raises(ValueError, match="call_rate_hz"):
        dataclasses.replace(base, call_rate_hz=0.0)
    assert AttitudeGains.from_firmware(2024, 200, 800, 1300, 300, 60, call_rate_hz=256.0).call_rate_hz == 256.0
    dt = 1.0 / 480.0
    runs = {}
    for name, g, tick in (("slow", slow, dt), ("nominal-half", base, dt / 2.0), ("nominal", base, dt)):
        s = initial_attitude_state(0.0, 0.0, 0.0, g)
        outs, refs = [], []
        for _ in range(240):  # a 0.2 rad pitch step; the estimate stays level
            outs.append(attitude_step(s, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, tick, g.to_array()))
            refs.append(s[A_TH])
        runs[name] = (np.array(outs), np.array(refs), s.copy())
    np.testing.assert_array_equal(runs["slow"][0], runs["nominal-half"][0])
    np.testing.assert_array_equal(runs["slow"][2], runs["nominal-half"][2])
    rise = {k: int(np.argmax(v[1] > 0.18)) for k, v in runs.items()}
    assert rise["slow"] == pytest.approx(2 * rise["nominal"], abs=2)
    # the integrator: with the error e = the reference's quaternion error, 4 e dt per tick at 512 Hz
    s = initial_attitude_state(0.0, 0.0, 0.0, base)
    s[A_TH] = 0.1  # a reference held 0.1 rad above the level estimate
    attitude_step(s, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, dt, base.to_array())
    assert s[A_INT_TH] == pytest.approx(4.0 * math.sin(0.05) * dt, rel=1e-9)
    s = initial_attitude_state(0.0, 0.0, 0.0, slow)
    s[A_TH] = 0.1
    attitude_step(s, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, dt, slow.to_array())
    assert s[A_INT_TH] == pytest.approx(2.0 * math.sin(0.05) * dt, rel=1e-9)


def test_the_estimate_of_the_paparazzi_frame_converts_back_to_fuselage_angles():
    """The kernel hands the observation the Paparazzi-frame estimate as fuselage Euler angles
    and the frame-p gyro rates in frame f: checked against the flight-log reader's own
    conversion (C_fus = R_y(offset) C_pprz), and in flight with every error and the rocking
    off (the estimate is of the last substep, one 2 ms physics step before the true state)."""
    from delfly_gym.flightlogs.flight import pprz_from_fuselage
    from delfly_gym.plant.dynamics import N_STATE, S_EST, S_GYRO, write_estimate

    offset = math.radians(70.0)
    fus = np.array([0.2, 1.1, 0.4])
    roll, pitch, yaw = pprz_from_fuselage(fus[None, :], offset)[0]
    state = np.zeros((1, N_STATE))
    half = [f(0.5 * a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin)]
    p_f, q_f, r_f = 0.3, -0.2, 0.5  # body rates in frame f, and the same rotation in frame p
    c, s_ = math.cos(offset), math.sin(offset)
    write_estimate(state, 0, *half, c * p_f + s_ * r_f, q_f, c * r_f - s_ * p_f, c, s_)
    np.testing.assert_allclose(state[0, S_EST : S_EST + 3], fus, atol=1e-12)
    np.testing.assert_allclose(state[0, S_GYRO : S_GYRO + 3], (p_f, q_f, r_f), atol=1e-12)

    env = gym.make(ENV_ID, wind_speed_mps=0.8, **DISTURBANCES_OFF).unwrapped
    obs, _ = env.reset(seed=0, options={"exact_trim": True})
    a = env.trim_action().copy()
    a[1] = 0.3  # a heading command: the vehicle turns and banks
    for _ in range(20):
        obs, _, _, _, info = env.step(a)
    q = env.sim.summary()[0]
    lag = np.abs(q[9:12]).max() * env.config.physics_dt_s
    np.testing.assert_allclose(obs[7:10], q[6:9], atol=2.0 * lag + 1e-6)
    assert abs(q[6]) > math.radians(1.0) and abs(q[11]) > 0.01  # it did roll and yaw


def test_board_rocking_reaches_the_ahrs_at_the_flap_frequency():
    """The board's rocking on its mount: the AHRS's Paparazzi-frame roll and heading oscillate
    at the flap frequency by mount_rocking x thrust, while the true attitude (no roll rocking
    arm) does not roll."""
    from delfly_gym.flightlogs.flight import pprz_from_fuselage
    from delfly_gym.plant.aero import AeroParams, flapping_thrust
    from delfly_gym.plant.sensors import AhrsParams

    aero = dataclasses.replace(AeroParams.fitted(), rock_roll_arm_m=0.0)
    ahrs = AhrsParams(
        **QUIET_AHRS,
        mount_rocking_roll_rad_per_n=-0.3,
        mount_rocking_yaw_rad_per_n=0.2,
    )
    off = {**DISTURBANCES_OFF, "rocking": 1.0}
    env = gym.make(
        ENV_ID, wind_speed_mps=0.8, aero=aero, ahrs=ahrs, control_rate_hz=120.0, physics_substeps=4, **off
    ).unwrapped
    env.reset(seed=0, options={"exact_trim": True})
    a = env.trim_action()
    t, est, true = [], [], []
    for _ in range(480):
        obs, _, _, _, info = env.step(a)
        t.append(info["sim_time_s"])
        est.append(obs[7:10])
        true.append(env.sim.summary()[0, 6:9])
    t, est, true = np.array(t)[120:], np.array(est, dtype=np.float64)[120:], np.array(true)[120:]
    offset = env.config.gains().pitch_offset_rad
    est_p, true_p = pprz_from_fuselage(est, offset), pprz_from_fuselage(true, offset)
    trim = env.sim.trims[0]
    f = trim.flap_hz
    thrust = flapping_thrust(0.8 * math.cos(trim.pitch_rad), f, aero.to_array())
    w = 2.0 * math.pi * f * t
    basis = np.column_stack([np.ones_like(t), t, np.sin(w), np.cos(w)])

    def amplitude(y):
        c, *_ = np.linalg.lstsq(basis, y, rcond=None)
        return math.hypot(c[2], c[3])

    assert amplitude(est_p[:, 0] - true_p[:, 0]) == pytest.approx(0.3 * thrust, rel=0.05)
    assert amplitude(est_p[:, 2] - true_p[:, 2]) == pytest.approx(0.2 * thrust, rel=0.05)
    assert amplitude(true[:, 0]) < 0.05 * 0.3 * thrust


def _fly_turning_with_heading_reset(reset: bool, bias_std_rad_s: float = 0.0):
    """A turning flight at 120 Hz control (4 substeps: the 120 Hz captures fall on the period
    starts, so the summaries hold the true heading at every capture), the link's default
    latency, no rocking; per period the true heading of frame p at its end, the AHRS heading
    error, the yaw gyro bias and the link state."""
    from delfly_gym.flightlogs.flight import pprz_from_fuselage
    from delfly_gym.plant.dynamics import S_AHRS_ERR, S_GYRO_BIAS
    from delfly_gym.plant.sensors import AhrsParams

    ahrs = AhrsParams(
        heading_reset_on_tracking=reset,
        gyro_bias_std_rad_s=bias_std_rad_s,
        gyro_bias_time_s=1e4,
        gyro_noise_std_rad_s=0.0,
    )
    off = {**DISTURBANCES_OFF, "link_latency_scale": 1.0, "sensor_noise": 1.0 if bias_std_rad_s else 0.0}
    env = gym.make(ENV_ID, wind_speed_mps=0.8, ahrs=ahrs, control_rate_hz=120.0, physics_substeps=4, **off).unwrapped
    env.reset(seed=4, options={"exact_trim": True})
    offset = env.config.gains().pitch_offset_rad
    a = env.trim_action().copy()
    a[1] = 0.5  # a heading command: the vehicle turns
    rows = []
    for _ in range(360):
        q = env.sim.summary()[0]
        rows.append((q[6:9].copy(), env.sim.state[0].copy(), env.sim.link[0].copy()))
        env.step(a)
    q = env.sim.summary()[0]
    rows.append((q[6:9].copy(), env.sim.state[0].copy(), env.sim.link[0].copy()))
    heading = pprz_from_fuselage(np.array([r[0] for r in rows]), offset)[:, 2]  # at k / 120 s
    err = np.array([r[1][S_AHRS_ERR + 2] for r in rows])
    bias = np.array([r[1][S_GYRO_BIAS + 2] for r in rows])
    link = np.array([r[2] for r in rows])
    return heading, err, bias, link


@pytest.mark.parametrize("bias_std_rad_s", [0.0, math.radians(5.0)])
def test_heading_reset_on_tracking_sets_the_ahrs_heading_to_the_packets(bias_std_rad_s):
    """AhrsParams.heading_reset_on_tracking (the 11 July firmware): right after a packet's
    arrival the AHRS heading error is the true heading at the packet's capture time less the
    true heading at its arrival (taken at the newest 120 Hz capture, no rocking here), plus the
    gyro's yaw bias integrated since; between packets the bias alone drifts it. Off, the heading
    error stays the OU process (here off: zero)."""
    from delfly_gym.plant.rotations import wrap_angle
    from delfly_gym.plant.sensors import K_ARRIVAL, K_RECEIVED, K_T, AhrsParams

    heading, err, bias, link = _fly_turning_with_heading_reset(True, bias_std_rad_s)
    dt = 1.0 / 120.0
    rate = np.abs(np.diff(np.unwrap(heading))) / dt
    assert rate[60:].mean() > 0.2  # it turns (rad/s): the latency shows in the heading
    resets = 0
    for k in range(1, len(err)):
        t_now = k * dt
        if link[k, K_RECEIVED] == link[k - 1, K_RECEIVED]:  # no packet: the bias drifts it
            if k > 1:
                assert err[k] == pytest.approx(err[k - 1] + bias[k] * dt, abs=1e-12)
            continue
        t_c, t_a = link[k, K_T], link[k, K_ARRIVAL]
        i_c = round(t_c / dt)
        i_q = math.floor(t_a / dt + 1e-6)  # the newest capture at or before the arrival
        assert abs(t_c - i_c * dt) < 1e-9 and t_c < t_a <= t_now + 1e-9
        expected = wrap_angle(heading[i_c] - heading[i_q]) + bias[k] * (t_now - i_q * dt)
        assert err[k] == pytest.approx(expected, abs=1e-9)
        # the same, as the true heading at the arrival itself (interpolated): within a capture
        h_a = np.interp(t_a, np.arange(len(heading)) * dt, np.unwrap(heading))
        assert err[k] == pytest.approx(heading[i_c] - h_a + bias[k] * (t_now - i_q * dt), abs=rate[i_q] * dt + 1e-6)
        resets += 1
    assert resets > 80  # every packet (30 Hz over 3 s, none lost)
    lag = np.abs(err[60:])
    assert lag.max() > math.radians(0.3)  # the latency's heading error, not nothing

    if bias_std_rad_s == 0.0:
        _, err_off, _, _ = _fly_turning_with_heading_reset(False)
        assert np.all(err_off == 0.0)  # off: the OU error (std 0 here), no reset
        with pytest.raises(ValueError, match="heading_reset_on_tracking must be True or False"):
            AhrsParams(heading_reset_on_tracking=1)


def test_reset_battery_is_settled_at_the_flights_current_and_initial_voltage_is_honoured():
    """A reset starts the polarisation settled (v1 = R1 i: the vehicle flies already) and, with
    initial_voltage_v, at exactly that loaded voltage."""
    from delfly_gym.plant.battery import battery_current
    from delfly_gym.plant.dynamics import S_CURRENT, S_V1

    sim = TunnelSimulator(PlantConfig(wind_speed_mps=0.8, initial_voltage_v=3.65))
    sim.reset_vehicle(0, np.random.default_rng(0), exact_trim=True)
    bp = sim.config.battery_params
    s = sim.state[0]
    i = battery_current(s[S_FLAP_HZ], s[S_VOLT], bp.avionics_power_w, bp.drive_power_w_per_hz3)
    assert s[S_CURRENT] == pytest.approx(i)
    assert s[S_V1] == pytest.approx(bp.r1_ohm * i)
    assert s[S_VOLT] == pytest.approx(3.65, abs=1e-6)
    assert s[S_VOLT] == pytest.approx(open_circuit_voltage(s[S_SOC]) - (bp.r0_ohm + bp.r1_ohm) * i, abs=1e-6)
    # the identified current at 0.8 m/s: about 1.4 A (the logs' 2-6 min flights on 180 mAh)
    assert 1.2 < i < 1.7
    with pytest.raises(ValueError, match=r"at most 3\.8"):  # a full cell gives ~3.87 V loaded at 0.8 m/s
        TunnelSimulator(PlantConfig(wind_speed_mps=0.8, initial_voltage_v=4.0))
    with pytest.raises(ValueError, match="battery=True"):
        PlantConfig(initial_voltage_v=3.7, battery=False)


def test_first_observation_is_the_kernels_estimate():
    """The observation at reset is written as every later one (the Paparazzi-frame estimate
    with its errors, as fuselage angles): with the rocking off it moves at the first step no
    more than the vehicle does (the frame mix-up it replaced jumped 5-8 deg in roll and yaw)."""
    env = gym.make(ENV_ID, wind_speed_mps=0.8, rocking=0.0).unwrapped
    for seed in range(3):
        obs0, _ = env.reset(seed=seed, options={"exact_trim": True})
        obs1, *_ = env.step(env.trim_action())
        assert np.max(np.abs(np.degrees(obs1[7:10] - obs0[7:10]))) < 1.0
    env.sim.set_attitude_gains(env.attitude_gains, [])  # no rows: nothing changes


def test_intermittent_unsteadiness_switches_calm_and_gusty_spells():
    """PlantConfig.intermittency_*: off (the defaults) the regime stays 0 (that it then draws
    no random number either was checked by the trajectory digests recorded before the option
    existed: 8/8 with it merged); on, a two-state chain of calm and gusty spells (mean dwell
    times as configured) scales the mean-speed drift and the lateral floor, with a mean square
    intensity near 1 (exactly 1 for sudden switches; the 1 s ramp lowers it a little)."""
    from delfly_gym.plant.dynamics import S_INTENSITY, S_LAT_FACTOR, S_REGIME

    with pytest.raises(ValueError, match="intermittency_gusty_s must be in"):
        PlantConfig(intermittency_calm_s=5.0)
    with pytest.raises(ValueError, match="intermittency_calm_scale"):
        PlantConfig(intermittency_calm_s=5.0, intermittency_gusty_s=7.0, intermittency_calm_scale=1.5)
    assert PlantConfig().intermittency_gusty_scale == 1.0 and not PlantConfig().intermittent

    def fly(**kwargs):
        from baselines import CascadeController

        env = gym.make(ENV_ID, wind_speed_mps=0.8, episode_duration_s=300.0, **kwargs)
        controller = CascadeController(env)
        obs, _ = env.reset(seed=3)
        rows = []
        for _ in range(30 * 240):  # 4 min (the battery ends the flight near 5)
            action, _ = controller.predict(obs)
            obs, _, terminated, truncated, _ = env.step(action)
            assert not (terminated or truncated)
            rows.append(env.unwrapped.sim.state[0, [S_REGIME, S_INTENSITY, S_LAT_FACTOR]].copy())
        return env.unwrapped.config, np.array(rows)

    _, off = fly()
    assert (off == 0.0).all()
    config, on = fly(intermittency_calm_s=5.0, intermittency_gusty_s=7.0, intermittency_calm_scale=0.3)
    regime, intensity, factor = on.T
    assert set(np.unique(regime)) == {1.0, 2.0}
    gusty = math.sqrt((1.0 - 5.0 / 12.0 * 0.3**2) / (7.0 / 12.0))  # by hand: mean square 1 over 5 s / 7 s spells
    assert config.intermittency_gusty_scale == pytest.approx(gusty, rel=1e-12)
    assert 0.3 - 1e-12 <= intensity.min() and intensity.max() <= gusty + 1e-12
    assert 0.35 < (regime == 1.0).mean() < 0.5  # 5 / 12 of the time calm
    starts = np.flatnonzero(np.diff(regime) != 0.0)
    assert 2.5 < np.mean(np.diff(starts)) / 30.0 < 12.0  # spells of 5 and 7 s on average
    assert 0.85 < np.mean(intensity**2) < 1.15
    assert (factor > 0.0).all() and factor.max() > 1.0 > factor.min()


def test_the_intermittent_tunnel_condition_is_plant_arguments():
    from delfly_gym.plant.tunnel import TUNING_DAYS_2016_07, TUNING_DAYS_2016_07_INTERMITTENT, TunnelCondition

    assert "intermittency_calm_s" not in TUNING_DAYS_2016_07.env_kwargs()  # off: the plant's defaults fly
    config = PlantConfig(wind_speed_mps=0.8, **TUNING_DAYS_2016_07_INTERMITTENT.env_kwargs())
    assert config.intermittent and (config.intermittency_calm_s, config.intermittency_gusty_s) == (5.0, 7.0)
    assert config.wind_drift == TUNING_DAYS_2016_07.wind_drift
    with pytest.raises(ValueError, match=r"TunnelCondition\.intermittency_gusty_s must be in"):
        TunnelCondition("gusty", 0.05, 10.0, 0.04, "", intermittency_calm_s=5.0)
    with pytest.raises(TypeError, match="intermittency_calm_scale must be a number"):
        TunnelCondition("gusty", 0.05, 10.0, 0.04, "", 5.0, 7.0, "0.3")


@pytest.mark.parametrize("zeta", [0.9, 1.0, 1.3])
def test_complementary_filter_transition_is_the_matrix_exponential(zeta):
    """The start-up error's transition over a control period is exp(A dt) of the linearised
    filter, A = [[-2 zeta w_n, 1], [-w_n^2, 0]], w_n = omega x weight (below, at and above
    critical damping); composing it n times is the transition over n dt."""
    from scipy.linalg import expm

    from delfly_gym.plant.sensors import complementary_filter_transition

    omega, weight, dt = 0.063, 0.2, 1.0 / 30.0
    wn = omega * weight
    a = np.array([[-2.0 * zeta * wn, 1.0], [-wn * wn, 0.0]])
    f = np.array(complementary_filter_transition(omega, zeta, weight, dt)).reshape(2, 2)
    np.testing.assert_allclose(f, expm(a * dt), rtol=1e-12, atol=1e-16)
    f100 = np.array(complementary_filter_transition(omega, zeta, weight, 100 * dt)).reshape(2, 2)
    np.testing.assert_allclose(np.linalg.matrix_power(f, 100), f100, rtol=1e-10, atol=1e-14)
    # the largest settings AhrsParams accepts, over a long period: finite, still exp(A dt)
    wn = 2.0 * 1.0
    big = np.array(complementary_filter_transition(2.0, 5.0 if zeta > 1.0 else zeta, 1.0, 500.0)).reshape(2, 2)
    z = 5.0 if zeta > 1.0 else zeta
    assert np.all(np.isfinite(big))
    np.testing.assert_allclose(big, expm(np.array([[-2.0 * z * wn, 1.0], [-wn * wn, 0.0]]) * 500.0), atol=1e-12)


@pytest.mark.parametrize("dt", [1.0 / 30.0, 26.5, 600.0])
def test_the_start_up_transition_with_a_gyro_bias_shift_is_the_matrix_exponential(dt):
    """x = (e, beta, c): e' = -2 zeta w_n e + beta, beta' = -w_n^2 e - c / tau, c' = -c / tau.
    Its transition is exp(A dt) (scipy's), its (e, beta) block the filter's without the shift."""
    from scipy.linalg import expm

    from delfly_gym.plant.sensors import complementary_filter_transition, startup_transition

    omega, zeta, weight, tau = 0.063, 0.9, 0.2, 22.0
    wn = omega * weight
    a = np.array([[-2.0 * zeta * wn, 1.0, 0.0], [-wn * wn, 0.0, -1.0 / tau], [0.0, 0.0, -1.0 / tau]])
    f11, f12, g1, f21, f22, g2, d = startup_transition(omega, zeta, weight, tau, dt)
    got = np.array([[f11, f12, g1], [f21, f22, g2], [0.0, 0.0, d]])
    np.testing.assert_allclose(got, expm(a * dt), rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(
        [f11, f12, f21, f22], complementary_filter_transition(omega, zeta, weight, dt), rtol=1e-10, atol=1e-15
    )


def test_a_gyro_bias_shift_at_the_flappings_start_pulls_the_estimate_off_and_the_filter_back():
    """AhrsParams.startup_pitch_bias_rad_s = b0 (decaying in startup_bias_time_s), no start-up
    error: the estimate starts right, its pitch error then follows (f12 + g1)(t) b0 of the
    filter with the shift (the bias estimate lags the whole shift), at its worst 10.7 deg off
    (near 28 s) for -1 deg/s in 22 s, back within 1 deg at 120 s; roll untouched. A shift of an
    earlier launch is not carried into a reset's startup_filtered_s, the start-up error and its
    bias-estimate error are (the shift then adds to the latter)."""
    from delfly_gym.flightlogs.flight import pprz_from_fuselage
    from delfly_gym.plant.dynamics import S_AHRS_BIAS_ERR, S_AHRS_BIAS_SHIFT, S_AHRS_STARTUP, S_EST
    from delfly_gym.plant.sensors import AhrsParams, startup_transition

    b0 = math.radians(-1.0)
    ahrs = AhrsParams(**QUIET_AHRS, startup_pitch_bias_rad_s=b0, startup_bias_time_s=22.0)
    config = PlantConfig(wind_speed_mps=0.8, ahrs=ahrs, **{**DISTURBANCES_OFF, "sensor_noise": 1.0})
    sim = TunnelSimulator(config)
    sim.reset_vehicle(0, np.random.default_rng(0), exact_trim=True)
    offset = config.gains().pitch_offset_rad

    def error():
        est = pprz_from_fuselage(sim.state[0, S_EST : S_EST + 3], offset)
        true = pprz_from_fuselage(sim.summary()[0, 6:9], offset)
        return est[:2] - true[:2]

    np.testing.assert_allclose(error(), [0.0, 0.0], atol=1e-12)
    assert sim.state[0, S_AHRS_BIAS_SHIFT + 1] == sim.state[0, S_AHRS_BIAS_ERR + 1] == b0
    worst = 0.0
    for k in range(1, 3601):
        sim.step()
        worst = min(worst, error()[1])
        if k in (900, 3600):
            t = k * config.control_dt_s
            _, f12, g1, _, _, _, _ = startup_transition(0.063, 0.9, 0.2, 22.0, t)
            np.testing.assert_allclose(error(), [0.0, (f12 + g1) * b0], atol=2e-5)
    assert math.degrees(worst) == pytest.approx(-10.7, abs=0.1) and abs(math.degrees(error()[1])) < 1.0
    from delfly_gym.plant.sensors import complementary_filter_transition

    e0 = -0.1
    later = dataclasses.replace(ahrs, startup_pitch_error_rad=e0, startup_filtered_s=26.5)
    filtered = TunnelSimulator(dataclasses.replace(config, ahrs=later))
    filtered.reset_vehicle(0, np.random.default_rng(0), exact_trim=True)
    f11, _, f21, _ = complementary_filter_transition(0.063, 0.9, 0.2, 26.5)
    assert filtered.state[0, S_AHRS_BIAS_SHIFT + 1] == b0
    assert filtered.state[0, S_AHRS_STARTUP + 1] == pytest.approx(f11 * e0, rel=1e-12)
    assert filtered.state[0, S_AHRS_BIAS_ERR + 1] == pytest.approx(f21 * e0 + b0, rel=1e-12)
    assert AhrsParams().startup_pitch_bias_rad_s == AhrsParams().startup_roll_bias_rad_s == 0.0


@pytest.mark.parametrize(
    "field, value",
    [
        ("filter_omega_rad_s", 0.0),
        ("filter_omega_rad_s", 2.5),
        ("filter_zeta", 6.0),
        ("filter_weight", 0.1),
        ("filter_weight", 1.2),
        ("startup_roll_error_rad", 0.6),
        ("startup_pitch_error_rad", math.nan),
        ("startup_error_std_rad", 0.3),
        ("startup_pitch_bias_rad_s", 0.3),
        ("startup_roll_bias_rad_s", math.inf),
        ("startup_bias_time_s", 0.0),
        ("startup_bias_time_s", 5e-324),
        ("startup_bias_time_s", 4000.0),
    ],
)
def test_ahrs_filter_and_start_up_arguments_are_checked(field, value):
    from delfly_gym.plant.sensors import AhrsParams

    with pytest.raises(ValueError, match=f"AhrsParams.{field}"):
        AhrsParams(**{field: value})
    AhrsParams(**{field: np.float32(0.2) if field != "filter_omega_rad_s" else np.float64(0.1)})  # numpy scalars


def test_the_ahrs_start_up_error_decays_with_the_firmwares_filter():
    """An estimate that starts off by the start-up error (roll and pitch of frame p, no other
    AHRS error, no rocking): at control start the observation's estimate is the true attitude
    plus that error; after k control periods the error left is e0 exp(-s t) (cos(w_d t) -
    (s / w_d) sin(w_d t)), t = k dt, with s = zeta w_n and w_d = w_n sqrt(1 - zeta^2) (the
    filter's response with its bias estimate undisturbed at the start), w_n = 0.063 x 0.2 rad/s
    (the firmware's AHRS_ACCEL_OMEGA, the in-flight weight): 46 % left after 30 s, 12 % past zero
    at 120 s. The default plant starts settled."""
    from delfly_gym.flightlogs.flight import pprz_from_fuselage
    from delfly_gym.plant.dynamics import S_AHRS_STARTUP as S_STARTUP
    from delfly_gym.plant.dynamics import S_EST
    from delfly_gym.plant.sensors import AhrsParams

    e0 = np.array([-0.25, -0.2])
    ahrs = AhrsParams(
        **QUIET_AHRS,
        startup_roll_error_rad=float(e0[0]),
        startup_pitch_error_rad=float(e0[1]),
    )
    assert AhrsParams().startup_roll_error_rad == AhrsParams().startup_pitch_error_rad == 0.0
    off = {**DISTURBANCES_OFF, "sensor_noise": 1.0}
    config = PlantConfig(wind_speed_mps=0.8, ahrs=ahrs, **off)
    sim = TunnelSimulator(config)
    sim.reset_vehicle(0, np.random.default_rng(0), exact_trim=True)  # then the trim commands, open loop
    offset = config.gains().pitch_offset_rad

    def error():
        est = pprz_from_fuselage(sim.state[0, S_EST : S_EST + 3], offset)
        true = pprz_from_fuselage(sim.summary()[0, 6:9], offset)
        return est[:2] - true[:2]

    np.testing.assert_allclose(error(), e0, atol=1e-12)
    wn, zeta = 0.063 * 0.2, 0.9
    s, wd = zeta * wn, wn * math.sqrt(1.0 - zeta * zeta)
    for k in range(1, 3601):
        sim.step()
        if k in (900, 3600):
            t = k * config.control_dt_s
            left = math.exp(-s * t) * (math.cos(wd * t) - s / wd * math.sin(wd * t))
            np.testing.assert_allclose(error(), e0 * left, atol=2e-5)
    assert left == pytest.approx(-0.12, abs=0.01)
    # an initial condition, not a noise: without sensor noise the error stays, its spread goes
    quiet = TunnelSimulator(
        PlantConfig(wind_speed_mps=0.8, ahrs=dataclasses.replace(ahrs, startup_error_std_rad=0.05), **DISTURBANCES_OFF)
    )
    quiet.reset_vehicle(0, np.random.default_rng(0), exact_trim=True)
    np.testing.assert_array_equal(quiet.state[0, [S_STARTUP, S_STARTUP + 1]], e0)


def _reset_and_stream_after_its_base_draws(sim: TunnelSimulator, seed: int) -> np.ndarray:
    """Reset vehicle 0 from ``default_rng(seed)``; return a copy of the stream it seeds, advanced
    past the reset's uniforms and normals that every plant draws (for the optional draws after)."""
    import copy

    from delfly_gym.plant.simulator import N_RESET_NORMALS, N_RESET_UNIFORMS
    from delfly_gym.plant.streams import next_normal, next_uniform

    rng = np.random.default_rng(seed)
    twin = copy.deepcopy(rng)
    sim.reset_vehicle(0, rng)
    stream = twin.bit_generator.random_raw(4).reshape(1, 4)
    for _ in range(N_RESET_UNIFORMS):
        next_uniform(stream, 0)
    for _ in range(N_RESET_NORMALS):
        next_normal(stream, 0)
    return stream


def test_the_start_up_error_draws_its_spread_only_where_it_is_on():
    """A reset with a start-up spread draws two normals after the others (roll, then pitch;
    the error is the mean plus the spread times each); without one it draws none, so a
    settled plant's streams are as before."""

    from delfly_gym.plant.dynamics import S
    from delfly_gym.plant.sensors import AhrsParams
    from delfly_gym.plant.streams import next_normal

    ahrs = AhrsParams(startup_roll_error_rad=-0.2, startup_pitch_error_rad=-0.1, startup_error_std_rad=0.03)
    for spread in (True, False):
        a = ahrs if spread else dataclasses.replace(ahrs, startup_error_std_rad=0.0)
        sim = TunnelSimulator(PlantConfig(wind_speed_mps=0.8, ahrs=a))
        stream = _reset_and_stream_after_its_base_draws(sim, seed=5)
        z = [next_normal(stream, 0) for _ in range(2)] if spread else [0.0, 0.0]
        np.testing.assert_array_equal(sim.stream[0], stream[0])
        got = sim.state[0, [S["ahrs_roll_startup_error_rad"], S["ahrs_pitch_startup_error_rad"]]]
        np.testing.assert_array_equal(got, [-0.2 + 0.03 * z[0], -0.1 + 0.03 * z[1]])
        np.testing.assert_array_equal(sim.state[0, [S["ahrs_roll_bias_error_rad_s"]]], [0.0])


def test_a_start_up_error_already_filtered_is_where_the_filter_would_have_taken_it():
    """AhrsParams.startup_filtered_s = k control periods: the reset's start-up error and
    bias-estimate error are those a reset without it reaches after k periods of the kernel."""
    from delfly_gym.plant.dynamics import S_AHRS_BIAS_ERR, S_AHRS_STARTUP
    from delfly_gym.plant.sensors import AhrsParams

    ahrs = AhrsParams(**QUIET_AHRS, startup_roll_error_rad=-0.26, startup_pitch_error_rad=-0.21)
    k = 795  # 26.5 s at 30 Hz
    cols = [S_AHRS_STARTUP, S_AHRS_STARTUP + 1, S_AHRS_BIAS_ERR, S_AHRS_BIAS_ERR + 1]
    later = TunnelSimulator(PlantConfig(wind_speed_mps=0.8, ahrs=ahrs))
    later.reset_vehicle(0, np.random.default_rng(3), exact_trim=True)
    for _ in range(k):
        later.step()
    config = PlantConfig(wind_speed_mps=0.8, ahrs=dataclasses.replace(ahrs, startup_filtered_s=k * (1.0 / 30.0)))
    filtered = TunnelSimulator(config)
    filtered.reset_vehicle(0, np.random.default_rng(3), exact_trim=True)
    np.testing.assert_allclose(filtered.state[0, cols], later.state[0, cols], rtol=1e-9, atol=1e-15)
    assert filtered.state[0, S_AHRS_STARTUP] == pytest.approx(-0.26 * 0.51, abs=0.01)  # about half left


def test_the_jets_meander_is_an_ou_process_that_carries_the_vehicle_sideways():
    """PlantConfig.lateral_gust_floor_time_s > 0: the lateral floor leaves the Dryden filter
    (its std then the turbulence's alone) and becomes an Ornstein-Uhlenbeck meander of that
    time, stepped once a control period: each step is exactly ``a x + g n`` with the period's
    decay and gain (the normal drawn from the stream, checked through the residuals' spread), its
    spread the floor's. A steady meander blows the held vehicle along +y_w."""
    from delfly_gym.plant.dynamics import S_MEANDER, P

    with pytest.raises(ValueError, match=r"lateral_gust_floor_time_s must be a number in \[0.0, 600.0\]"):
        PlantConfig(lateral_gust_floor_time_s=-1.0)
    off = PlantConfig(wind_speed_mps=0.8, lateral_gust_floor_mps=0.03)
    on = dataclasses.replace(off, lateral_gust_floor_time_s=2.0)
    assert off.lateral_meander_std_mps == 0.0 and on.lateral_meander_std_mps == 0.03
    assert on.lateral_gust_std_mps == pytest.approx(on.turbulence_intensity * 0.8, rel=1e-15)
    assert off.lateral_gust_std_mps == pytest.approx(math.hypot(off.turbulence_intensity * 0.8, 0.03), rel=1e-15)

    sim = TunnelSimulator(on)
    sim.reset_vehicle(0, np.random.default_rng(2))
    decay, gain = sim.plant[0, P["meander_decay"]], sim.plant[0, P["meander_gain"]]
    dt = on.control_dt_s
    assert decay == pytest.approx(math.exp(-dt / 2.0), rel=1e-15)
    assert gain == pytest.approx(0.03 * math.sqrt(1.0 - decay**2), rel=1e-15)
    x = [sim.state[0, S_MEANDER]]
    for _ in range(30 * 120):  # 2 min, the vehicle on its trim commands
        sim.step()
        x.append(sim.state[0, S_MEANDER])
    x = np.array(x)
    residual = (x[1:] - decay * x[:-1]) / gain  # the standard normals it drew
    assert abs(residual.mean()) < 0.1 and 0.93 < residual.std() < 1.07
    assert 0.02 < x.std() < 0.04  # 0.03 over 60 correlation times
    lag = int(round(2.0 / dt))
    assert 0.2 < np.corrcoef(x[:-lag], x[lag:])[0, 1] < 0.55  # exp(-1) after its time

    def drift(meander_mps: float) -> float:
        quiet = PlantConfig(wind_speed_mps=0.8, **DISTURBANCES_OFF)
        cfg = dataclasses.replace(quiet, lateral_gust_floor_mps=0.01, lateral_gust_floor_time_s=600.0)
        s = TunnelSimulator(cfg)
        s.reset_vehicle(0, np.random.default_rng(0), exact_trim=True)
        s.plant[0, P["meander_gain"]] = 0.0  # a steady meander: no draws move it
        s.plant[0, P["meander_decay"]] = 1.0
        s.state[0, S_MEANDER] = meander_mps
        for _ in range(15):  # 0.5 s
            s.step()
        return float(s.velocity_mps()[0, 1])

    assert abs(drift(0.0)) < 1e-3
    assert drift(0.1) > 0.01 and drift(-0.1) < -0.01


def test_the_meander_draws_only_where_it_is_on():
    """The reset draws the meander's stationary start as its last normal, only where the meander
    is on; off, the streams are as before the option existed (the trajectory digests, 8/8, check
    the default plant's; the period's draws: the OU residuals of the test above)."""

    from delfly_gym.plant.dynamics import S_MEANDER
    from delfly_gym.plant.streams import next_normal

    for time_s in (2.0, 0.0):
        config = PlantConfig(wind_speed_mps=0.8, lateral_gust_floor_mps=0.03, lateral_gust_floor_time_s=time_s)
        sim = TunnelSimulator(config)
        stream = _reset_and_stream_after_its_base_draws(sim, seed=5)
        z = next_normal(stream, 0) if time_s > 0.0 else 0.0
        np.testing.assert_array_equal(sim.stream[0], stream[0])
        assert sim.state[0, S_MEANDER] == 0.03 * z if time_s > 0.0 else sim.state[0, S_MEANDER] == 0.0


def test_the_tuning_days_floor_is_the_jets_meander():
    from delfly_gym.plant.tunnel import PIV_DAYS, TUNING_DAYS_2016_07, TUNING_DAYS_2016_07_INTERMITTENT, TunnelCondition

    kwargs = TUNING_DAYS_2016_07.env_kwargs()
    assert kwargs["lateral_gust_floor_time_s"] == 2.0 and kwargs["lateral_gust_floor_mps"] == 0.025
    assert TUNING_DAYS_2016_07_INTERMITTENT.env_kwargs()["lateral_gust_floor_time_s"] == 2.0
    assert PIV_DAYS.env_kwargs()["lateral_gust_floor_time_s"] == 0.0  # the floor in the Dryden filter, named
    assert PlantConfig(wind_speed_mps=0.8, **kwargs).lateral_meander_std_mps == 0.025
    with pytest.raises(ValueError, match=r"TunnelCondition\.lateral_gust_floor_time_s must be in"):
        TunnelCondition("slow", 0.05, 10.0, 0.04, "", lateral_gust_floor_time_s=601.0)


def test_the_ahrs_rate_low_pass_is_the_firmwares_per_propagation_filter():
    """AhrsParams.rate_low_pass = n: ``rate += (gyro - rate) / n`` at each propagation, as
    a decay of (1 - 1/n) per propagation applied per physics step; the loop's D terms read it.
    By hand: n = 10 at 500 Hz over a 1/480 s step decays by 0.9 ** (500 / 480) = 0.89624; n <= 1
    is off. In the kernel, at rest in exact trim, a filtered rate decays by that per substep
    (16 a period); with the flapping's rocking it halves the board's yaw rocking in the rudder
    command (the 13 July gains' yaw D 300: the logs' rudder std 30-37 % of full)."""
    from delfly_gym.plant.dynamics import S_RATE_LP, rate_low_pass_decay
    from delfly_gym.plant.sensors import AhrsParams

    assert rate_low_pass_decay(10.0, 500.0, 1.0 / 480.0) == pytest.approx(0.9 ** (500.0 / 480.0), rel=1e-14)
    assert rate_low_pass_decay(1.0, 500.0, 1.0 / 480.0) == 0.0 == rate_low_pass_decay(0.0, 500.0, 0.002)
    assert AhrsParams().rate_low_pass == 1.0 and AhrsParams(rate_low_pass=np.float64(10.0)).rate_low_pass == 10.0
    for bad in (1001.0, -1.0, math.nan):
        with pytest.raises(ValueError, match=r"AhrsParams\.rate_low_pass"):
            AhrsParams(rate_low_pass=bad)

    sim = TunnelSimulator(PlantConfig(wind_speed_mps=0.8, **DISTURBANCES_OFF, ahrs=AhrsParams(rate_low_pass=10.0)))
    sim.reset_vehicle(0, np.random.default_rng(0), exact_trim=True)
    assert sim.state[0, S_RATE_LP] == sim.state[0, S_RATE_LP + 1] == 0.0  # settled on the zero biases
    sim.state[0, S_RATE_LP], sim.state[0, S_RATE_LP + 1] = 1e-6, -2e-6
    sim.step()
    a16 = (0.9 ** (512.0 / 480.0)) ** 16  # the default propagation: every 512 Hz gyro sample
    # (the loop's D terms react to the injected rates and move the body a little: 3 % here)
    np.testing.assert_allclose(sim.state[0, [S_RATE_LP, S_RATE_LP + 1]], [1e-6 * a16, -2e-6 * a16], rtol=0.05)

    def rudder_std(n: float) -> float:
        from delfly_gym.plant.attitude import AttitudeGains
        from delfly_gym.plant.dynamics import S_RUDDER_CMD

        gains = AttitudeGains.from_firmware(2024, 200, 800, 1300, 300, 60, pitch_offset_rad=math.radians(70))
        config = PlantConfig(wind_speed_mps=0.8, ahrs=AhrsParams(rate_low_pass=n), attitude_gains=gains)
        s = TunnelSimulator(config)
        s.reset_vehicle(0, np.random.default_rng(1), exact_trim=True)
        r = []
        for k in range(30 * 20):
            s.step()
            if k >= 30 * 5:
                r.append(s.state[0, S_RUDDER_CMD])
        return float(np.std(r))

    off, on = rudder_std(1.0), rudder_std(10.0)
    assert 0.4 < on / off < 0.8, (on, off)
