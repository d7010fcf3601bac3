"""Replaying the campaign's logged flights: firmware gains, scenarios, in-flight changes and the
comparison of logged and simulated figures."""

import dataclasses
import math

import numpy as np
import pytest

from baselines import CascadeController
from baselines.firmware import FirmwareGains, heading_reset_of_defines, rate_low_pass_of_defines
from baselines.replay import (
    CONTROL_START_AHRS_BIAS_DEG_S,
    CONTROL_START_AHRS_BIAS_TIME_S,
    CONTROL_START_AHRS_ERROR_DEG,
    FlightValidation,
    GainChange,
    Scenario,
    _startup_note,
    compare,
    fly_scenario,
    format_validation,
    lateral_d_gain_effect,
    summary_table,
    validate,
)
from delfly_gym.envs.position_hold import DelFlyPositionHoldEnv
from delfly_gym.flightlogs import read_flight, shipped_flights, summarize
from delfly_gym.plant.attitude import AttitudeGains
from delfly_gym.plant.sensors import AhrsParams
from delfly_gym.plant.tunnel import PIV_DAYS, TUNING_DAYS_2016_07, TunnelCondition, tunnel_condition

HOLD_08 = "16_07_11__20_19_38"
STEPS_08 = "16_07_13__09_58_39"


@pytest.fixture(scope="module")
def hold_flight():
    return read_flight(shipped_flights()[HOLD_08])


@pytest.fixture(scope="module")
def step_flight():
    return read_flight(shipped_flights()[STEPS_08])


def test_firmware_gains_convert_to_the_papers_units():
    # 13 July's airframe file: lateral 80 / 10 / 10 at ratio 75, the paper's 0.8 m/s column
    g = FirmwareGains().cascade_gains()
    assert (g.k_py, g.k_dy, g.k_iy) == pytest.approx((6.0, 0.75, 0.75))  # 75 x 80 / 1000, 75 x 10 / 1000
    assert (g.k_px, g.k_dx, g.k_pz, g.k_dz) == (1.0, 2.0, 1.0, 2.0)  # fixed fore/aft; a double pole at -1
    assert (g.k_if, g.k_iv, g.k_pf, g.k_pv, g.gamma) == pytest.approx((2.0, 2.0, 0.0, 0.0, 2.5))
    a = FirmwareGains().attitude_gains()
    # prescaler x gain / 9600: 12 x 2024 / 9600, 3 x 200 / 9600, 3 x 800 / 9600; PSI 1300 / 300 / 60
    assert (a.k_p_theta, a.k_d_theta, a.k_i_theta) == pytest.approx((2.53, 0.0625, 0.25))
    assert (a.k_p_psi, a.k_d_psi, a.k_i_psi) == pytest.approx((1.625, 0.09375, 0.01875))
    assert a.pitch_offset_rad is None  # the tunnel speed's


def test_firmware_gains_from_a_logs_defines_and_an_uplink(hold_flight):
    fw = FirmwareGains.from_defines(hold_flight.gains)
    assert (fw.lateral_d, fw.psi_p, fw.psi_d, fw.psi_i) == (0.0, 850.0, 0.0, 225.0)  # 11 July
    after = fw.with_setting("stabilization_gains.d.z", 200)
    assert after.attitude_gains().k_d_psi == pytest.approx(3 * 200 / 9600)
    assert FirmwareGains.is_attitude_setting("stabilization_gains.d.z")
    assert not FirmwareGains.is_attitude_setting("delfly_guidance.gains.lat_i")
    with pytest.raises(ValueError, match="variable must be one of"):
        fw.with_setting("no_such.gain", 1.0)
    with pytest.raises(ValueError, match="lateral_p"):
        FirmwareGains(lateral_p=float("nan"))
    with pytest.raises(ValueError, match=r"DELFLY_GUIDANCE\.LATERAL_PGAIN"):
        FirmwareGains.from_defines({"DELFLY_GUIDANCE.LATERAL_PGAIN": "eighty"})


def test_cascade_from_firmware_flies_the_converted_gains():
    env = DelFlyPositionHoldEnv(wind_speed_mps=0.8)
    c = CascadeController.from_firmware(env, {"DELFLY_GUIDANCE.LATERAL_DGAIN": "0", "DELFLY_CONTROL.FB_I2GAIN": "300"})
    assert c.gains.k_dy == 0.0 and c.gains.gamma == pytest.approx(3.0) and c.gains.k_py == pytest.approx(6.0)
    c.set_gains(FirmwareGains(lateral_p=40).cascade_gains())
    assert c.gains.k_py == pytest.approx(3.0)


