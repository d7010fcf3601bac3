"""Tests of delfly_gym.flightlogs: the Paparazzi log reader, Flight, sampling and statistics.

Reference numbers marked "summary.json" are copied from the campaign's
flightlogs/ojf-2016-07/summary.json (computed from the same logs by the experimenters' analysis);
the logs themselves are the copies shipped in delfly_gym/flightlogs/data/ojf-2016-07.
"""

from __future__ import annotations

import ast
import dataclasses
import gzip
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from delfly_gym.flightlogs import (
    DenseTrace,
    LogFormatError,
    read_data,
    read_flight,
    read_log,
    sample_like_log,
    shipped_flights,
    summarize,
)
from delfly_gym.flightlogs.__main__ import main as cli_main
from delfly_gym.flightlogs.flight import INTEGRATOR_CLAMP, fuselage_from_pprz, pprz_from_fuselage, wing_axis_tilt

HOLD_V08 = "16_07_11__20_19_38"
HOLD_V12 = "16_07_11__20_27_19"
STEPS_A = "16_07_13__09_36_28"
NAMES = [HOLD_V08, HOLD_V12, STEPS_A, "16_07_13__09_46_07", "16_07_13__09_58_39"]


@pytest.fixture(scope="module")
def flights():
    return {name: read_flight(path) for name, path in shipped_flights().items()}


@pytest.fixture(scope="module")
def summaries(flights):
    return {name: summarize(f) for name, f in flights.items()}


def _at(series, t_s):
    """The sample logged at exactly t_s."""
    (i,) = np.nonzero(np.isclose(series.t_s, t_s, atol=1e-9, rtol=0))
    assert len(i) == 1, f"no single sample at t = {t_s}"
    return series.values[i[0]]


# --------------------------------------------------------------------------------------------
# shipped data and the reader
# --------------------------------------------------------------------------------------------


def test_shipped_flights_are_the_five_of_july_2016():
    shipped = shipped_flights()
    assert list(shipped) == NAMES
    for path in shipped.values():
        assert path.name.endswith(".log.gz") and path.is_file()
        assert path.with_name(path.name.replace(".log.gz", ".data.gz")).is_file()
    readme = next(iter(shipped.values())).with_name("README.md").read_text()
    assert "50bb921fc" in readme and "GPL-2.0-or-later" in readme


def test_log_xml_parts():
    cfg = read_log(shipped_flights()[HOLD_V08])
    ac = cfg.aircraft[124]
    assert ac.name == "DelFly_Optitrack"
    assert ac.defines["STABILIZATION_ATTITUDE.PSI_DGAIN"] == "0"
    assert ac.defines["DELFLY_CONTROL.PITCH_OFFSET"] == "70"
    assert ac.defines["DELFLY_GUIDANCE.LATERAL_PGAIN"] == "80"
    # the on-board index is one place off the settings-file order: checked on the tunnel speed
    assert ac.setting_at_index(66).var == "SPEED_FLOAT_OF_BFP(delfly_state.h.speed_wind)"
    assert ac.settings[65].shortname == "wind_speed" and ac.settings[65].index == 66
    assert ac.setting_at_index(15).var == "stabilization_gains.d.z"
    assert ac.setting_at_index(0) is None
    assert ac.block_name(6) == "Go to orange Tulip" and ac.block_name(10) == "Step right"
    fp = cfg.message("ROTORCRAFT_FP")
    assert fp.msg_class == "telemetry" and fp.field("carrot_north").alt_unit_coef == 0.00390625
    ds = cfg.message("DELFLY_STATE")
    assert [f.name for f in ds.fields[:4]] == ["est_status", "pos_x", "pos_y", "pos_z"]
    assert ds.field("est_status").values == ("OK", "ZERO_TIME", "ACC_SPIKE", "FLAPPING")
    assert cfg.message("ALIVE").field("md5sum").is_array


def test_data_decoded_with_the_flights_protocol():
    path = shipped_flights()[HOLD_V08]
    data = read_data(path.with_name(f"{HOLD_V08}.data.gz"), read_log(path))
    assert data.ac_id == 124
    # "11.830 124 DL_VALUE 66 0.799999": the echo of the wind-speed setting, same index as SETTING
    dl = data["DL_VALUE"]
    i = int(np.nonzero(np.isclose(dl.t_s, 11.830))[0][0])
    assert dl["index"][i] == 66 and dl["value"][i] == pytest.approx(0.799999)
    # "3.644 124 ALIVE 119,67,29,16,202,...": an array field
    alive = data["ALIVE"]
    assert alive["md5sum"].shape[1] == 16 and list(alive["md5sum"][0, :3]) == [119, 67, 29]
    # "5.120 124 AUTOPILOT_VERSION 50700 v5.7_devel-1011-g94c3682-dirty": a string field
    assert data["AUTOPILOT_VERSION"]["desc"][0] == "v5.7_devel-1011-g94c3682-dirty"
    assert len(data["PONG"]) > 0  # a message without fields


