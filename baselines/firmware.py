"""The July 2016 flight firmware's gains in its own units, and their conversion to the paper's.

The flight logs of the paper's campaign (``delfly_gym.flightlogs``) carry every gain as the
firmware holds it: the airframe file's defines at take-off (``DELFLY_GUIDANCE.LATERAL_PGAIN``,
``STABILIZATION_ATTITUDE.PSI_DGAIN``, ...) and in-flight changes uplinked by variable name
(``stabilization_gains.d.z``, ``delfly_guidance.gains.lat.states.vel``, ...).
:class:`FirmwareGains` holds one such set and converts it (DESIGN.md sections 3.5 and 4):

* lateral guidance: ``k = LATERAL_RATIO x gain / 1000`` (75 x 80 / 1000 = 6);
* vertical guidance: a double pole at ``VERTICAL_POLE`` (rad/s): ``k_pz = pole^2``,
  ``k_dz = -2 pole``; fore/aft guidance: fixed in the firmware at ``k_px = 1``, ``k_dx = 2``;
* speed-thrust feedback: percentages (``FB_FWD_IGAIN`` 200 = ``k_iF`` 2.0; ``FB_I2GAIN`` 250
  = gamma 2.5);
* attitude loop: ``prescaler x gain / 9600``
  (:meth:`delfly_gym.plant.attitude.AttitudeGains.from_firmware`). The attitude loop runs on the
  vehicle: it is the plant's (the env's ``attitude_gains`` argument and
  ``set_attitude_gains``), not the cascade's.

The AHRS's heading mode (:func:`heading_reset_of_defines`): ``AHRS_USE_GPS_HEADING_ONLY`` 1
resets the AHRS heading to the tracked heading at every packet (the 11 July flights), the
plant's ``AhrsParams.heading_reset_on_tracking``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

from delfly_gym.plant.attitude import FIRMWARE_CALL_RATE_HZ, AttitudeGains

from .paper_tables import CascadeGains

FORWARD_GAINS = (1.0, 2.0)
"""``(k_px, k_dx)``: the firmware's fixed fore/aft guidance gains (``guidance_h_module.c``)."""

# field -> (airframe define, in-flight settings variable)
_NAMES: dict[str, tuple[str, str]] = {
    "lateral_ratio": ("DELFLY_GUIDANCE.LATERAL_RATIO", "delfly_guidance.gains.h.lateral_ratio"),
    "lateral_p": ("DELFLY_GUIDANCE.LATERAL_PGAIN", "delfly_guidance.gains.lat.states.pos"),
    "lateral_d": ("DELFLY_GUIDANCE.LATERAL_DGAIN", "delfly_guidance.gains.lat.states.vel"),
    "lateral_i": ("DELFLY_GUIDANCE.LATERAL_IGAIN", "delfly_guidance.gains.lat_i"),
    "vertical_pole": ("DELFLY_GUIDANCE.VERTICAL_POLE", "delfly_guidance.gains.vertical_pole"),
    "fb_fwd_p": ("DELFLY_CONTROL.FB_FWD_PGAIN", "speed_control.fb_gains.p.fwd"),
    "fb_ver_p": ("DELFLY_CONTROL.FB_VER_PGAIN", "speed_control.fb_gains.p.ver"),
    "fb_fwd_i": ("DELFLY_CONTROL.FB_FWD_IGAIN", "speed_control.fb_gains.i.fwd"),
    "fb_ver_i": ("DELFLY_CONTROL.FB_VER_IGAIN", "speed_control.fb_gains.i.ver"),
    "fb_i2": ("DELFLY_CONTROL.FB_I2GAIN", "speed_control.fb_gains.i2"),
    "theta_p": ("STABILIZATION_ATTITUDE.THETA_PGAIN", "stabilization_gains.p.y"),
    "theta_d": ("STABILIZATION_ATTITUDE.THETA_DGAIN", "stabilization_gains.d.y"),
    "theta_i": ("STABILIZATION_ATTITUDE.THETA_IGAIN", "stabilization_gains.i.y"),
    "psi_p": ("STABILIZATION_ATTITUDE.PSI_PGAIN", "stabilization_gains.p.z"),
    "psi_d": ("STABILIZATION_ATTITUDE.PSI_DGAIN", "stabilization_gains.d.z"),
    "psi_i": ("STABILIZATION_ATTITUDE.PSI_IGAIN", "stabilization_gains.i.z"),
    "pitch_offset_deg": (
        "DELFLY_CONTROL.PITCH_OFFSET",
        "ANGLE_FLOAT_OF_BFP(INT32_DEG_OF_RAD(speed_control.pitch_offset))",
    ),
}
_BY_DEFINE = {define: name for name, (define, _) in _NAMES.items()}
HEADING_ONLY_DEFINE = "AHRS.USE_GPS_HEADING_ONLY"
"""The airframe define ``AHRS_USE_GPS_HEADING_ONLY`` (section AHRS, prefix ``AHRS_``) as a log's
defines name it."""
RATE_LOW_PASS_DEFINE = "AHRS.PROPAGATE_LOW_PASS_RATES"
"""The airframe define ``AHRS_PROPAGATE_LOW_PASS_RATES`` (section AHRS, prefix ``AHRS_``) as a
log's defines name it (the 11 July airframe's ``AHRS.AHRS_PROPAGATE_LOW_PASS_RATES`` = 0 would be
``AHRS_AHRS_...`` in C, which the firmware does not read: off either way)."""
_BY_SETTING = {setting: name for name, (_, setting) in _NAMES.items()}
ATTITUDE_FIELDS = frozenset({"theta_p", "theta_d", "theta_i", "psi_p", "psi_d", "psi_i", "pitch_offset_deg"})


