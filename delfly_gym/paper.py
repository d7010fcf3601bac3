"""The source paper's tables (Karasek et al., "First free-flight flow visualisation of a
flapping-wing robot") as data, read from the shipped ``data/paper_data.json``."""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from pathlib import Path

PAPER_DATA_PATH = Path(__file__).with_name("data") / "paper_data.json"


@dataclass(frozen=True)
class PaperData:
    """Selected values of the paper, keyed by tunnel speed (m/s).

    Attributes:
        mass_kg: vehicle mass.
        trim_pitch_deg: free-flight mean pitch (steady-state table), flying airframe.
        trim_pitch_std_deg: its standard deviation.
        flap_frequency_hz: free-flight flap frequency (PIV section).
        clamped_trim_pitch_deg, clamped_trim_throttle_pct: equilibria of the clamped airframe.
        force_derivatives: clamped airframe ``[dF_F/dTheta, dF_F/dT, dF_L/dTheta, dF_L/dT]``
            (mN/deg, mN/%); the paper's matrix A misprints the last entry as dF_F/dT.
        rms_mm: free-flight rms position error ``(x, y, z)`` (mm).
        piv_ready_fraction: share of time PIV-ready.
        mean_roll_deg, mean_yaw_deg: free-flight mean attitude.
        tracking_error_mm: mean marker tracking error.
        raw: the whole JSON document.
    """

    mass_kg: float
    trim_pitch_deg: dict[float, float]
    trim_pitch_std_deg: dict[float, float]
    flap_frequency_hz: dict[float, float]
    clamped_trim_pitch_deg: dict[float, float]
    clamped_trim_throttle_pct: dict[float, float]
    force_derivatives: dict[float, tuple[float, float, float, float]]
    rms_mm: dict[float, tuple[float, float, float]]
    piv_ready_fraction: dict[float, float]
    mean_roll_deg: dict[float, float]
    mean_yaw_deg: dict[float, float]
    tracking_error_mm: dict[float, float]
    raw: dict


@cache
def load_paper_data(path: Path = PAPER_DATA_PATH) -> PaperData:
    """Parse the paper's tables (cached)."""
    raw = json.loads(Path(path).read_text())
    aero = raw["table_aero_derivatives"]["rows"]
    steady = raw["table_steady_state"]["rows"]
    return PaperData(
        mass_kg=raw["vehicle"]["mass_g"] * 1e-3,
        trim_pitch_deg={r[0]: r[5][0] for r in steady},
        trim_pitch_std_deg={r[0]: r[5][1] for r in steady},
        flap_frequency_hz={float(k): v for k, v in raw["vehicle"]["flap_frequency_hz_free_flight"].items()},
        clamped_trim_pitch_deg={r[0]: r[1] for r in aero},
        clamped_trim_throttle_pct={r[0]: r[2] for r in aero},
        force_derivatives={r[0]: (r[3], r[4], r[5], r[6]) for r in aero},
        rms_mm={r[0]: (r[1], r[2], r[3]) for r in steady},
        piv_ready_fraction={float(k): v for k, v in raw["table_steady_state"]["piv_ready_fraction"].items()},
        mean_roll_deg={r[0]: r[4][0] for r in steady},
        mean_yaw_deg={r[0]: r[6][0] for r in steady},
        tracking_error_mm={r[0]: r[7][0] for r in steady},
        raw=raw,
    )


PAPER = load_paper_data()