def test_scenario_of_the_hold_flight(hold_flight):
    sc = Scenario.from_flight(hold_flight)
    assert sc.wind_speed_mps == 0.8
    assert sc.pitch_offset_rad == pytest.approx(math.radians(70.0))
    # the NAV run of the log: from 33.069 s to the manual interlude at 170.9 s
    assert sc.start_s == pytest.approx(33.069) and sc.end_s == pytest.approx(170.811)
    # the speed control switched to CONTROL 8.05 s after NAV started (logged at 41.12 s)
    assert sc.adaptation_s == pytest.approx(8.052)
    # the readings of the run's first 10 s (33.6, 36.6, 39.6 s) are 3.7 V, truncated to whole
    # decivolts: 3.75 V on average
    assert sc.initial_voltage_v == pytest.approx(3.75)
    (change,) = sc.gain_changes
    assert change.variable == "stabilization_gains.d.z" and change.value == 200.0
    assert change.t_s == pytest.approx(107.452 - 33.069)  # logged at 107.452 s
    assert change.gains.psi_d == 200.0 and sc.gains.psi_d == 0.0
    assert sc.setpoint_schedule == ()
    # the vehicle at control start: "33.069 124 DELFLY_STATE 2 3912 272 -10626 ..." (x 2^-13 m)
    # against the set-point (4096, 64, -16384) x 2^-13 m: 0.70 m below it
    assert sc.start_offset_m == pytest.approx(((3912 - 4096) / 8192, (272 - 64) / 8192, (-10626 + 16384) / 8192))
    for bad in ((0.0, 0.0), (0.0, 0.0, 0.9), (0.0, math.inf, 0.0), [0.0, 0.0, 0.0]):
        with pytest.raises(ValueError, match="start_offset_m"):
            dataclasses.replace(sc, start_offset_m=bad)
    # 11 July's firmware: AHRS_USE_GPS_HEADING_ONLY 1, the heading reset at every packet
    assert sc.ahrs_heading_reset is True
    # the replay starts at control start: the AHRS off by the campaign's start-up error in
    # roll, in pitch the gyro-bias shift the throttle-up brings (0.7)
    assert sc.ahrs_startup_error_deg == CONTROL_START_AHRS_ERROR_DEG == (-15.0, 0.0)
    assert sc.ahrs_startup_bias_deg_s == CONTROL_START_AHRS_BIAS_DEG_S == (0.0, -1.0)
    assert sc.ahrs_startup_bias_time_s == CONTROL_START_AHRS_BIAS_TIME_S == 22.0
    assert sc.env_kwargs()["ahrs"] == AhrsParams(
        heading_reset_on_tracking=True,
        rate_low_pass=1.0,  # 11 July's airframe: no rate low-pass
        startup_roll_error_rad=math.radians(-15.0),
        startup_pitch_error_rad=0.0,
        startup_error_std_rad=math.radians(2.0),
        startup_filtered_s=sc.ahrs_flapping_before_s,  # launched 0.26 s before NAV
        startup_pitch_bias_rad_s=math.radians(-1.0),
        startup_bias_time_s=22.0,
    )
    assert sc.ahrs_flapping_before_s == pytest.approx(0.26, abs=0.05)
    assert sc.settled().env_kwargs()["ahrs"] == AhrsParams(heading_reset_on_tracking=True, rate_low_pass=1.0)
    for bad in ((-30.0, 0.0), (0.0,), (math.nan, 0.0), [-15.0, -12.0]):
        with pytest.raises(ValueError, match="ahrs_startup_error_deg"):
            dataclasses.replace(sc, ahrs_startup_error_deg=bad)
    with pytest.raises(ValueError, match="ahrs_startup_spread_deg"):
        dataclasses.replace(sc, ahrs_startup_spread_deg=-1.0)
    for bad in ((0.0, 12.0), (0.0,), (math.nan, 0.0), [0.0, -1.0]):
        with pytest.raises(ValueError, match="ahrs_startup_bias_deg_s"):
            dataclasses.replace(sc, ahrs_startup_bias_deg_s=bad)
    for bad in (0.0, -1.0, math.inf):
        with pytest.raises(ValueError, match="ahrs_startup_bias_time_s"):
            dataclasses.replace(sc, ahrs_startup_bias_time_s=bad)


def test_scenario_of_a_step_flight(step_flight):
    sc = Scenario.from_flight(step_flight)
    assert sc.adaptation_s == pytest.approx(90.922 - 81.959)  # DELFLY_SPEEDCTRL mode CONTROL at 90.922 s
    (t1, p1), (t2, p2) = sc.setpoint_schedule
    # the set-point moved 0.5 m right at 133.552 s and back at 164.335 s (DELFLY_GUIDANCE sp_y)
    assert t1 == pytest.approx(133.552 - 81.959) and t2 == pytest.approx(164.335 - 81.959)
    assert p1 == pytest.approx((0.0, 0.5 - 0.0098876953125, 0.0)) and p2 == pytest.approx((0.0, 0.0, 0.0))
    # 13 July's firmware: AHRS_USE_GPS_HEADING_ONLY 0, the complementary blend (the plant's default)
    assert sc.ahrs_heading_reset is False
    assert sc.settled().env_kwargs()["ahrs"] == AhrsParams(rate_low_pass=10.0)  # and its rate low-pass
    assert sc.ahrs_flapping_before_s == pytest.approx(1.5, abs=0.3)  # launched 1.5 s before NAV
    # the 09:36 run is the log's second launch: its AHRS filter had 26.5 s of flapping already
    second = Scenario.from_flight(read_flight(shipped_flights()["16_07_13__09_36_28"]))
    assert second.ahrs_flapping_before_s == pytest.approx(26.5, abs=0.3)
    assert second.env_kwargs()["ahrs"].startup_filtered_s == second.ahrs_flapping_before_s
    assert Scenario.from_flight(read_flight(shipped_flights()["16_07_11__20_27_19"])).ahrs_flapping_before_s == 0.0
    typed = dataclasses.replace(sc, ahrs_startup_error_deg=(np.float32(-10.0), np.int64(-8)))
    assert typed.ahrs_startup_error_deg == (-10.0, -8.0) and type(typed.ahrs_startup_error_deg[1]) is float
    with pytest.raises(ValueError, match="ahrs_flapping_before_s"):
        dataclasses.replace(sc, ahrs_flapping_before_s=-1.0)