def _number(name: str, value: object) -> float:
    if isinstance(value, str):
        text = value.strip().rstrip(".") or "0"
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"{name} must be a number, got {value!r}") from None
    if isinstance(value, bool) or (not isinstance(value, (int, float)) and not hasattr(value, "__float__")):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)  # type: ignore[arg-type]
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class FirmwareGains:
    """One set of the July 2016 firmware's gains, in firmware units (defaults: the
    13 July 2016 flights' airframe file).

    Attributes:
        lateral_ratio, lateral_p, lateral_d, lateral_i: ``DELFLY_GUIDANCE.LATERAL_*``.
        vertical_pole: ``DELFLY_GUIDANCE.VERTICAL_POLE`` (rad/s, < 0).
        fb_fwd_p, fb_ver_p, fb_fwd_i, fb_ver_i, fb_i2: ``DELFLY_CONTROL.FB_*`` (percent).
        theta_p, theta_d, theta_i, psi_p, psi_d, psi_i: ``STABILIZATION_ATTITUDE.*GAIN``.
        pitch_offset_deg: ``DELFLY_CONTROL.PITCH_OFFSET``, the Paparazzi body frame's pitch
            below the fuselage (deg; the setting ``speed_control.pitch_offset``); None: the
            tunnel speed's (:func:`delfly_gym.plant.attitude.default_pitch_offset_rad`).
    """

    lateral_ratio: float = 75.0
    lateral_p: float = 80.0
    lateral_d: float = 10.0
    lateral_i: float = 10.0
    vertical_pole: float = -1.0
    fb_fwd_p: float = 0.0
    fb_ver_p: float = 0.0
    fb_fwd_i: float = 200.0
    fb_ver_i: float = 200.0
    fb_i2: float = 250.0
    theta_p: float = 2024.0
    theta_d: float = 200.0
    theta_i: float = 800.0
    psi_p: float = 1300.0
    psi_d: float = 300.0
    psi_i: float = 60.0
    pitch_offset_deg: float | None = None

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name == "pitch_offset_deg" and self.pitch_offset_deg is None:
                continue
            v = _number(f"FirmwareGains.{f.name}", getattr(self, f.name))
            object.__setattr__(self, f.name, v)
            if f.name == "vertical_pole":
                if not v < 0.0:
                    raise ValueError(f"FirmwareGains.vertical_pole must be < 0 (a stable pole), got {v!r}")
            elif f.name == "pitch_offset_deg" and not v <= 90.0:
                raise ValueError(f"FirmwareGains.pitch_offset_deg must be in [0, 90], got {v!r}")
            elif v < 0.0:
                raise ValueError(f"FirmwareGains.{f.name} must be >= 0, got {v!r}")
        if self.lateral_ratio <= 0.0:
            raise ValueError(f"FirmwareGains.lateral_ratio must be > 0, got {self.lateral_ratio!r}")

    @classmethod
    def from_defines(cls, defines: Mapping[str, object]) -> FirmwareGains:
        """The gains of an airframe file's defines (``{"SECTION.NAME": value}``, as a flight
        log's configuration holds them); a gain the defines lack keeps its default.

        Raises:
            ValueError: a gain define that is not a finite number (named).
        """
        values = {}
        for key, value in defines.items():
            name = _BY_DEFINE.get(key)
            if name is not None:
                values[name] = _number(key, value)
        return cls(**values)

    @staticmethod
    def knows_setting(variable: str) -> bool:
        """Whether an in-flight settings variable is one of these gains."""
        return variable in _BY_SETTING

    def with_setting(self, variable: str, value: float) -> FirmwareGains:
        """The gains after an in-flight settings uplink (``stabilization_gains.d.z`` = 200, ...).

        Raises:
            ValueError: ``variable`` is not one of these gains (see :meth:`knows_setting`), or
                ``value`` is not a valid gain.
        """
        name = _BY_SETTING.get(variable)
        if name is None:
            raise ValueError(f"variable must be one of {sorted(_BY_SETTING)}, got {variable!r}")
        return dataclasses.replace(self, **{name: _number(variable, value)})

    @staticmethod
    def is_attitude_setting(variable: str) -> bool:
        """Whether an in-flight settings variable is an attitude-loop (plant) gain."""
        return _BY_SETTING.get(variable) in ATTITUDE_FIELDS

    def cascade_gains(self) -> CascadeGains:
        """The guidance and speed-thrust gains in the paper's units."""
        lat = self.lateral_ratio / 1000.0
        pole = self.vertical_pole
        return CascadeGains(
            k_px=FORWARD_GAINS[0],
            k_dx=FORWARD_GAINS[1],
            k_py=lat * self.lateral_p,
            k_iy=lat * self.lateral_i,
            k_dy=lat * self.lateral_d,
            k_pz=pole * pole,
            k_dz=-2.0 * pole,
            k_pv=self.fb_ver_p / 100.0,
            k_iv=self.fb_ver_i / 100.0,
            k_pf=self.fb_fwd_p / 100.0,
            k_if=self.fb_fwd_i / 100.0,
            gamma=self.fb_i2 / 100.0,
        )

    def attitude_gains(self, call_rate_hz: float = FIRMWARE_CALL_RATE_HZ) -> AttitudeGains:
        """The on-board attitude loop's gains (the plant's), in per-unit form, the loop run at
        ``call_rate_hz`` (:class:`~delfly_gym.plant.attitude.AttitudeGains`)."""
        offset = None if self.pitch_offset_deg is None else math.radians(self.pitch_offset_deg)
        return AttitudeGains.from_firmware(
            self.theta_p,
            self.theta_d,
            self.theta_i,
            self.psi_p,
            self.psi_d,
            self.psi_i,
            pitch_offset_rad=offset,
            call_rate_hz=call_rate_hz,
        )