def test_values_worked_by_hand(flights):
    f = flights[HOLD_V08]
    # 100.309 124 DELFLY_STATE 0 3639 614 -16443 -15359 17280 7679 ... 56 0 9459 14.495009 9
    #   pos = (3639, 614, -16443) * 2^-13 m = (0.4442138671875, 0.074951171875, -2.0072021484375) m
    #   vel_x = -15359 * 2^-19 m/s = -0.029294967651367188 m/s; heading = 56 * 2^-12 rad = 0.013671875
    np.testing.assert_allclose(_at(f.position_m, 100.309), [0.4442138671875, 0.074951171875, -2.0072021484375])
    assert _at(f.velocity_mps, 100.309)[0] == pytest.approx(-0.029294967651367188)
    assert _at(f.heading_ahrs_rad, 100.309) == pytest.approx(0.013671875)
    assert _at(f.flap_freq_hz, 100.309) == pytest.approx(14.495009)
    # 100.356 124 ROTORCRAFT_TUNE_HOVER -82 192 -82 0 -451 -2024 8368 288 -983 -104
    #   throttle = 8368 / 9600 = 87.1666...%; body_phi = 288 * 2^-12 = 0.0703125 rad,
    #   body_theta = -983 * 2^-12 = -0.239990234375 rad, body_psi = -104 * 2^-12 = -0.025390625 rad
    assert _at(f.throttle_pct, 100.356) == pytest.approx(87.16666666666667)
    #   elevator command = cmd_pitch / 9600 = -451 / 9600, rudder = cmd_yaw / 9600 = -2024 / 9600
    assert _at(f.elevator_command, 100.356) == pytest.approx(-451 / 9600) == pytest.approx(-0.046979166666666666)
    assert _at(f.rudder_command, 100.356) == pytest.approx(-0.21083333333333334)
    np.testing.assert_allclose(_at(f.euler_pprz_rad, 100.356), [0.0703125, -0.239990234375, -0.025390625])
    # 100.743 124 STAB_ATTITUDE_INT 10389 1347 -20397 614 -965 -1405 0 -989 -691 30380 4124 -64210 ...
    #   integrators = sum_err_* * 2^-15 = (0.92712..., 0.12585..., -1.95953...), the clamp 100000 * 2^-15
    np.testing.assert_allclose(_at(f.attitude_integrators, 100.743), np.array([30380, 4124, -64210]) / 32768.0)
    assert INTEGRATOR_CLAMP == pytest.approx(3.0517578125)
    #   wing-axis tilt = asin(sin(0.0703125) cos(-0.23999)) = asin(0.0702546 * 0.9713403) = asin(0.0682411)
    #   = 0.0682942 rad
    assert _at(f.wing_axis_tilt_rad, 100.356) == pytest.approx(0.0682942, abs=1e-7)
    #   fuselage pitch at 70 deg offset: about -0.23999 + 1.22173 = 0.9817 rad (roll shifts it slightly)
    assert _at(f.euler_fus_rad, 100.356)[1] == pytest.approx(0.9817, abs=5e-3)
    # 100.378 124 ROTORCRAFT_FP ... carrot_east 2, carrot_north 128, carrot_up 512 (x 2^-8 m, ENU)
    #   set-point NED = (128/256, 2/256, -512/256) = (0.5, 0.0078125, -2.0) m
    np.testing.assert_allclose(_at(f.setpoint_m, 100.378), [0.5, 0.0078125, -2.0])
    # 100.377 124 ROTORCRAFT_STATUS 0 0 0 45 3 13 1 1 8 6 35 152: ap_mode 13 = NAV, in flight, motors on
    assert _at(f.ap_mode, 100.377) == 13 and _at(f.in_flight, 100.377) == 1 and _at(f.motors_on, 100.377) == 1
    # 100.142 124 DELFLY_SPEEDCTRL 2 4 ... 4009 8332 12.589004: mode CONTROL; cmd_pitch = 4009 * 2^-12
    #   = 0.978759765625 rad; cmd_throttle = 8332 / 9600 = 86.7916...%
    assert _at(f.speedctrl_mode, 100.142) == 2
    assert _at(f.cmd_pitch_rad, 100.142) == pytest.approx(0.978759765625)
    assert _at(f.speedctrl_cmd_throttle_pct, 100.142) == pytest.approx(86.79166666666667)
    # 60.638 124 ENERGY 3.6 0.757 5 2.7252: battery 3.6 V
    assert _at(f.battery_v, 60.638) == pytest.approx(3.6)
    # 100.310 124 ROTORCRAFT_NAV_STATUS 100 100 0.5 0.1 6 1 0: block 6
    assert _at(f.block, 100.310) == 6 and f.block_names[6] == "Go to orange Tulip"

    s = flights[STEPS_A]
    # 155.401 124 DELFLY_GUIDANCE 13 2 4096 81 -14336 ...: sp = (0.5, 81 * 2^-13 = 0.0098876953125, -1.75) m
    # 155.667 124 DELFLY_GUIDANCE 13 2 4096 0 -18432 ...:  sp = (0.5, 0, -2.25) m ("Step up": z down is +)
    np.testing.assert_allclose(_at(s.setpoint_m, 155.401), [0.5, 0.0098876953125, -1.75])
    np.testing.assert_allclose(_at(s.setpoint_m, 155.667), [0.5, 0.0, -2.25])
    # 155.469 124 GPS 3 0 0 -74 1740 ...: OptiTrack heading = -74 decideg = -7.4 deg = -0.12915436 rad
    assert _at(s.heading_optitrack_rad, 155.469) == pytest.approx(math.radians(-7.4))


def test_settings_changes_and_tunnel_speed(flights):
    f = flights[HOLD_V08]
    # 107.452 124 SETTING 15 124 200.  -> the yaw attitude D gain, 0 at take-off (airframe define)
    change = [c for c in f.settings_changes if c.var == "stabilization_gains.d.z"]
    assert len(change) == 1
    assert (change[0].t_s, change[0].index, change[0].value) == (107.452, 15, 200.0)
    assert f.gains["STABILIZATION_ATTITUDE.PSI_DGAIN"] == "0"
    # 11.811 124 SETTING 66 124 0.8 -> the tunnel-speed setting
    assert [(c.t_s, c.index, c.value) for c in f.settings_changes if "speed_wind" in c.var] == [(11.811, 66, 0.8)]
    assert f.wind_speed_mps == 0.8 and flights[HOLD_V12].wind_speed_mps == 1.2
    assert math.degrees(f.pitch_offset_rad) == pytest.approx(70.0)
    assert math.degrees(flights[HOLD_V12].pitch_offset_rad) == pytest.approx(50.0)


def test_step_schedule_of_a_step_flight(flights):
    f = flights[STEPS_A]
    sched = [(t, tuple(round(v, 4) for v in sp)) for t, sp in f.setpoint_schedule]
    assert sched == [
        (0.637, (0.0, 0.0, 0.0)),
        (62.138, (0.5, 0.0099, -1.75)),
        (155.667, (0.5, 0.0, -2.25)),
        (186.159, (0.5, 0.0099, -1.75)),
        (207.928, (1.0, 0.0, -1.75)),
        (239.168, (0.5, 0.0099, -1.75)),
    ]
    assert [(b.t_s, b.block, b.name) for b in f.block_changes] == [(155.37, 8, "Step up"), (207.84, 9, "Step forward")]