def test_the_ahrs_heading_mode_comes_from_the_airframe_defines(hold_flight, step_flight, monkeypatch):
    """AHRS_USE_GPS_HEADING_ONLY (section AHRS) sets AhrsParams.heading_reset_on_tracking for
    the replay: 1 on 11 July, 0 on 13 July, absent means off; a caller's ``ahrs`` keeps it (and
    the scenario's start-up error, here a settled one)."""
    assert hold_flight.gains["AHRS.USE_GPS_HEADING_ONLY"] == "1"
    assert step_flight.gains["AHRS.USE_GPS_HEADING_ONLY"] == "0"
    assert heading_reset_of_defines(hold_flight.gains) and not heading_reset_of_defines(step_flight.gains)
    assert not heading_reset_of_defines({}) and heading_reset_of_defines({"AHRS.USE_GPS_HEADING_ONLY": "TRUE"})
    with pytest.raises(ValueError, match=r"AHRS\.USE_GPS_HEADING_ONLY"):
        heading_reset_of_defines({"AHRS.USE_GPS_HEADING_ONLY": "sometimes"})
    made = []

    class Made(Exception):
        pass

    def make(env_id, **kwargs):
        made.append(kwargs)
        raise Made

    monkeypatch.setattr("baselines.replay.gym.make", make)
    rocking = AhrsParams(mount_rocking_yaw_rad_per_n=0.1)
    for flight, reset in ((hold_flight, True), (step_flight, False)):
        with pytest.raises(Made):
            fly_scenario(Scenario.from_flight(flight).settled(), seed=0, env_kwargs={"ahrs": rocking})
        assert made[-1]["ahrs"].heading_reset_on_tracking == reset
        assert made[-1]["ahrs"].mount_rocking_yaw_rad_per_n == 0.1


def test_the_ahrs_rate_low_pass_comes_from_the_airframe_defines(hold_flight, step_flight):
    """AHRS_PROPAGATE_LOW_PASS_RATES (section AHRS, prefix AHRS_): 10 on 13 July; on 11 July the
    airframe names it AHRS_AHRS_... (0), which the firmware does not read: off, as absent, 0 or 1.
    The scenario sets it in the replay's AHRS, over a caller's."""
    assert step_flight.gains["AHRS.PROPAGATE_LOW_PASS_RATES"] == "10"
    assert "AHRS.PROPAGATE_LOW_PASS_RATES" not in hold_flight.gains
    assert rate_low_pass_of_defines(step_flight.gains) == 10.0 and rate_low_pass_of_defines(hold_flight.gains) == 1.0
    assert rate_low_pass_of_defines({}) == 1.0 == rate_low_pass_of_defines({"AHRS.PROPAGATE_LOW_PASS_RATES": "0"})
    for bad in ("fast", "-3", "2000"):
        with pytest.raises(ValueError, match=r"AHRS\.PROPAGATE_LOW_PASS_RATES"):
            rate_low_pass_of_defines({"AHRS.PROPAGATE_LOW_PASS_RATES": bad})
    for flight, n in ((hold_flight, 1.0), (step_flight, 10.0)):
        sc = Scenario.from_flight(flight)
        assert sc.ahrs_rate_low_pass == n
        assert sc.env_kwargs(AhrsParams(rate_low_pass=3.0))["ahrs"].rate_low_pass == n


