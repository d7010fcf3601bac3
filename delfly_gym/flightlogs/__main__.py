"""``python -m delfly_gym.flightlogs list`` / ``summary LOG [--json]``."""

from __future__ import annotations

import argparse
import json
import math
import sys

from .flight import read_flight
from .paparazzi import LogFormatError
from .shipped import resolve_log, shipped_flights
from .statistics import FlightSummary, MeanStd, PositionStats, summarize


def _f(v: float | None, nd: int = 1) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{nd}f}"


def _xyz(v: tuple[float, float, float], nd: int = 1) -> str:
    return " ".join(f"{_f(a, nd):>7}" for a in v)


def _position_lines(label: str, p: PositionStats) -> list[str]:
    return [
        f"{label}: {p.n_samples} samples in {p.n_segments} segment(s), {_f(p.duration_s)} s",
        f"  rms  x y z [mm]   {_xyz(p.rms_mm)}",
        f"  mean x y z [mm]   {_xyz(p.mean_mm)}",
        f"  std  x y z [mm]   {_xyz(p.std_mm)}",
        f"  max |d| [mm]      {_xyz(p.maxabs_mm)}",
        f"  within 25 mm      {_xyz(p.share_within_25mm, 3)}",
        f"  within 50 mm      {_xyz(p.share_within_50mm, 3)}",
        f"  PIV-ready share   {_f(p.piv_ready_share, 4)} of {p.piv_ready_n_windows} windows",
    ]


def _ms(name: str, m: MeanStd, unit: str, nd: int = 2) -> str:
    return f"  {name:<22} mean {_f(m.mean, nd):>8}  std {_f(m.std, nd):>7} {unit}  (n={m.n})"


def format_summary(s: FlightSummary) -> str:
    """A readable table of a summary."""
    lines = [
        f"flight {s.flight} ({s.kind}), wind-speed setting {_f(s.wind_speed_setting_mps)} m/s, "
        f"pitch offset {_f(s.pitch_offset_deg)} deg, set-point from {s.setpoint_source}",
        f"NAV {_f(s.nav_time_s)} s; control {s.control_interval_s}; steady segments "
        + ", ".join(f"[{a:.1f}, {b:.1f}]" for a, b in s.steady_segments_s),
        *_position_lines("steady (15 s settle)", s.position),
    ]
    for key, p in s.position_settle_sensitivity.items():
        lines.append(f"  {key}: rms {_xyz(p.rms_mm)} mm, PIV-ready {_f(p.piv_ready_share, 4)}, {_f(p.duration_s)} s")
    if s.yaw_dgain_switch_t_s is not None:
        lines.append(f"yaw D gain -> {_f(s.yaw_dgain_after, 0)} at t = {s.yaw_dgain_switch_t_s:.3f} s")
        for label, p in (("  before", s.position_before_yaw_dgain), ("  after", s.position_after_yaw_dgain)):
            if p is not None:
                lines.append(
                    f"{label}: rms {_xyz(p.rms_mm)} mm, PIV-ready {_f(p.piv_ready_share, 4)}, {_f(p.duration_s)} s"
                )
    lines.append("attitude [deg]:")
    lines += [_ms(k, v, "deg") for k, v in s.attitude_deg.items()]
    tf = s.throttle_flap
    lines += [
        "throttle / flap:",
        _ms("throttle", tf.throttle_pct, "%") + f", drift {_f(tf.throttle_drift_pct_per_min, 3)} %/min",
        _ms("flap frequency", tf.flap_freq_hz, "Hz", 3) + f", drift {_f(tf.flap_freq_drift_hz_per_min, 4)} Hz/min",
    ]
    if (sc := s.surface_commands) is not None:
        lines += [
            "surface commands [fraction of full deflection]:",
            _ms("elevator", sc.elevator, "", 3) + f", std of 1 s means {_f(sc.elevator_1s_std, 3)}",
            _ms("rudder", sc.rudder, "", 3) + f", std of 1 s means {_f(sc.rudder_1s_std, 3)}",
        ]
    if s.attitude_integrators:
        lines.append("attitude-loop integrators [fraction of the clamp]:")
        lines += [
            f"  {axis}: mean {_f(i.mean, 3)}, std {_f(i.std, 3)}, at the clamp {_f(100.0 * i.at_clamp, 1)} % (n={i.n})"
            for axis, i in s.attitude_integrators.items()
        ]
    if (fl := s.flap_line) is not None:
        lines.append(
            f"flap line of the on-board attitude at {_f(fl.alias_hz, 2)} Hz ({fl.n_windows} windows): heading "
            f"{_f(fl.heading_phase_deg, 0)} deg (coherence {_f(fl.heading_coherence, 2)}), roll "
            f"{_f(fl.roll_phase_deg, 0)} deg (coherence {_f(fl.roll_coherence, 2)}) relative to pitch"
        )
    if (su := s.startup) is not None:
        excess = "-" if su.elevator_excess is None else f"{100.0 * su.elevator_excess:+.1f} %"
        lines.append(
            f"start-up ({_f(su.window_s, 0)} s from {_f(su.start_s, 2)} s): largest |d| x "
            f"{_f(1000.0 * su.max_abs_deviation_x_m)} mm, y {_f(1000.0 * su.max_abs_deviation_y_m)} mm;"
            f" on-board pitch {su.pitch_change_deg:+.1f} deg"
            f" at {_f(su.pitch_late_s[0], 0)}-{_f(su.pitch_late_s[1], 0)} s;"
            f" elevator over its steady mean in the first {_f(su.elevator_window_s, 0)} s {excess} of full"
        )
    b = s.battery
    lines.append(
        f"battery: {_f(b.v_start_ctrl)} -> {_f(b.v_end_ctrl)} V over {_f(b.ctrl_duration_s)} s of control, "
        f"sag {_f(b.sag_v_per_min, 4)} V/min; at rest {_f(b.v_rest_before)} before, {_f(b.v_rest_after)} after"
    )
    if s.steps:
        lines.append("steps:  t_cmd axis  from ->   to  hold  rise10-90  t50  overshoot  settle5%  complete  block")
        for st in s.steps:
            lines.append(
                f"  {st.t_cmd_s:8.2f}  {st.axis}  {st.sp_from_m:6.2f} -> {st.sp_to_m:5.2f} {st.hold_s:5.1f}"
                f"  {_f(st.rise_10_90_s, 2):>8}  {_f(st.t50_s, 2):>5}  {_f(st.overshoot_pct):>7} %"
                f"  {_f(st.settle_5pct_s):>7}  {st.complete!s:>8}  {st.block}"
            )
    for c in s.setting_uplinks:
        lines.append(f"setting t = {c['t_s']:.3f} s: [{c['index']}] {c['var']} = {c['value']:g}")
    for c in s.block_uplinks:
        lines.append(f"block   t = {c['t_s']:.3f} s: {c['block']} {c['name']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m delfly_gym.flightlogs", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the shipped flights")
    p = sub.add_parser("summary", help="the figures of one log")
    p.add_argument("log", help="path of a .log / .log.gz, or the name of a shipped flight")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args(argv)
    if args.command == "list":
        for name, path in shipped_flights().items():
            s = summarize(read_flight(path))
            print(
                f"{name}  {s.kind:<5}  wind {_f(s.wind_speed_setting_mps)} m/s  NAV {s.nav_time_s:6.1f} s  "
                f"steady {s.position.duration_s:6.1f} s  steps {len(s.steps)}  {path}"
            )
        return 0
    try:
        summary = summarize(read_flight(resolve_log(args.log)))
    except LogFormatError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(summary.to_dict(), indent=1))
    else:
        print(format_summary(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