def test_plain_and_gzip_read_the_same(tmp_path, flights):
    src = shipped_flights()[HOLD_V08]
    for suffix in (".log", ".data"):
        gz = src.with_name(HOLD_V08 + suffix + ".gz")
        (tmp_path / (HOLD_V08 + suffix)).write_bytes(gzip.decompress(gz.read_bytes()))
    plain = read_flight(tmp_path / (HOLD_V08 + ".log"))
    np.testing.assert_array_equal(plain.position_m.values, flights[HOLD_V08].position_m.values)
    assert plain.settings_changes == flights[HOLD_V08].settings_changes


# --------------------------------------------------------------------------------------------
# corrupt files
# --------------------------------------------------------------------------------------------


def _copy_log(tmp_path: Path) -> tuple[Path, list[str]]:
    src = shipped_flights()[HOLD_V08]
    log = tmp_path / "f.log"
    log.write_bytes(gzip.decompress(src.read_bytes()))
    lines = gzip.decompress(src.with_name(HOLD_V08 + ".data.gz").read_bytes()).decode().splitlines()
    return log, lines[:400]


def test_corrupt_data_line_names_file_and_line(tmp_path):
    log, lines = _copy_log(tmp_path)
    lines[99] = "25.000 124 DELFLY_STATE 0 1 2"  # too few fields
    (tmp_path / "f.data").write_text("\n".join(lines))
    with pytest.raises(LogFormatError, match=r"f\.data, line 100: DELFLY_STATE has 3 fields") as exc:
        read_flight(log)
    assert exc.value.line == 100 and isinstance(exc.value, ValueError)
    lines[99] = "25.000 124 ENERGY 3.x 0. 0 0."
    (tmp_path / "f.data").write_text("\n".join(lines))
    with pytest.raises(LogFormatError, match=r"line 100: field bat \(float\)"):
        read_flight(log)
    lines[99] = "25.000 124 NO_SUCH_MESSAGE 1 2"
    (tmp_path / "f.data").write_text("\n".join(lines))
    with pytest.raises(LogFormatError, match="line 100: message NO_SUCH_MESSAGE is not in the protocol"):
        read_flight(log)


def test_corrupt_or_missing_files(tmp_path):
    log, lines = _copy_log(tmp_path)
    with pytest.raises(LogFormatError, match=r"no \.data file beside it"):
        read_flight(log)
    good = gzip.compress("\n".join(lines).encode())
    (tmp_path / "f.data.gz").write_bytes(good[: len(good) // 2])  # truncated gzip
    with pytest.raises(LogFormatError, match=r"f\.data\.gz.*corrupt"):
        read_flight(log)
    bad = tmp_path / "bad.log"
    text = log.read_text().splitlines()
    text[9] = text[9].replace(">", "", 1) + "<<"
    bad.write_text("\n".join(text))
    with pytest.raises(LogFormatError, match=r"bad\.log, line \d+: not well-formed"):
        read_log(bad)
    with pytest.raises(LogFormatError, match="cannot open"):
        read_log(tmp_path / "missing.log")


# --------------------------------------------------------------------------------------------
# attitude conversion
# --------------------------------------------------------------------------------------------


def test_fuselage_from_pprz_by_hand():
    # pure pitch: the fuselage is the Paparazzi frame pitched up by the offset: -10 deg + 70 deg = 60 deg
    fus = fuselage_from_pprz(np.radians([[0.0, -10.0, 0.0]]), math.radians(70.0))
    np.testing.assert_allclose(np.degrees(fus), [[0.0, 60.0, 0.0]], atol=1e-9)
    # yaw only: heading unchanged, pitch = offset
    fus = fuselage_from_pprz(np.radians([[0.0, 0.0, 20.0]]), math.radians(50.0))
    np.testing.assert_allclose(np.degrees(fus), [[0.0, 50.0, 20.0]], atol=1e-9)
    # round trip and invariance of the wing-axis tilt
    e = np.radians([[7.0, -12.0, -5.0], [-3.0, 4.0, 30.0]])
    np.testing.assert_allclose(pprz_from_fuselage(fuselage_from_pprz(e, 1.2), 1.2), e, atol=1e-12)
    np.testing.assert_allclose(wing_axis_tilt(fuselage_from_pprz(e, 1.2)), wing_axis_tilt(e), atol=1e-12)


# --------------------------------------------------------------------------------------------
# statistics on synthetic traces with known answers
# --------------------------------------------------------------------------------------------

DT = 0.005


def _trace(duration_s: float = 117.0, **override) -> DenseTrace:
    t = np.linspace(0.0, duration_s, round(duration_s / DT) + 1)
    n = len(t)
    sp = np.tile([0.5, 0.0, -1.75], (n, 1))
    kw = {
        "t_s": t,
        "position_m": sp.copy(),
        "setpoint_m": sp,
        "euler_fus_rad": np.tile(np.radians([2.0, 60.0, 0.0]), (n, 1)),
        "throttle_pct": np.full(n, 85.0),
        "flap_freq_hz": np.full(n, 14.5),
        "battery_v": np.full(n, 3.7),
    }
    kw.update(override)
    return DenseTrace(**kw)


def _summary(trace: DenseTrace):
    return summarize(sample_like_log(trace, pitch_offset_rad=math.radians(70.0)))


def test_sinusoid_rms_and_sampling():
    t = np.linspace(0.0, 117.0, round(117.0 / DT) + 1)
    pos = np.tile([0.5, 0.0, -1.75], (len(t), 1))
    pos[:, 0] += 0.040 * np.sin(2 * np.pi * 0.1 * t)  # 40 mm amplitude: rms 40 / sqrt(2) = 28.28 mm
    flight = sample_like_log(_trace(position_m=pos, battery_v=3.74 - 0.001 * t), pitch_offset_rad=math.radians(70))
    assert np.allclose(np.diff(flight.position_m.t_s), 0.25) and np.allclose(np.diff(flight.throttle_pct.t_s), 0.1)
    assert np.allclose(np.diff(flight.battery_v.t_s), 3.0)
    assert set(np.round(flight.battery_v.values, 6)) <= {3.6, 3.7}  # quantised to 0.1 V
    s = summarize(flight)
    # NAV and control from t = 0: steady from 15 s to 117 - 2 = 115 s, 401 samples, 10 periods
    assert s.steady_segments_s == ((15.0, 115.0),) and s.position.n_samples == 401
    assert s.position.rms_mm[0] == pytest.approx(40.0 / math.sqrt(2), rel=2e-3)
    assert s.position.rms_mm[1] == 0.0 and s.kind == "hold"
    # fuselage (2, 60, 0) deg: Paparazzi pitch about 60 - 70 = -10 deg; wing-axis tilt
    # asin(sin 2 deg cos 60 deg) = 0.99985 deg
    assert s.attitude_deg["the_f"].mean == pytest.approx(60.0) and s.attitude_deg["the_p"].mean == pytest.approx(
        -10, abs=0.05
    )
    assert s.attitude_deg["wing_axis_tilt"].mean == pytest.approx(0.99985, abs=1e-5)
    json.dumps(s.to_dict(), allow_nan=False)


def test_piv_ready_share_known_case():
    t = np.linspace(0.0, 117.0, round(117.0 / DT) + 1)
    pos = np.tile([0.5, 0.0, -1.75], (len(t), 1))
    pos[t >= 65.0 - 1e-9, 1] += 0.030  # 30 mm off in y from t = 65 s
    s = _summary(_trace(position_m=pos))
    # steady samples t_i = 15 + 0.25 i, i = 0..400; windows for i = 0..393, each [t_i, t_i + 2 s] = 9
    # samples; ready iff at most 6 of the 9 are 30 mm off (30 sqrt(m / 9) < 25 -> m <= 6), i.e. the
    # window's last sample index i + 8 <= 200 + 5 -> i <= 197: 198 of 394 windows
    assert s.position.piv_ready_n_windows == 394
    assert s.position.piv_ready_share == pytest.approx(198 / 394)


def test_step_response_first_and_second_order():
    t = np.linspace(0.0, 117.0, round(117.0 / DT) + 1)
    sp = np.tile([0.5, 0.0, -1.75], (len(t), 1))
    pos = sp.copy()
    after = t >= 50.0 - 1e-9
    sp[after, 0] = 1.0
    tau = 2.0
    pos[after, 0] = 0.5 + 0.5 * (1.0 - np.exp(-(t[after] - 50.0) / tau))  # first order, tau = 2 s
    (step,) = _summary(_trace(position_m=pos, setpoint_m=sp)).steps
    # the command lies between the samples at 49.75 (old) and 50.0 (new): t_cmd = 49.875 s
    assert step.t_cmd_s == pytest.approx(49.875) and step.axis == "x" and step.step_m == pytest.approx(0.5)
    assert step.rise_10_90_s == pytest.approx(tau * math.log(9.0), abs=0.03)  # 4.394 s
    assert step.t50_s == pytest.approx(0.125 + tau * math.log(2.0), abs=0.02)
    assert step.overshoot_pct == 0.0 and step.complete and step.hold_s == pytest.approx(117.0 - 49.875)
    # within 5 % after tau ln 20 = 5.99 s: first sample at or after 50 + 5.99 -> 56.0 s
    assert step.settle_5pct_s == pytest.approx(56.0 - 49.875)
    assert step.cross_axis_max_dev_mm == {"y": 0.0, "z": 0.0}

    zeta, wn = 0.5, 1.0  # second order: overshoot exp(-pi zeta / sqrt(1 - zeta^2)) = 16.30 %
    wd, tt = wn * math.sqrt(1 - zeta**2), t[after] - 50.0
    pos[after, 0] = 0.5 + 0.5 * (
        1 - np.exp(-zeta * wn * tt) * (np.cos(wd * tt) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * tt))
    )
    (step,) = _summary(_trace(position_m=pos, setpoint_m=sp)).steps
    assert step.overshoot_pct == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=0.3)