def test_replay_applies_gain_changes_and_steps_at_their_times(step_flight, monkeypatch):
    """A short replay: the gain change reaches the vehicle's loop at its time, the step moves
    the set-point at its time, and the simulated flight is written in the log's clock and
    coordinates."""
    changed = FirmwareGains(psi_d=100.0, lateral_p=40.0, pitch_offset_deg=70.0)
    sc = dataclasses.replace(
        Scenario.from_flight(step_flight),
        adaptation_s=1.0,
        setpoint_schedule=((3.0, (0.0, 0.2, 0.0)),),
        gain_changes=(GainChange(2.0, "stabilization_gains.d.z", 100.0, changed),),
    )
    sc = dataclasses.replace(sc, end_s=sc.start_s + 8.0)
    calls = []
    original = DelFlyPositionHoldEnv.set_attitude_gains

    def spy(self, gains):
        calls.append((self.sim.sim_time_s(), gains))
        original(self, gains)

    monkeypatch.setattr(DelFlyPositionHoldEnv, "set_attitude_gains", spy)
    r = fly_scenario(sc, seed=3, log_flight=step_flight)
    assert len(calls) == 1
    t, gains = calls[0]
    assert t == pytest.approx(2.0, abs=1.0 / 30.0)
    assert gains.k_d_psi == pytest.approx(3 * 100 / 9600)
    assert gains.pitch_offset_rad == pytest.approx(math.radians(70.0))
    sp = r.flight.setpoint_m
    before = sp.values[sp.t_s < sc.start_s + 3.0 - 0.3]
    after = sp.values[sp.t_s > sc.start_s + 3.0 + 0.3]
    np.testing.assert_allclose(before, np.tile(sc.setpoint0_m, (len(before), 1)))
    np.testing.assert_allclose(after, np.tile(np.add(sc.setpoint0_m, (0.0, 0.2, 0.0)), (len(after), 1)))
    assert r.flight.position_m.t_s[0] == pytest.approx(sc.start_s + 1.0 / 30.0)  # the log's clock
    assert np.diff(r.flight.position_m.t_s) == pytest.approx(0.25)  # sampled at 4 Hz
    assert np.all(np.abs(r.flight.position_m.values[:, 2] - sc.setpoint0_m[2]) < 0.5)  # the log's coordinates
    # it starts where the real vehicle was at control start (the reset's offset is 5 cm at most
    # per axis, and the first sample comes a control period later): 0.31 m to the side
    assert sc.start_offset_m[1] == pytest.approx(0.306, abs=0.01)
    start = np.add(sc.setpoint0_m, sc.start_offset_m)
    np.testing.assert_allclose(r.flight.position_m.values[0], start, atol=0.06)
    # the loop's pitch and yaw integrators logged as the telemetry's, no roll integrator
    ints = r.flight.attitude_integrators
    assert np.all(np.isnan(ints.values[:, 0])) and np.all(np.isfinite(ints.values[:, 1:]))
    assert np.diff(ints.t_s) == pytest.approx(0.5)
    assert "starting -0.03 / +0.31 / -0.02 m (x / y / z) from the set-point" in _startup_note(sc)
    assert not sc.start_offset_clipped
    # 11 July's 1.2 m/s launch: 0.84 m below the set-point, taken at the bound
    slow = Scenario.from_flight(read_flight(shipped_flights()["16_07_11__20_27_19"]))
    assert slow.start_offset_m[2] == pytest.approx(0.8) and slow.start_offset_clipped
    # at the origin the same replay stays at the set-point
    centred = fly_scenario(dataclasses.replace(sc, start_offset_m=(0.0, 0.0, 0.0)), seed=3, log_flight=step_flight)
    np.testing.assert_allclose(centred.flight.position_m.values[0], sc.setpoint0_m, atol=0.06)


def test_reset_restores_the_configured_attitude_gains():
    env = DelFlyPositionHoldEnv(wind_speed_mps=0.8)
    env.reset(seed=0)
    configured = env.attitude_gains
    env.set_attitude_gains(AttitudeGains.from_firmware(2024, 200, 800, 850, 200, 225))
    assert env.attitude_gains.k_d_psi == pytest.approx(0.0625)
    assert env.attitude_gains.pitch_offset_rad == configured.pitch_offset_rad  # kept the frame
    env.reset(seed=1)
    assert env.attitude_gains == configured


def test_the_tunnel_speed_is_the_setting_in_force_at_control_start(hold_flight):
    """A later uplink of the tunnel-speed setting does not move the replay's speed: one after the
    run is ignored, one during it is named (and not replayed: a replay flies one speed); a
    repeated value is no change."""
    from delfly_gym.flightlogs import SettingChange

    base = Scenario.from_flight(hold_flight)
    (wind,) = [c for c in hold_flight.settings_changes if "speed_wind" in c.var]
    assert base.wind_speed_mps == 0.8 and base.wind_speed_changes == ()
    extra = (
        dataclasses.replace(wind, t_s=base.start_s + 20.0, value=0.8),  # the same value again
        dataclasses.replace(wind, t_s=base.start_s + 30.0, value=1.2),
        dataclasses.replace(wind, t_s=base.end_s + 5.0, value=0.0),  # after the run
    )
    changes = tuple(sorted(hold_flight.settings_changes + extra, key=lambda c: c.t_s))
    assert all(isinstance(c, SettingChange) for c in changes)
    flight = dataclasses.replace(hold_flight, settings_changes=changes, wind_speed_mps=0.0)
    sc = Scenario.from_flight(flight)
    assert sc.wind_speed_mps == 0.8 and sc.wind_speed_changes == ((pytest.approx(30.0), 1.2),)
    assert sc.env_kwargs()["wind_speed_mps"] == 0.8
    named = FlightValidation(flight.name, sc, flight, summarize(flight), (), ())
    assert "the tunnel-speed setting changes during the run, not replayed: 1.2 m/s at 30.0 s" in format_validation(
        named
    )
    assert named.as_dict()["wind_speed_changes"] == [[pytest.approx(30.0), 1.2]]
    no_setting = dataclasses.replace(hold_flight, settings_changes=(), wind_speed_mps=None)
    with pytest.raises(ValueError, match="has no tunnel-speed setting"):
        Scenario.from_flight(no_setting)
    # set only during the run: flown from the start, and named; only after it: not replayable
    others = tuple(c for c in hold_flight.settings_changes if "speed_wind" not in c.var)
    late = dataclasses.replace(wind, t_s=base.start_s + 12.0, value=0.9)
    only_during = Scenario.from_flight(dataclasses.replace(hold_flight, settings_changes=(*others, late)))
    assert only_during.wind_speed_mps == 0.9 and only_during.wind_speed_changes == ((pytest.approx(12.0), 0.9),)
    after = dataclasses.replace(wind, t_s=base.end_s + 1.0)
    with pytest.raises(ValueError, match="sets no tunnel speed before the end of its NAV run"):
        Scenario.from_flight(dataclasses.replace(hold_flight, settings_changes=(*others, after)))


