"""The evaluation set beside the paper: its steady-state table row at a tunnel speed, read by
column name, and the calibration targets the paper's controller must meet in the simulator."""

from __future__ import annotations

from typing import Any

from ..paper import PAPER

PAPER_SPEEDS_MPS = (0.8, 1.2, 2.0, 2.4)
"""The tunnel speeds the paper flew (m/s)."""
# The calibration tolerances of the baseline against the paper (issue 3 / README).
RMS_TOLERANCE_REL = 0.35
RMS_TOLERANCE_MM = 5.0
PIV_TOLERANCE_POINTS = 0.15
PIV_HIGH_SPEED_MAX = 0.15
PITCH_TOLERANCE_DEG = 2.0

_SPEED_COLUMN = "V_W_mps"
_RMS_COLUMNS = ("rms_x_mm", "rms_y_mm", "rms_z_mm")
_ATTITUDE_COLUMNS = ("roll_deg", "pitch_deg", "yaw_deg")  # each [mean, std]


def steady_state_table(raw: dict[str, Any] | None = None) -> dict[float, dict[str, Any]]:
    """The paper's steady-state table as ``{tunnel speed: {column name: value}}``.

    Args:
        raw: the paper's JSON document (default the shipped one, ``PAPER.raw``).

    Raises:
        ValueError: the table lacks a column the evaluation reads, or a row is not as long as
            the column list.
    """
    table = (PAPER.raw if raw is None else raw)["table_steady_state"]
    columns = list(table["columns"])
    missing = [c for c in (_SPEED_COLUMN, *_RMS_COLUMNS, *_ATTITUDE_COLUMNS) if c not in columns]
    if missing:
        raise ValueError(f"the paper's steady-state table lacks the columns {missing}; it has {columns}")
    out: dict[float, dict[str, Any]] = {}
    for r in table["rows"]:
        if len(r) != len(columns):
            raise ValueError(f"a steady-state row has {len(r)} entries for {len(columns)} columns: {r}")
        row = dict(zip(columns, r, strict=True))
        out[float(row[_SPEED_COLUMN])] = row
    return out


def paper_row(wind_speed_mps: float, raw: dict[str, Any] | None = None) -> dict[str, Any] | None:
    """The paper's steady-state figures at a tunnel speed (None where it did not fly).

    Returns ``rms_mm`` (x, y, z), ``piv_ready_share``, ``attitude_mean_deg`` and
    ``attitude_std_deg`` (roll, pitch, yaw), read from the table's columns by name.

    Args:
        wind_speed_mps: the tunnel speed; a row matches within 1e-6 m/s.
        raw: the paper's JSON document (default the shipped one).
    """
    table = steady_state_table(raw)
    key = min(table, key=lambda v: abs(v - wind_speed_mps))
    if abs(key - wind_speed_mps) > 1e-6:
        return None
    row = table[key]
    piv = (PAPER.raw if raw is None else raw)["table_steady_state"]["piv_ready_fraction"]
    share = next(v for k, v in piv.items() if abs(float(k) - key) <= 1e-6)
    return {
        "rms_mm": [row[c] for c in _RMS_COLUMNS],
        "piv_ready_share": share,
        "attitude_mean_deg": [row[c][0] for c in _ATTITUDE_COLUMNS],
        "attitude_std_deg": [row[c][1] for c in _ATTITUDE_COLUMNS],
    }


def calibration_checks(summary: dict[str, Any]) -> dict[str, bool] | None:
    """Whether a baseline summary meets the calibration targets against the paper (rms within
    35 % or 5 mm per axis, PIV-ready share within 15 points at low speed and below 15 % at
    high speed, mean pitch within 2 deg, no crash); None where the paper has no row.

    Args:
        summary: a :meth:`~delfly_gym.evaluation.SpeedResult.summary`.
    """
    paper = paper_row(summary["wind_speed_mps"])
    if paper is None:
        return None
    rms_ok = all(
        abs(s - p) <= max(RMS_TOLERANCE_REL * p, RMS_TOLERANCE_MM)
        for s, p in zip(summary["rms_mm"], paper["rms_mm"], strict=True)
    )
    if paper["piv_ready_share"] >= PIV_HIGH_SPEED_MAX:
        piv_ok = abs(summary["piv_ready_share"] - paper["piv_ready_share"]) <= PIV_TOLERANCE_POINTS
    else:
        piv_ok = summary["piv_ready_share"] < PIV_HIGH_SPEED_MAX
    pitch_ok = abs(summary["attitude_mean_deg"][1] - paper["attitude_mean_deg"][1]) <= PITCH_TOLERANCE_DEG
    return {"rms": rms_ok, "piv_ready": piv_ok, "pitch": pitch_ok, "crashes": summary["crashes"] == 0}