def test_integrators_as_shares_of_their_clamp():
    """The attitude-loop integrators: sampled at 2 Hz as STAB_ATTITUDE_INT; per axis the steady
    samples' mean and std as fractions of the clamp and the share at it; a NaN column (the
    plant's missing roll integrator) is left out."""
    t = np.linspace(0.0, 117.0, round(117.0 / DT) + 1)
    n = len(t)
    clamp = INTEGRATOR_CLAMP
    pitch = np.full(n, 0.25 * clamp)
    yaw = np.where(t < 66.0, -clamp, -0.5 * clamp)  # steady 15-115 s: 51 s at the clamp, 49 s at half
    integ = np.column_stack([np.full(n, np.nan), pitch, yaw])
    flight = sample_like_log(_trace(attitude_integrators=integ), pitch_offset_rad=math.radians(70))
    assert np.allclose(np.diff(flight.attitude_integrators.t_s), 0.5)
    ints = summarize(flight).attitude_integrators
    assert set(ints) == {"pitch", "yaw"}
    assert ints["pitch"].mean == pytest.approx(0.25) and ints["pitch"].std == pytest.approx(0.0, abs=1e-12)
    assert ints["pitch"].at_clamp == 0.0
    # steady samples at 2 Hz from 15 to 115 s (201): 15-65.5 at the clamp (102), 66-115 at half (99)
    assert ints["yaw"].n == 201 and ints["yaw"].at_clamp == pytest.approx(102 / 201)
    assert ints["yaw"].mean == pytest.approx(-(102 + 0.5 * 99) / 201)
    assert summarize(sample_like_log(_trace(), pitch_offset_rad=1.2)).attitude_integrators is None