def test_compare_reports_band_tolerance_and_verdict(step_flight):
    log = summarize(step_flight)
    rows = {c.quantity: c for c in compare(log, [log, log])}
    c = rows["steady rms y"]
    assert c.log == pytest.approx(log.position.rms_mm[1]) and c.sim_mean == pytest.approx(c.log) and c.ok
    assert c.tolerance == pytest.approx(max(8.0, 0.35 * c.log))
    assert rows["throttle mean"].tolerance == 4.0 and rows["throttle mean"].tolerance_text == "4 points"
    assert any(q.startswith("step 1 (y +0.5 m) rise") for q in rows)
    empty = {c.quantity: c for c in compare(log, [])}
    assert empty["steady rms y"].sim_mean is None and empty["steady rms y"].ok is None
    # reported beside the log's without a verdict: the surface commands (% of full deflection)
    rudder = rows["rudder command std"]
    assert rudder.log == pytest.approx(100.0 * log.surface_commands.rudder.std) and rudder.unit == "% of full"
    assert rudder.tolerance is None and rudder.ok is None and rudder.tolerance_text == "reported"
    assert not rudder.scored and c.scored and rudder.as_dict()["scored"] is False
    assert rows["rudder command mean"].log == pytest.approx(100.0 * log.surface_commands.rudder.mean)
    assert rows["elevator command mean"].log == pytest.approx(100.0 * log.surface_commands.elevator.mean)
    # the integrators as shares of their clamp (the 13 July yaw integrator at -93 % of it)
    yaw = rows["yaw integrator mean"]
    assert yaw.log == pytest.approx(100.0 * log.attitude_integrators["yaw"].mean) and yaw.log < -80.0
    assert yaw.unit == "% of its clamp" and yaw.ok is None and not yaw.scored
    assert "pitch integrator mean" in rows and "roll integrator mean" not in rows
    # the flap line's phases, a simulated one taken within half a turn of the log's
    phase = rows["AHRS flap line: heading phase to pitch"]
    assert phase.log == pytest.approx(log.flap_line.heading_phase_deg) and phase.sim_mean == pytest.approx(phase.log)
    from baselines.replay import _nearest_turn

    assert _nearest_turn(179.0, -92.0) == pytest.approx(-181.0) and _nearest_turn(-181.0, -92.0) == -181.0
    assert _nearest_turn(10.0, 170.0) == 10.0 and _nearest_turn(-170.0, 170.0) == pytest.approx(190.0)
    # seeds scattered about half a turn from the log's phase: averaged about their circular mean
    # (175 and -175 deg are 10 deg apart, mean 180), that mean within half a turn of the log's
    spread = [
        dataclasses.replace(log, flap_line=dataclasses.replace(log.flap_line, heading_phase_deg=a))
        for a in (175.0, -175.0)
    ]
    phase = {c.quantity: c for c in compare(log, spread)}["AHRS flap line: heading phase to pitch"]
    assert phase.sim_mean == pytest.approx(_nearest_turn(180.0, log.flap_line.heading_phase_deg))
    assert phase.sim_p90 - phase.sim_p10 == pytest.approx(8.0)  # 10 deg apart, not 350