def rate_low_pass_of_defines(defines: Mapping[str, object]) -> float:
    """The AHRS's rate low-pass of the firmware a flight flew: the airframe define
    ``AHRS_PROPAGATE_LOW_PASS_RATES`` (:data:`RATE_LOW_PASS_DEFINE`), ``n`` in the firmware's
    ``rate += (gyro - rate) / n`` per propagation, one per 512 Hz gyro sample (``ahrs_int_cmpl_quat.c`` at
    ``DelFly_OJF_jul2016``); absent, 0 or 1: off (returned as 1). 13 July: 10; 11 July: off.
    See ``delfly_gym.plant.sensors.AhrsParams.rate_low_pass``.

    Raises:
        ValueError: the define is not a number in [0, 1000] (named).
    """
    value = defines.get(RATE_LOW_PASS_DEFINE)
    if value is None:
        return 1.0
    n = _number(RATE_LOW_PASS_DEFINE, value)
    if not 0.0 <= n <= 1000.0:
        raise ValueError(f"{RATE_LOW_PASS_DEFINE} must be in [0, 1000], got {value!r}")
    return max(n, 1.0)


def heading_reset_of_defines(defines: Mapping[str, object]) -> bool:
    """Whether the firmware reset its AHRS heading to the tracked heading at every tracking
    packet: the airframe define ``AHRS_USE_GPS_HEADING_ONLY`` (:data:`HEADING_ONLY_DEFINE`) 1
    (or TRUE); 0, FALSE or absent: the complementary blend. See
    ``delfly_gym.plant.sensors.AhrsParams.heading_reset_on_tracking``.

    Raises:
        ValueError: the define is neither a number nor TRUE / FALSE (named).
    """
    value = defines.get(HEADING_ONLY_DEFINE)
    if value is None:
        return False
    text = str(value).strip().upper()
    if text in ("TRUE", "FALSE"):
        return text == "TRUE"
    return _number(HEADING_ONLY_DEFINE, text) != 0.0