@pytest.mark.parametrize("flap_hz", [14.5, 15.6, 13.3])
def test_flap_line_phases_between_the_attitude_axes(flap_hz):
    """A flap-frequency tone in the on-board attitude, sampled at 10 Hz (aliased to 4.5, 4.4 and
    3.3 Hz; 15.6 Hz folds over the Nyquist frequency, which mirrors the phases): heading 60 deg
    ahead of pitch and roll 30 deg behind, with slow wander and noise beside it, give those
    phases back (in (-180, 180]) and a coherence near 1."""
    t = np.linspace(0.0, 117.0, round(117.0 / DT) + 1)
    rng = np.random.default_rng(1)
    w = 2.0 * np.pi * flap_hz * t
    pitch = -0.15 + 0.03 * np.sin(w) + 0.02 * np.sin(2 * np.pi * 0.05 * t)
    heading = 0.1 + 0.05 * np.sin(w + math.radians(60.0)) + 0.003 * rng.standard_normal(len(t))
    roll = 0.04 * np.sin(w - math.radians(30.0)) + 0.002 * rng.standard_normal(len(t))
    euler = fuselage_from_pprz(np.column_stack([roll, pitch, heading]), math.radians(70.0))
    line = _summary(_trace(euler_fus_rad=euler, flap_freq_hz=np.full(len(t), flap_hz))).flap_line
    assert line.alias_hz == pytest.approx(abs(flap_hz - 10.0 * round(flap_hz / 10.0)), abs=0.051)  # 0.1 Hz bins
    assert line.heading_phase_deg == pytest.approx(60.0, abs=3.0)
    assert line.roll_phase_deg == pytest.approx(-30.0, abs=3.0)
    assert line.heading_coherence > 0.95 and line.roll_coherence > 0.95
    assert line.n_windows == 19  # 100 s of steady samples: 19 windows of 10 s at half overlap


def test_surface_commands_their_spread_and_the_spread_of_their_1_s_means():
    """A rudder command of a 4.5 Hz tone (amplitude 0.3: the aliased flap jitter, std 0.3 / sqrt 2)
    on a square wave of +-0.05 with a 20 s period: the 10 Hz samples' std combines both, the 1 s
    means keep the square wave (std 0.05) and lose the tone (a 1 s mean of 4.5 Hz keeps sin(pi 4.5)
    / (pi 4.5) ~ 7 % of it); mean -0.1 as the offset. The elevator: a constant, std 0."""
    from delfly_gym.flightlogs.statistics import bin_means_std

    t = np.linspace(0.0, 117.0, round(117.0 / DT) + 1)
    square = 0.05 * np.sign(np.sin(2 * np.pi * t / 20.0 + 1e-9))
    rudder = -0.1 + square + 0.3 * np.sin(2 * np.pi * 4.5 * t + 0.3)
    s = _summary(_trace(rudder_command=rudder, elevator_command=np.full(len(t), 0.04)))
    sc = s.surface_commands
    assert sc.elevator.mean == pytest.approx(0.04) and sc.elevator.std == pytest.approx(0.0, abs=1e-12)
    assert sc.elevator_1s_std == pytest.approx(0.0, abs=1e-12)
    assert sc.rudder.mean == pytest.approx(-0.1, abs=0.01)
    assert sc.rudder.std == pytest.approx(math.hypot(0.05, 0.3 / math.sqrt(2)), rel=0.03)
    assert sc.rudder_1s_std == pytest.approx(0.05, rel=0.1)
    assert _summary(_trace()).surface_commands is None  # a trace without them
    # the bins: consecutive 1 s from the first time; a bin short of 80 % of its samples is left out
    t10 = np.arange(0.0, 4.0, 0.1)
    v = np.repeat([1.0, 2.0, 3.0, 4.0], 10)
    assert bin_means_std(t10, v) == pytest.approx(np.std([1.0, 2.0, 3.0, 4.0]))
    keep = np.r_[np.arange(0, 30), np.arange(33, 40)]  # the last bin keeps 7 of 10 samples
    assert bin_means_std(t10[keep], v[keep]) == pytest.approx(np.std([1.0, 2.0, 3.0]))
    assert math.isnan(bin_means_std(t10[:12], v[:12]))  # one full bin only
    # unsorted times are sorted, non-finite samples left out, no positive interval gives NaN
    shuffled = np.random.default_rng(0).permutation(len(t10))
    assert bin_means_std(t10[shuffled], v[shuffled]) == pytest.approx(np.std([1.0, 2.0, 3.0, 4.0]))
    holed = v.copy()
    holed[5] = math.nan
    assert bin_means_std(t10, holed) == pytest.approx(np.std([1.0, 2.0, 3.0, 4.0]))
    assert math.isnan(bin_means_std(np.zeros(20), np.ones(20)))


def test_startup_figures_of_a_known_launch():
    """NAV from 20 s (reported every 1.5 s: seen from 21 s, the run's start t0; the ADAPT phase
    until 30 s): a launch 0.3 m downstream of the set-point that decays with a 2 s time constant
    while a 0.5 m lateral swing (sin, 0.25 Hz) fades the same way; the on-board pitch falls by
    0.4 deg/s for the first 15 s of NAV, then holds; the elevator command is 0.14 for the first
    5 s of NAV and 0.04 after. At t0 (1 s into NAV) the largest |d| x is 0.3 exp(-1/2) and the
    largest |d| y the swing's crest there, 0.5 exp(-1/2) (both fall after it); the pitch change
    from [t0, t0 + 2) (0.4 to 1.2 deg down, mean 0.8) to [t0 + 15, t0 + 25] (6 deg down) is -5.2
    deg; the elevator over [t0, t0 + 5) holds 4 s at 0.14 and 1 s at 0.04: 0.08 over its steady
    0.04. Before NAV the vehicle sat elsewhere (it counts for nothing)."""
    from delfly_gym.flightlogs.statistics import SummaryConfig, startup_stats, timeline

    t = np.linspace(0.0, 117.0, round(117.0 / DT) + 1)
    run = np.clip(t - 20.0, 0.0, None)
    decay = np.exp(-run / 2.0)
    pos = np.tile([0.5, 0.0, -1.75], (len(t), 1))
    pos[:, 0] += np.where(t < 20.0, 0.9, -0.3 * decay)
    pos[:, 1] += np.where(t < 20.0, 0.9, 0.5 * np.sin(2 * np.pi * 0.25 * run) * decay)
    euler = np.tile(np.radians([0.0, 60.0, 0.0]), (len(t), 1))
    euler[:, 1] -= np.radians(0.4 * np.clip(run, 0.0, 15.0))
    elevator = np.where((t >= 20.0) & (run < 5.0), 0.14, 0.04)
    ap = np.where(t < 20.0, 14, 13)
    sc = np.where(t < 30.0, 3, 2)
    trace = _trace(
        position_m=pos,
        euler_fus_rad=euler,
        elevator_command=elevator,
        rudder_command=np.zeros(len(t)),
        ap_mode=ap,
        speedctrl_mode=sc,
    )
    su = _summary(trace).startup
    assert su is not None and su.start_s == pytest.approx(21.0) and su.window_s == 15.0
    assert su.pitch_late_s == (15.0, 25.0) and su.elevator_window_s == 5.0
    assert su.max_abs_deviation_x_m == pytest.approx(0.3 * math.exp(-0.5), rel=1e-3)
    assert su.max_abs_deviation_y_m == pytest.approx(0.5 * math.exp(-0.5), rel=1e-3)
    assert su.pitch_change_deg == pytest.approx(-5.2, abs=0.05)  # the Paparazzi frame's pitch
    assert su.elevator_excess == pytest.approx(0.08, abs=2e-3)
    # non-finite elevator samples are left out (a 1 s hole in the 0.14 part: 3 s at 0.14 and 1 s
    # at 0.04 remain, 0.075 over the steady mean); without the elevator or the rudder command: None
    holed = elevator.copy()
    holed[(t > 21.45) & (t < 22.45)] = math.nan
    assert _summary(dataclasses.replace(trace, elevator_command=holed)).startup.elevator_excess == pytest.approx(
        0.075, abs=2e-3
    )
    assert _summary(dataclasses.replace(trace, elevator_command=None)).startup.elevator_excess is None
    assert _summary(dataclasses.replace(trace, rudder_command=None)).startup.elevator_excess is None
    # a run shorter than the late pitch window (25 s), or none at all: no start-up figures
    short = np.arange(round(44.0 / DT) + 1) * DT
    assert _summary(_trace(duration_s=44.0, ap_mode=np.where(short < 20.0, 14, 13))).startup is None
    assert _summary(_trace(duration_s=30.0, ap_mode=np.full(6001, 14))).startup is None  # never in NAV
    flight = sample_like_log(trace, pitch_offset_rad=math.radians(70.0))
    with pytest.raises(ValueError, match="startup_pitch_s"):
        startup_stats(flight, timeline(flight), None, SummaryConfig(startup_pitch_s=(1.0, 25.0)))