def test_reduced_validation_of_two_flights():
    """Two flights, four seeds each: the replays fly the logged schedule without crashing, and
    the figures the plant was identified on land within their tolerances (the full validation
    is ``python -m baselines.replay validate``). Four seeds, not two: the tolerances are for a
    mean over seeds, and two-seed means of the steps flight's x rms range over 49-59 mm (log
    43.5, bound 58.7)."""
    paths = [str(shipped_flights()[HOLD_08]), str(shipped_flights()[STEPS_08])]
    results = validate(paths, seeds=4, first_seed=500, workers=1, progress=False)
    assert [v.name for v in results] == [HOLD_08, STEPS_08]
    expected = {
        HOLD_08: (
            "throttle mean",
            "flap frequency",
            "battery sag",
            "steady rms x",
            "steady rms y",
            "lateral rms before the yaw D switch",
            "wing-axis tilt std",
            "pitch command std",
        ),
        STEPS_08: (
            "steady rms x",
            "heading std (tracking)",
            "throttle mean",
            "throttle creep",
            "flap frequency",
            "battery sag",
            "heading std (AHRS)",
            "step 1 (y +0.5 m) rise 10-90",
            "wing-axis tilt std",
            "pitch command std",
        ),
    }
    for v in results:
        assert v.crashes == 0, format_validation(v)
        rows = {c.quantity: c for c in v.comparisons}
        for q in expected[v.name]:
            assert rows[q].ok, f"{q}:\n{format_validation(v)}"
    # the flap line of the on-board attitude: the plant's rocking in phase puts the heading line
    # half a turn from pitch; the log's sits a quarter turn behind (reported, not counted)
    line = {c.quantity: c for c in results[1].comparisons}["AHRS flap line: heading phase to pitch"]
    assert line.ok is None and line.n_sim == 4 and abs(line.sim_mean - line.log) <= 180.0
    assert abs((line.sim_mean + 180.0) % 360.0 - 180.0) > 160.0 and -120.0 < line.log < -60.0
    for v in results:  # the replays log their surface commands too; reported, not counted
        rudder = {c.quantity: c for c in v.comparisons}["rudder command std"]
        assert rudder.ok is None and rudder.n_sim == 4 and 10.0 < rudder.sim_mean < 90.0
    for v in results:  # the start-up's figures: reported, not counted, the log's from its summary
        rows = {c.quantity: c for c in v.comparisons}
        su = v.log_summary.startup
        for name, value in (
            ("start-up: largest fore/aft deviation", 1000.0 * su.max_abs_deviation_x_m),
            ("start-up: largest lateral deviation", 1000.0 * su.max_abs_deviation_y_m),
            ("start-up: on-board pitch change", su.pitch_change_deg),
            ("start-up: elevator command over its steady mean", 100.0 * su.elevator_excess),
        ):
            assert rows[name].ok is None and rows[name].n_sim == 4 and rows[name].log == pytest.approx(value)
        # the replays start where the logs did and swing out by tenths of a metre, as they did
        assert 100.0 < rows["start-up: largest lateral deviation"].sim_mean < 1000.0
    scored = sum(c.ok is not None for v in results for c in v.comparisons)
    assert f"/{scored + 1} figures within tolerance in all" in summary_table(results, lateral_d_gain_effect(results))
    effect = lateral_d_gain_effect(results)
    assert effect is not None and effect.log == pytest.approx(44.2384 / 35.4192, rel=1e-3)
    # the tunnel of the day reaches the plant: on the PIV days' steadier tunnel (the plant's
    # defaults) the same replays wander less along and across the tunnel and pitch less about
    # their drift
    assert {v.scenario.tunnel for v in results} == {TUNING_DAYS_2016_07}
    (calm,) = validate(paths[:1], seeds=2, first_seed=500, workers=1, progress=False, tunnel="piv-days")
    rough, calm_rows = {c.quantity: c for c in results[0].comparisons}, {c.quantity: c for c in calm.comparisons}
    assert calm.scenario.tunnel == PIV_DAYS
    assert calm_rows["steady rms x"].sim_mean < 0.7 * rough["steady rms x"].sim_mean
    assert calm_rows["steady rms y"].sim_mean < 0.8 * rough["steady rms y"].sim_mean
    # (the pitch command's spread about its drift: the drift is the AHRS start-up error's)
    q = "pitch command std about its drift"
    assert calm_rows[q].sim_mean < 0.7 * rough[q].sim_mean
    with pytest.raises(ValueError, match="tunnel condition must be one of"):
        validate(paths[:1], seeds=1, tunnel="stormy")
    # the AHRS's start-up error drives the pitch command's climb and the wing axis's apparent
    # tilt: with a settled AHRS the same replays climb and tilt less
    (settled,) = validate(paths[1:], seeds=4, first_seed=500, workers=1, progress=False, ahrs_startup=False)
    start, still = {c.quantity: c for c in results[1].comparisons}, {c.quantity: c for c in settled.comparisons}
    assert settled.scenario.ahrs_startup_error_deg == (0.0, 0.0)
    assert "AHRS settled at control start" in format_validation(settled).splitlines()[0]
    head = format_validation(results[1]).splitlines()[0]
    assert "AHRS off by -15 / 0 deg" in head and "gyro-bias shift of 0 / -1 deg/s decaying in 22 s" in head
    doc = results[1].as_dict()
    assert doc["ahrs_startup_error_deg"] == [-15.0, 0.0] and doc["ahrs_startup_spread_deg"] == 2.0
    assert doc["ahrs_startup_bias_deg_s"] == [0.0, -1.0] and doc["ahrs_startup_bias_time_s"] == 22.0
    assert doc["ahrs_flapping_before_s"] == pytest.approx(1.5, abs=0.05)
    assert still["pitch command drift"].sim_mean < start["pitch command drift"].sim_mean - 1.0
    assert still["wing-axis tilt std"].sim_mean < 0.85 * start["wing-axis tilt std"].sim_mean


