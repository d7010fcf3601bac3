"""1S LiPo battery as a Thevenin model with one RC pair.

``SOC' = -i / Q``, ``v1' = -v1 / (R1 C1) + i / C1``, ``V = OCV(SOC) - v1 - R0 i``, with the current
drawn by the avionics and the flapping drive, ``i = (P_avionics + k f^3) / V``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .checks import check_number_fields

# Open-circuit voltage of a LiPo cell against state of charge: 4.20 V full, 3.27 V empty [lit].
OCV_SOC = np.array([0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
OCV_VOLT = np.array([3.27, 3.50, 3.60, 3.69, 3.73, 3.77, 3.80, 3.85, 3.92, 4.00, 4.08, 4.20])


@dataclass(frozen=True)
class BatteryParams:
    """Cell and load parameters, identified from the battery readings of the July 2016 flight
    logs (all five flights jointly: every 3 s ENERGY reading of each whole log, as the 0.1 V
    interval the firmware's truncation leaves, driven by the logged flap frequency; the
    take-off drop of 0.2-0.3 V, the sag of 0.07-0.12 V/min and the recovery at landing).

    Attributes:
        capacity_mah: the paper's 180 mAh Hyperion cell. The readings fix only current over
            capacity: an aged cell of ``Q`` mAh with every current scaled by ``Q / 180`` fits
            them equally well, so the rated capacity anchors the scale.
        r0_ohm: series resistance (ohm): 0.136 (the take-off drop).
        r1_ohm, c1_f: polarisation RC pair (ohm, F): 0.117 ohm, 1.6 s (R0 + R1 = 0.25 ohm is
            the well-determined sum); the sag is the state of charge's, not a slow polarisation.
            A reset starts it settled (the vehicle flies already).
        avionics_power_w: frequency-independent power in flight (W): avionics, WiFi, servos
            and the drive's losses, 1.56 W.
        drive_power_w_per_hz3: flapping power coefficient (W / Hz^3): 1.16e-3, so that the
            current is 1.44 A at 14.5 Hz (0.8 m/s) and 1.19 A at 13.3 Hz (1.2 m/s), some 3.5x
            the brief's estimate (0.3-0.45 A) (at the logs' mean 3.5 V; 1.38 A at the 0.8 m/s trim
            from a fresh 85 % cell), as the paper's 2-6 min flights on 180 mAh imply.
        low_voltage_v, critical_voltage_v: the airframe file's thresholds (V); the episode ends
            at the critical one.
    """

    capacity_mah: float = 180.0
    r0_ohm: float = 0.136
    r1_ohm: float = 0.117
    c1_f: float = 13.9
    avionics_power_w: float = 1.56
    drive_power_w_per_hz3: float = 1.16e-3
    low_voltage_v: float = 3.5
    critical_voltage_v: float = 3.3

    def __post_init__(self) -> None:
        check_number_fields(self)
        for name in ("capacity_mah", "r1_ohm", "c1_f"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"BatteryParams.{name} must be > 0, got {getattr(self, name)}")
        for name in ("r0_ohm", "avionics_power_w", "drive_power_w_per_hz3"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"BatteryParams.{name} must be >= 0, got {getattr(self, name)}")
        for f in dataclasses.fields(self):
            if not math.isfinite(getattr(self, f.name)):
                raise ValueError(f"BatteryParams.{f.name} must be finite, got {getattr(self, f.name)!r}")
        if not 3.0 <= self.critical_voltage_v < self.low_voltage_v <= 4.2:
            raise ValueError(
                "BatteryParams.critical_voltage_v and low_voltage_v must satisfy 3.0 <= critical < low <= 4.2 V, "
                f"got {self.critical_voltage_v!r} and {self.low_voltage_v!r}"
            )


@njit(cache=True, error_model="numpy")
def open_circuit_voltage(soc: float) -> float:
    """OCV (V) at state of charge ``soc`` in [0, 1] (clamped), piecewise linear (the same
    arithmetic as ``np.interp``, without its allocation: tested equal bit for bit)."""
    s = min(max(soc, 0.0), 1.0)
    n = OCV_SOC.shape[0]
    if s <= OCV_SOC[0]:
        return OCV_VOLT[0]
    if s >= OCV_SOC[n - 1]:
        return OCV_VOLT[n - 1]
    j = 0
    while OCV_SOC[j + 1] <= s:
        j += 1
    slope = (OCV_VOLT[j + 1] - OCV_VOLT[j]) / (OCV_SOC[j + 1] - OCV_SOC[j])
    return slope * (s - OCV_SOC[j]) + OCV_VOLT[j]


@njit(cache=True, error_model="numpy")
def battery_current(flap_hz: float, voltage_v: float, avionics_w: float, drive_w_per_hz3: float) -> float:
    """Current (A) drawn at flap frequency ``flap_hz`` from a terminal voltage ``voltage_v``."""
    return battery_current_of_power(flap_hz * flap_hz * flap_hz, voltage_v, avionics_w, drive_w_per_hz3)


@njit(cache=True, error_model="numpy")
def battery_current_of_power(
    flap_hz_cubed: float, voltage_v: float, avionics_w: float, drive_w_per_hz3: float
) -> float:
    """:func:`battery_current` from the cubed flap frequency (Hz^3), e.g. a mean over a period."""
    v = voltage_v if voltage_v > 2.5 else 2.5
    return (avionics_w + drive_w_per_hz3 * flap_hz_cubed) / v


@njit(cache=True, error_model="numpy")
def battery_step(
    soc: float,
    v1: float,
    current_a: float,
    dt: float,
    capacity_mah: float,
    r0: float,
    r1: float,
    c1: float,
) -> tuple[float, float, float]:
    """Advance the cell by ``dt`` at constant current; returns ``(soc, v1, terminal_voltage)``.

    The RC pair is discretised exactly (zero-order hold on the current).
    """
    return battery_advance(soc, v1, current_a, dt, capacity_mah, r0, r1, battery_decay(dt, r1, c1))


@njit(cache=True, error_model="numpy")
def battery_decay(dt: float, r1: float, c1: float) -> float:
    """The RC pair's decay factor over ``dt``."""
    return math.exp(-dt / (r1 * c1))


@njit(cache=True, error_model="numpy")
def battery_advance(
    soc: float, v1: float, current_a: float, dt: float, capacity_mah: float, r0: float, r1: float, decay: float
) -> tuple[float, float, float]:
    """:func:`battery_step` with the RC decay factor (:func:`battery_decay`) at hand."""
    soc_new = soc - current_a * dt / (capacity_mah * 3.6)
    if soc_new < 0.0:
        soc_new = 0.0
    v1_new = v1 * decay + r1 * current_a * (1.0 - decay)
    return soc_new, v1_new, open_circuit_voltage(soc_new) - v1_new - r0 * current_a


def charge_of_open_circuit_voltage(ocv_v: float) -> float:
    """The state of charge whose open-circuit voltage is ``ocv_v`` (the inverse of
    :func:`open_circuit_voltage`, clamped to [0, 1])."""
    return float(np.interp(ocv_v, OCV_VOLT, OCV_SOC))