def test_throttle_ramp_drift_and_battery_sag():
    t = np.linspace(0.0, 117.0, round(117.0 / DT) + 1)
    # throttle 80 % + 0.05 %/s = 3 %/min; battery 3.96 V - 0.1 V/min, sampled every 3 s in 0.1 V
    # steps truncated as the firmware truncates (3.9 V until 36 s, 3.8 V until 96 s, then 3.7 V)
    s = _summary(_trace(throttle_pct=80.0 + 0.05 * t, flap_freq_hz=14.0 + 0.002 * t, battery_v=3.96 - t / 600.0))
    assert s.throttle_flap.throttle_drift_pct_per_min == pytest.approx(3.0, rel=1e-3)
    assert s.throttle_flap.flap_freq_drift_hz_per_min == pytest.approx(0.12, rel=1e-3)
    # steady 15..115 s (+ the 10 Hz samples up to the next position sample): mean throttle 80 + 0.05 * 65.1
    assert s.throttle_flap.throttle_pct.mean == pytest.approx(80.0 + 0.05 * 65.1, abs=0.01)
    readings_t = np.arange(0.0, 117.1, 3.0)
    readings = np.where(readings_t <= 36.0, 3.9, np.where(readings_t <= 96.0, 3.8, 3.7))
    assert s.battery.sag_v_per_min == pytest.approx(60.0 * np.polyfit(readings_t, readings, 1)[0], rel=1e-9)
    assert s.battery.sag_v_per_min == pytest.approx(-0.1, abs=0.02)
    assert s.battery.v_start_ctrl == pytest.approx(3.9) and s.battery.v_end_ctrl == pytest.approx(3.7)
    assert s.battery.ctrl_duration_s == pytest.approx(117.0)


def test_pitch_command_drift_and_spread_about_it():
    """A pitch command climbing 6 deg/min with a 2 deg sine on top: its drift is the climb and
    its spread about the drift the sine's rms (2 / sqrt 2 deg); the plain std holds both."""
    t = np.linspace(0.0, 117.0, round(117.0 / DT) + 1)
    cmd = np.radians(60.0 + 0.1 * t + 2.0 * np.sin(2 * np.pi * 0.2 * t))  # 0.1 deg/s = 6 deg/min
    s = _summary(_trace(cmd_pitch_rad=cmd))
    pc = s.pitch_command
    assert pc is not None and pc.n == s.attitude_deg["cmd_pitch"].n > 100
    # least squares over the steady 15-115 s: the sine's 20 whole periods still tilt the line by
    # -12 A / (2 pi f T^2) = -0.0019 deg/s, i.e. -0.115 deg/min
    assert pc.drift_deg_per_min == pytest.approx(6.0 - 60.0 * 12.0 * 2.0 / (2 * math.pi * 0.2 * 100.0**2), abs=0.02)
    assert pc.detrended_std_deg == pytest.approx(2.0 / math.sqrt(2.0), rel=0.02)
    # the plain std holds both: a 10 deg climb over 100 s (std 10 / sqrt 12) and the sine
    assert s.attitude_deg["cmd_pitch"].std == pytest.approx(
        math.hypot(10.0 / math.sqrt(12.0), math.sqrt(2.0)), rel=0.03
    )
    assert _summary(_trace()).pitch_command is None  # no command logged


def test_modes_gate_the_steady_segments():
    t = np.linspace(0.0, 117.0, round(117.0 / DT) + 1)
    ap = np.where(t < 20.0, 14, 13)  # NAV from 20 s; reported every 1.5 s -> seen from 21.0 s
    sc = np.where(t < 30.0, 3, 2)  # speed control adapts until 30 s; reported at 2 Hz
    s = _summary(_trace(ap_mode=ap, speedctrl_mode=sc))
    assert s.nav_interval_s == (21.0, 117.0) and s.control_interval_s == (30.0, 117.0)
    assert s.steady_segments_s == ((45.0, 115.0),)


def test_flight_never_in_nav_gives_empty_figures():
    s = _summary(_trace(duration_s=30.0, ap_mode=np.full(6001, 14)))
    assert s.nav_interval_s is None and s.steady_segments_s == () and s.position.n_samples == 0
    assert s.battery.v_start_ctrl is None and s.steps == ()
    out = s.to_dict()
    assert out["position"]["rms_mm"] == [None, None, None]
    json.dumps(out, allow_nan=False)