def test_tunnel_conditions_are_plant_arguments():
    from delfly_gym.plant.config import PlantConfig

    defaults = PlantConfig()
    assert PIV_DAYS.env_kwargs() == {
        "wind_drift": defaults.wind_drift,
        "wind_drift_time_s": defaults.wind_drift_time_s,
        "lateral_gust_floor_mps": defaults.lateral_gust_floor_mps,
        "lateral_gust_floor_time_s": defaults.lateral_gust_floor_time_s,
    }  # the PIV days are the calibrated defaults
    config = PlantConfig(wind_speed_mps=0.8, **TUNING_DAYS_2016_07.env_kwargs())
    assert (config.wind_drift, config.lateral_gust_floor_mps, config.lateral_gust_floor_time_s) == (0.05, 0.025, 2.0)
    assert config.lateral_meander_std_mps == 0.025  # the floor as the jet's meander
    assert tunnel_condition("tuning-days-2016-07") is TUNING_DAYS_2016_07
    for bad in ("calm", None, 3):
        with pytest.raises(ValueError, match="piv-days"):
            tunnel_condition(bad)
    assert tunnel_condition(PIV_DAYS) is PIV_DAYS
    with pytest.raises(ValueError, match="wind_drift must be in"):
        TunnelCondition("stormy", 0.5, 10.0, 0.04, "")
    with pytest.raises(TypeError, match="lateral_gust_floor_mps must be a number"):
        TunnelCondition("stormy", 0.05, 10.0, "0.04", "")
    with pytest.raises(ValueError, match=r"Scenario\.tunnel must be a TunnelCondition"):
        dataclasses.replace(Scenario.from_flight(read_flight(shipped_flights()[HOLD_08])), tunnel="piv-days")


