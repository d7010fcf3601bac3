"""Reports of evaluations: the paper's steady-state table with every controller's figures
beside the paper's, the competition table against a reference controller, and the result files
(``evaluation.json``, ``evaluation.csv``)."""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

from .paper import calibration_checks, paper_row
from .records import Evaluation, json_ready


def _num(value: float, digits: int) -> str:
    """A figure, or "-" where there is none (every episode crashed before it was scored)."""
    return f"{value:.{digits}f}" if math.isfinite(value) else "-"


def format_table(
    evaluations: Sequence[Evaluation], check_calibration: bool = False, reference: str = "paper cascade"
) -> str:
    """The paper's steady-state table with every evaluation's figures beside the paper's
    (markdown). ``check_calibration`` adds the calibration verdict to the rows of the
    ``reference`` evaluation (the paper's controller, which the plant is calibrated with)."""
    head = (
        "| controller | V_W m/s | rms x / y / z mm | paper | PIV-ready % | paper | "
        "roll / pitch / yaw deg | paper | longest ready s | throttle std % | crashes |"
    )
    if check_calibration:
        head += " within targets |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for ev in evaluations:
        for s in ev.summaries():
            p = paper_row(s["wind_speed_mps"])
            prms = " / ".join(f"{v:.0f}" for v in p["rms_mm"]) if p else "-"
            ppiv = f"{100 * p['piv_ready_share']:.1f}" if p else "-"
            patt = " / ".join(f"{v:.1f}" for v in p["attitude_mean_deg"]) if p else "-"
            rms = " / ".join(_num(v, 1) for v in s["rms_mm"])
            att = " / ".join(_num(v, 1) for v in s["attitude_mean_deg"])
            row = (
                f"| {ev.name} | {s['wind_speed_mps']:.1f} | {rms} | {prms} "
                f"| {100 * s['piv_ready_share']:.1f} | {ppiv} | {att} "
                f"| {patt} | {s['longest_ready_s']:.1f} | {_num(s['throttle_std_pct'], 2)} "
                f"| {s['crashes']}/{s['episodes']} |"
            )
            if check_calibration:
                c = calibration_checks(s) if ev.name == reference else None
                row += (
                    (" yes |" if all(c.values()) else f" no ({', '.join(k for k, ok in c.items() if not ok)}) |")
                    if c
                    else " - |"
                )
            lines.append(row)
    return "\n".join(lines)


def format_comparison(evaluations: Sequence[Evaluation], reference: str = "paper cascade") -> str:
    """The competition table (markdown): per speed, each controller's PIV-ready share, crashes
    and throttle std, with its lead over the ``reference`` evaluation (PIV-ready points and
    ratio, throttle std ratio)."""
    ref = next((ev for ev in evaluations if ev.name == reference), None)
    if ref is None:
        raise ValueError(
            f"reference must name one of the evaluations {[ev.name for ev in evaluations]}, got {reference!r}"
        )
    by_speed = [{s["wind_speed_mps"]: s for s in ev.summaries()} for ev in evaluations]
    ref_by_speed = by_speed[evaluations.index(ref)]
    head = (
        "| V_W m/s | controller | PIV-ready % | vs reference, points | x reference | crashes "
        "| throttle std % | x reference |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    speeds = sorted({v for rows in by_speed for v in rows})
    for v in speeds:
        r = ref_by_speed.get(v)
        for ev, rows in zip(evaluations, by_speed, strict=True):
            s = rows.get(v)
            if s is None:
                continue
            piv = 100 * s["piv_ready_share"]
            if r is None or ev is ref:
                lead = ratio = thr_ratio = "-"
            else:
                rp = 100 * r["piv_ready_share"]
                lead = f"{piv - rp:+.1f}"
                ratio = f"{piv / rp:.1f}" if rp > 0 else "-"
                thr_ok = math.isfinite(s["throttle_std_pct"]) and r["throttle_std_pct"] > 0
                thr_ratio = f"{s['throttle_std_pct'] / r['throttle_std_pct']:.2f}" if thr_ok else "-"
            lines.append(
                f"| {v:.1f} | {ev.name} | {piv:.1f} | {lead} | {ratio} | {s['crashes']}/{s['episodes']} "
                f"| {_num(s['throttle_std_pct'], 2)} | {thr_ratio} |"
            )
    return "\n".join(lines)


def save_results(evaluations: Sequence[Evaluation], out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``evaluation.json`` (settings, summaries, every episode's score, the paper's
    values) and ``evaluation.csv`` (one row per controller and speed) into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jpath, cpath = out / "evaluation.json", out / "evaluation.csv"
    _write_atomically(jpath, json.dumps(json_ready([ev.to_json() for ev in evaluations]), indent=2, allow_nan=False))
    part = cpath.with_name(cpath.name + ".part")
    with part.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "controller",
                "wind_speed_mps",
                "episodes",
                "rms_x_mm",
                "rms_y_mm",
                "rms_z_mm",
                "piv_ready_share",
                "longest_ready_s",
                "mean_wait_s",
                "throttle_std_pct",
                "crashes",
                "roll_deg",
                "pitch_deg",
                "yaw_deg",
                "paper_rms_x_mm",
                "paper_rms_y_mm",
                "paper_rms_z_mm",
                "paper_piv_ready_share",
                "paper_pitch_deg",
            ]
        )
        for ev in evaluations:
            for s in ev.summaries():
                p = paper_row(s["wind_speed_mps"])
                w.writerow(
                    [
                        ev.name,
                        s["wind_speed_mps"],
                        s["episodes"],
                        *(f"{v:.2f}" for v in s["rms_mm"]),
                        f"{s['piv_ready_share']:.4f}",
                        f"{s['longest_ready_s']:.2f}",
                        f"{s['mean_wait_s']:.2f}",
                        f"{s['throttle_std_pct']:.3f}",
                        s["crashes"],
                        *(f"{v:.2f}" for v in s["attitude_mean_deg"]),
                        *(p["rms_mm"] if p else ["", "", ""]),
                        p["piv_ready_share"] if p else "",
                        p["attitude_mean_deg"][1] if p else "",
                    ]
                )
    os.replace(part, cpath)
    return jpath, cpath


def _write_atomically(path: Path, text: str) -> None:
    """``path`` written whole or not at all (a partial file, then a rename)."""
    part = path.with_name(path.name + ".part")
    part.write_text(text)
    os.replace(part, path)