# --------------------------------------------------------------------------------------------
# the shipped flights against summary.json
# --------------------------------------------------------------------------------------------

# From summary.json (flightlogs/ojf-2016-07), per flight: steady rms (x, y, z) mm, samples, duration s,
# PIV-ready share and windows, steady segments s, rms with 10 s settling, PIV share with 25 s
# settling, std of phi_f, the_f, psi_f, wing_axis_tilt (deg), mean the_f (deg), throttle mean / std
# (%) / drift (%/min), flap mean / std (Hz) / drift (Hz/min), battery start / end (V) / sag (V/min),
# steps (t_cmd s, axis, rise 10-90 s, overshoot %, settle 5 % s, complete), yaw D split rms.
REFERENCE = {
    "16_07_11__20_19_38": {
        "rms_mm": [55.3485, 58.3203, 19.5492],
        "n_samples": 450,
        "duration_s": 112.255,
        "piv_ready_share": 0.0451,
        "piv_ready_n_windows": 443,
        "segments_s": [[56.556, 168.811]],
        "rms_10s_mm": [55.812, 58.1304, 21.8326],
        "piv_25s": 0.0496,
        "att_std_deg": [10.3466, 3.4458, 9.691, 5.062],
        "the_f_mean_deg": 58.6785,
        "throttle": [87.4471, 1.974, 3.3999],
        "flap": [14.5335, 0.1674, 0.115],
        "battery": [3.6, 3.4, -0.107],
        "steps": [],
        "yaw_split_rms_mm": [[29.3232, 44.2384, 10.3062], [77.695, 53.7482, 27.321]],
    },
    "16_07_11__20_27_19": {
        "rms_mm": [22.518, 69.2106, 14.141],
        "n_samples": 627,
        "duration_s": 156.503,
        "piv_ready_share": 0.0403,
        "piv_ready_n_windows": 620,
        "segments_s": [[78.833, 235.336]],
        "rms_10s_mm": [22.2697, 70.417, 14.0087],
        "piv_25s": 0.0397,
        "att_std_deg": [6.5889, 5.5897, 6.6187, 4.4216],
        "the_f_mean_deg": 45.4233,
        "throttle": [79.3595, 1.8574, 2.3138],
        "flap": [13.2798, 0.1014, 0.0329],
        "battery": [3.7, 3.4, -0.095],
        "steps": [],
        "yaw_split_rms_mm": [[18.3021, 65.5765, 11.0308], [24.7952, 71.7823, 15.3049]],
    },
    "16_07_13__09_36_28": {
        "rms_mm": [26.7803, 81.2601, 14.3454],
        "n_samples": 175,
        "duration_s": 43.008,
        "piv_ready_share": 0.3182,
        "piv_ready_n_windows": 154,
        "segments_s": [[79.548, 84.286], [119.787, 153.556], [201.293, 205.794]],
        "rms_10s_mm": [54.3876, 100.3072, 14.4542],
        "piv_25s": 0.4111,
        "att_std_deg": [8.0585, 2.1753, 4.4719, 4.1326],
        "the_f_mean_deg": 57.9584,
        "throttle": [88.3631, 1.8393, 3.3223],
        "flap": [14.5864, 0.1376, 0.1141],
        "battery": [3.6, 3.3, -0.1159],
        "steps": [
            [155.679, "z", 3.3203, 3.0762, 4.611, True],
            [186.1765, "z", 3.1262, 7.666, 7.1185, True],
            [207.928, "x", 2.9899, 41.9678, None, True],
            [239.173, "x", 2.6882, 164.6973, None, False],
        ],
    },
    "16_07_13__09_46_07": {
        "rms_mm": [54.0657, 39.435, 28.0066],
        "n_samples": 381,
        "duration_s": 94.478,
        "piv_ready_share": 0.225,
        "piv_ready_n_windows": 360,
        "segments_s": [[141.484, 187.98], [251.481, 291.48], [339.751, 347.734]],
        "rms_10s_mm": [73.556, 52.9801, 39.6712],
        "piv_25s": 0.3189,
        "att_std_deg": [10.1851, 1.8657, 6.8932, 5.0958],
        "the_f_mean_deg": 59.1742,
        "throttle": [89.3585, 3.1925, 2.747],
        "flap": [14.5938, 0.2018, 0.0528],
        "battery": [3.6, 3.3, -0.0705],
        "steps": [
            [190.116, "x", 4.2451, 38.3301, 40.865, True],
            [236.365, "x", 4.2154, 37.4512, 54.116, True],
            [293.8555, "y", 2.4933, 31.0336, 28.8885, True],
            [324.3635, "y", 1.3359, 39.3773, None, True],
        ],
    },
    "16_07_13__09_58_39": {
        "rms_mm": [43.5383, 35.4192, 12.632],
        "n_samples": 293,
        "duration_s": 72.729,
        "piv_ready_share": 0.2258,
        "piv_ready_n_windows": 279,
        "segments_s": [[105.959, 131.196], [179.468, 226.96]],
        "rms_10s_mm": [43.2782, 48.1434, 12.6692],
        "piv_25s": 0.303,
        "att_std_deg": [9.3971, 3.2363, 6.7431, 4.3799],
        "the_f_mean_deg": 57.5804,
        "throttle": [89.6862, 1.7737, 2.4207],
        "flap": [14.6595, 0.213, 0.0251],
        "battery": [3.6, 3.4, -0.0935],
        "steps": [[133.5735, "y", 2.8063, 46.2516, 30.1245, True], [164.324, "y", 1.6621, 41.0212, None, True]],
    },
}
ROUND = 5e-5 + 1e-9  # half a unit of summary.json's 4th decimal
ANGLE = 2e-4  # summary.json used 0.0139882 deg/LSB, 1.9 ppm below the exact 2^-12 rad (see statistics.py)