def test_the_start_up_fit_recovers_the_logs_roll_climb(hold_flight, tmp_path):
    """``baselines.ahrs_startup``: the filter's response is 1 at the start and the closed form
    later; fitted to the 11 July 0.8 m/s hold flight's on-board roll it finds the start-up error
    the replay constant stands for (a climb of 16-19 deg) and, free, a weight near the plant's."""
    from baselines.ahrs_startup import filter_response, fit_startup
    from baselines.ahrs_startup import main as fit_main

    ahrs = AhrsParams()
    wn, zeta = 0.063 * 0.2, 0.9
    s, wd = zeta * wn, wn * math.sqrt(1.0 - zeta * zeta)
    t = np.array([0.0, 44.0, 164.0])
    expected = np.exp(-s * t) * (np.cos(wd * t) - s / wd * np.sin(wd * t))
    np.testing.assert_allclose(filter_response(t, ahrs), expected, rtol=1e-9, atol=1e-12)
    fixed = fit_startup(hold_flight)
    assert fixed.weight == 0.2 and -19.0 < fixed.startup_error_deg < -16.0 and fixed.rms_deg < 3.0
    assert fixed.flapping_start_s == pytest.approx(32.8, abs=0.1) and fixed.n_means > 100
    free = fit_startup(hold_flight, weight=None)
    assert 0.15 <= free.weight < 0.3 and free.rms_deg <= fixed.rms_deg + 1e-9
    assert fit_main([HOLD_08, "--json", "--figure", str(tmp_path / "fit.png")]) == 0
    assert (tmp_path / "fit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(SystemExit):
        fit_main(["--weight", "2"])


def test_the_pitch_fit_finds_the_gyro_bias_shift_of_the_hold_flight(hold_flight, capsys):
    """``--axis pitch``: the response to a shift alone is 0 at the start and (f12 + g1)(t) b0
    later; fitted to the 11 July 0.8 m/s hold flight's on-board pitch it finds the estimate
    right at the start (within 2 deg), a shift of -0.6 to -0.9 deg/s decaying in 15-35 s, with a
    residual under 2 deg (1.55; an error at release alone leaves 2.9, README)."""
    from baselines.ahrs_startup import fit_pitch_startup, pitch_response
    from baselines.ahrs_startup import main as fit_main
    from delfly_gym.plant.sensors import startup_transition

    ahrs = AhrsParams()
    assert pitch_response(np.array([0.0]), ahrs, 0.0, -1.0, 22.0)[0] == pytest.approx(0.0, abs=1e-12)
    _, f12, g1, _, _, _, _ = startup_transition(0.063, 0.9, 0.2, 22.0, 30.0)
    assert pitch_response(np.array([30.0]), ahrs, 0.0, -1.0, 22.0)[0] == pytest.approx(-(f12 + g1), rel=1e-12)
    fit = fit_pitch_startup(hold_flight)
    assert abs(fit.startup_error_deg) < 2.0 and -0.9 < fit.bias_shift_deg_s < -0.6 and 15.0 < fit.bias_time_s < 35.0
    assert fit.rms_deg < 2.0 and fit.n_means > 100 and fit.weight == 0.2
    assert fit_main([HOLD_08, "--axis", "pitch"]) == 0
    assert "gyro-bias shift [deg/s]" in capsys.readouterr().out


def test_a_log_without_the_speed_controls_mode_switches_at_the_campaigns_time():
    """The 13 July 09:46 log sends no DELFLY_SPEEDCTRL: its replay hands over from adaptation to
    correction at UNLOGGED_ADAPTATION_S (the mean of the logs that record it), not by a rule of
    the flight's (the firmware's switch is the operator's); a logged time is kept."""
    from baselines.replay import UNLOGGED_ADAPTATION_S

    unlogged = Scenario.from_flight(read_flight(shipped_flights()["16_07_13__09_46_07"]))
    assert unlogged.adaptation_s is None
    rule = unlogged.switch_rule()
    assert rule.min_adaptation_s == rule.max_adaptation_s == UNLOGGED_ADAPTATION_S == 7.9
    logged = Scenario.from_flight(read_flight(shipped_flights()[HOLD_08]))
    assert logged.switch_rule().min_adaptation_s == logged.switch_rule().max_adaptation_s == logged.adaptation_s
    times = [Scenario.from_flight(read_flight(p)).adaptation_s for p in shipped_flights().values()]
    assert UNLOGGED_ADAPTATION_S == pytest.approx(np.mean([t for t in times if t is not None]), abs=0.05)


def test_plant_overrides_for_the_validation():
    """``--set COMPONENT.FIELD=VALUE``: the named fields of the named components replaced (aero
    from the shipped fit), several per component; every mistake named."""
    from baselines.replay import main
    from delfly_gym.plant.actuators import AirframeParams
    from delfly_gym.plant.aero import AeroParams
    from delfly_gym.plant.overrides import plant_overrides

    out = plant_overrides(
        ["aero.rock_pitch_phase_rad=-1.5708", "aero.yaw_damping_nms=1e-3", "airframe.yaw_moment_bias_nm=2e-4"]
    )
    assert out["aero"] == dataclasses.replace(AeroParams.fitted(), rock_pitch_phase_rad=-1.5708, yaw_damping_nms=1e-3)
    assert out["airframe"] == AirframeParams(yaw_moment_bias_nm=2e-4) and set(out) == {"aero", "airframe"}
    assert plant_overrides([]) == {}
    for bad, match in (
        ("aero.rock_pitch_phase_rad", "COMPONENT.FIELD=VALUE"),
        ("rock_pitch_phase_rad=1", "COMPONENT.FIELD=VALUE"),
        ("tunnel.drift=1", "component must be one of"),
        ("aero.no_such=1", "no numeric field 'no_such'"),
        ("airframe.inertia_kgm2=1", "no numeric field"),
        ("aero.yaw_damping_nms=nan", "finite number"),
        ("aero.yaw_damping_nms=x", "finite number"),
        ("aero.rock_pitch_phase_rad=4", "rock_pitch_phase_rad must be in"),
        ("aero.yaw_damping_nms=-1", "yaw_damping_nms"),
        ("aero.yaw_moment_bias_nm=1e-3", "airframe.yaw_moment_bias_nm"),  # the airframe's is flown
    ):
        with pytest.raises(ValueError, match=match):
            plant_overrides([bad])
    with pytest.raises(SystemExit):
        main(["validate", "--set", "aero.no_such=1"])
    with pytest.raises(SystemExit):  # the flight's firmware sets it, not the plant
        main(["validate", "--set", "ahrs.rate_low_pass=5"])
    for bad in (["--ahrs-startup-error", "5"], ["--ahrs-startup-error=1,x"], ["--ahrs-startup-error=0,40"]):
        with pytest.raises(SystemExit):
            main(["validate", HOLD_08, "--seeds", "1", "--no-figures", *bad])
    with pytest.raises(SystemExit):
        main(["validate", "--ahrs-startup-error=-15,-4", "--settled-ahrs"])


def test_the_start_up_error_of_a_validation_can_be_chosen():
    """``validate(..., ahrs_startup_error_deg=...)`` (``--ahrs-startup-error``) starts every
    replay with that mean error: the replay flies it (its on-board pitch at the first sample
    sits the difference above the campaign's error's, same seed and draw), the tables and the
    JSON name it; a list is taken as the pair, a wrong one named before any flying."""
    path = [str(shipped_flights()[HOLD_08])]
    (v,) = validate(path, seeds=1, first_seed=500, workers=1, progress=False, ahrs_startup_error_deg=[-15.0, -4.0])
    (d,) = validate(path, seeds=1, first_seed=500, workers=1, progress=False)
    assert v.scenario.ahrs_startup_error_deg == (-15.0, -4.0) and v.as_dict()["ahrs_startup_error_deg"] == [-15.0, -4.0]
    assert "AHRS off by -15 / -4 deg" in format_validation(v).splitlines()[0]
    first = [r.replays[0].flight.attitude_pprz_rad.values[0] for r in (v, d)]
    assert math.degrees(first[0][1] - first[1][1]) == pytest.approx(-4.0, abs=1.0)
    assert math.degrees(first[0][0] - first[1][0]) == pytest.approx(0.0, abs=1.0)
    with pytest.raises(ValueError, match="ahrs_startup_error_deg"):
        validate(path, seeds=1, ahrs_startup_error_deg=(0.0, 40.0))