@pytest.mark.parametrize("name", NAMES)
def test_statistics_agree_with_summary_json(name, summaries):
    ref, s = REFERENCE[name], summaries[name]
    p = s.position
    np.testing.assert_allclose(p.rms_mm, ref["rms_mm"], atol=ROUND, rtol=0)
    assert (p.n_samples, p.piv_ready_n_windows) == (ref["n_samples"], ref["piv_ready_n_windows"])
    assert p.duration_s == pytest.approx(ref["duration_s"], abs=1e-6)
    assert p.piv_ready_share == pytest.approx(ref["piv_ready_share"], abs=ROUND)
    np.testing.assert_allclose(s.steady_segments_s, ref["segments_s"], atol=1e-9)
    np.testing.assert_allclose(s.position_settle_sensitivity["settle_10s"].rms_mm, ref["rms_10s_mm"], atol=ROUND)
    assert s.position_settle_sensitivity["settle_25s"].piv_ready_share == pytest.approx(ref["piv_25s"], abs=ROUND)
    a = s.attitude_deg
    stds = [a[k].std for k in ("phi_f", "the_f", "psi_f", "wing_axis_tilt")]
    np.testing.assert_allclose(stds, ref["att_std_deg"], atol=ANGLE, rtol=0)
    assert a["the_f"].mean == pytest.approx(ref["the_f_mean_deg"], abs=ANGLE)
    tf = s.throttle_flap
    np.testing.assert_allclose(
        [tf.throttle_pct.mean, tf.throttle_pct.std, tf.throttle_drift_pct_per_min], ref["throttle"], atol=ROUND
    )
    np.testing.assert_allclose(
        [tf.flap_freq_hz.mean, tf.flap_freq_hz.std, tf.flap_freq_drift_hz_per_min], ref["flap"], atol=ROUND
    )
    b = s.battery
    np.testing.assert_allclose([b.v_start_ctrl, b.v_end_ctrl, b.sag_v_per_min], ref["battery"], atol=ROUND)
    assert s.kind == ("steps" if ref["steps"] else "hold")
    assert len(s.steps) == len(ref["steps"])
    for st, (t_cmd, axis, rise, overshoot, settle, complete) in zip(s.steps, ref["steps"], strict=True):
        assert (st.axis, st.complete) == (axis, complete)
        assert st.t_cmd_s == pytest.approx(t_cmd, abs=1e-6)
        assert st.rise_10_90_s == pytest.approx(rise, abs=ROUND)
        assert st.overshoot_pct == pytest.approx(overshoot, abs=ROUND)
        assert st.settle_5pct_s == (None if settle is None else pytest.approx(settle, abs=1e-6))
    if "yaw_split_rms_mm" in ref:
        np.testing.assert_allclose(s.position_before_yaw_dgain.rms_mm, ref["yaw_split_rms_mm"][0], atol=ROUND)
        np.testing.assert_allclose(s.position_after_yaw_dgain.rms_mm, ref["yaw_split_rms_mm"][1], atol=ROUND)
    else:
        assert s.position_before_yaw_dgain is None
    json.dumps(s.to_dict(), allow_nan=False)


# --------------------------------------------------------------------------------------------
# command line, hygiene
# --------------------------------------------------------------------------------------------


def test_cli_summary_and_list(capsys):
    assert cli_main(["summary", STEPS_A, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["flight"] == STEPS_A and out["kind"] == "steps" and len(out["steps"]) == 4
    assert cli_main(["summary", str(shipped_flights()[HOLD_V08])]) == 0
    table = capsys.readouterr().out
    assert "PIV-ready share   0.0451" in table and "yaw D gain -> 200" in table
    assert cli_main(["summary", "/no/such.log"]) == 2
    assert "cannot open" in capsys.readouterr().err


def test_resolve_log_takes_a_shipped_name_or_a_path(tmp_path):
    from delfly_gym.flightlogs import resolve_log

    assert resolve_log(HOLD_V08) == shipped_flights()[HOLD_V08]
    assert resolve_log(HOLD_V08 + ".log") == resolve_log(HOLD_V08 + ".log.gz") == shipped_flights()[HOLD_V08]
    assert resolve_log(tmp_path / "other.log") == tmp_path / "other.log"
    assert resolve_log("16_07_11__99_99_99") == Path("16_07_11__99_99_99")  # not shipped: a path
    local = tmp_path / HOLD_V08
    local.write_text("")
    assert resolve_log(local) == local  # an existing file wins
    assert resolve_log(f"{tmp_path}/sub/{HOLD_V08}") == Path(f"{tmp_path}/sub/{HOLD_V08}")  # a path, not a name


def test_cli_list(capsys):
    assert cli_main(["list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == NAMES


def test_flightlogs_imports_numpy_and_stdlib_only():
    """No gymnasium, baselines or agents (nor any other third-party package) in the sub-package;
    matplotlib in its figures module only."""
    for path in (Path(__file__).parents[1] / "delfly_gym" / "flightlogs").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                modules = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                modules = [node.module]
            elif isinstance(node, ast.ImportFrom):
                # relative: within the sub-package, or delfly_gym.metrics
                assert node.level == 1 or (node.level == 2 and node.module == "metrics"), path.name
                continue
            else:
                continue
            for m in modules:
                ok = m.split(".")[0] in sys.stdlib_module_names or m == "numpy" or m == "delfly_gym.metrics"
                ok = ok or (path.name == "plots.py" and m.split(".")[0] == "matplotlib")  # the figures only
                assert ok or m.startswith("delfly_gym.flightlogs"), f"{path.name} imports {m}"


def test_overlay_figures_of_a_log_and_a_simulated_flight(flights, tmp_path):
    """The replay figures: a logged flight and a simulated one (with the loop's integrators, roll
    NaN) side by side, the step overlays and the start-up, written as PNGs."""
    from delfly_gym.flightlogs.plots import overlay_figure, startup_figure, step_overlay_figure

    log = flights["16_07_13__09_58_39"]
    t = np.linspace(0.0, 117.0, round(117.0 / DT) + 1)
    integ = np.column_stack([np.full(len(t), np.nan), np.full(len(t), 0.8), np.full(len(t), 3.05)])
    sim = sample_like_log(
        _trace(attitude_integrators=integ, rudder_command=np.full(len(t), 0.3), elevator_command=np.full(len(t), 0.2)),
        pitch_offset_rad=1.2,
    )
    assert summarize(sim).startup is not None
    for path in (
        overlay_figure(log, [sim], tmp_path / "o.png"),
        step_overlay_figure(log, [sim], tmp_path / "s.png"),
        startup_figure(log, [sim], tmp_path / "u.png"),
    ):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 20_000
