"""The source paper's cascade position controller, flying ``DelFly-PositionHold-v0`` from its
observations alone.

Loop by loop (Karasek et al., section "Control"; the July 2016 OJF firmware's conventions):

1. **Guidance** (decentralised, tunnel frame, set-point ``p_sp``, errors ``d = p_sp - p``):

   * fore/aft, PD: ``a_fwd = k_px dx + k_dx dx'``  (m/s^2 along x_w, upstream);
   * vertical, PD: ``a_up = k_pz dH + k_dz dH'`` with the height ``H = -z_w``;
   * lateral, PID through heading (no roll authority): a pseudo lateral acceleration
     ``a_lat = k_py dy + k_dy dy' + k_iy int(dy) dt`` becomes the heading offset
     ``Psi - Psi_sp = (pi/4) a_lat / (10 V_W)`` rad, clamped to +-45 deg. The vehicle then drifts
     sideways at ``V_W sin(Psi)``, so the lateral loop's time constant is ``40 / (pi k_py)``.

2. **Speed-thrust** (the clamped airframe's linear model inverted, ``m`` in g, accelerations in
   m/s^2, ``A`` in mN/deg and mN/%):
   ``[Theta, T] = [Theta0*, T0*] + m A(V_W)^-1 u``.

   * *Semi-adaptation* first: no feed-forward, ``u = gamma (p_0 - p)`` in the forward and
     vertical axes, ``p_0`` the position where the adaptation started (the first tracking
     sample of the flight). The vehicle settles where this proportional term makes up for the difference
     between the clamped airframe's equilibrium ``[Theta0, T0]`` and the flying one's; that
     offset, frozen at the switch, is the adapted equilibrium ``[Theta0*, T0*]``.
   * *Correction* after the switch: ``u = a_sp + k_p (a_ref - a) + k_i (v_ref - v) + u_frozen``
     (the paper's ``k_pF, k_iF`` on the forward axis, ``k_pV, k_iV`` on the vertical one)
     with ``a_ref(k) = a_sp(k-1)`` and ``v_ref(k) = v_ref(k-1) + dt a_sp(k-1)`` started from the
     measured velocity, so ``k_i`` integrates the acceleration error (and removes any steady
     position error: the throttle creeps up as the battery sags). Velocities are airspeeds along
     and normal to the wind, i.e. the tracked ground velocity plus the (constant) tunnel speed,
     whose differences are used.
   * The pitch command is saturated to 0..75 deg, the throttle to 0..100 %; while either is
     saturated the reference acceleration is zero, so the integrators hold (the firmware's
     conditional integration, ``speed_control.c``).

3. **Attitude**: the vehicle's own loop (part of the plant) with the paper's low- or high-speed
   gains; this controller only sends pitch, heading and throttle set-points.

**Phase switch.** The paper's operator ended the adaptation "when the drift was gone". Here
(:class:`SwitchRule`): after at least ``min_adaptation_s``, as soon as the 1 s low-pass filtered
fore/aft and vertical velocities have stayed below ``still_speed_mps`` for ``still_time_s``, or
at ``max_adaptation_s`` at the latest. The frozen term uses the same low-pass filtered position
error, so one noisy tracking sample does not set the equilibrium.

**What it sees.** Exactly the env's observation: the latest tracking sample that reached the
autopilot (and its age), the velocity estimate the firmware derives from those samples (10 Hz
low-pass), the AHRS attitude, and the battery voltage. It differentiates the velocity estimate
itself between successive samples (capture times from the sample age) and low-pass filters the
result at ``accel_filter_hz`` to get the measured acceleration of the P term. While the link is
silent for longer than ``stale_after_s`` (a WiFi outage) the guidance holds a zero acceleration
set-point and the integrators stop, so stale data neither winds them up nor steers the vehicle.

**Batches.** :meth:`CascadeController.predict` takes one observation ``(18,)`` or a batch
``(n, 18)`` (one controller state per row, reset per row by ``episode_start``), like an SB3
policy, so the same evaluation code flies it and learned policies.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from delfly_gym.envs.layout import N_OBS, O_AGE, O_ERROR, O_VELOCITY

from .firmware import FirmwareGains
from .paper_tables import CascadeGains, ClampedModel, clamped_model, paper_gains

PAPER_MASS_G = 23.0
PITCH_LIMITS_DEG = (0.0, 75.0)
THROTTLE_LIMITS_PCT = (0.0, 100.0)
HEADING_LIMIT_RAD = math.pi / 4.0
# the tunnel speeds where the paper's cascade holds the vehicle in the simulator (6 seeded 90 s
# flights each: no crash at 0.7-2.6 m/s; 3 of 6 crash at 0.65 m/s, 1 of 6 at 2.8 m/s and 5 of 6
# at 3.2 m/s, leaving the test section along x: the paper's gains and clamped model extrapolated)
FLYABLE_SPEEDS_MPS = (0.7, 2.6)
LATERAL_HEADING_SCALE = math.pi / 4.0 / 10.0  # (pi/4) a_lat / (10 V_W)

OBS_SIZE = N_OBS


@dataclass(frozen=True)
class SwitchRule:
    """When the semi-adaptation hands over to the correction phase (s, m/s)."""

    min_adaptation_s: float = 6.0
    max_adaptation_s: float = 25.0
    still_speed_mps: float = 0.03
    still_time_s: float = 2.0
    filter_time_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("min_adaptation_s", "max_adaptation_s", "still_speed_mps", "still_time_s", "filter_time_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"SwitchRule.{name} must be finite and >= 0, got {v!r}")
        if self.max_adaptation_s < self.min_adaptation_s:
            raise ValueError(
                f"SwitchRule.max_adaptation_s must be >= min_adaptation_s ({self.min_adaptation_s}), "
                f"got {self.max_adaptation_s}"
            )
        if self.filter_time_s <= 0.0:
            raise ValueError("SwitchRule.filter_time_s must be > 0")


# -- the loops as pure functions (scalars or arrays) ----------------------------------------------
def guidance_forward(dx_m: Any, dx_rate_mps: Any, gains: CascadeGains) -> Any:
    """Fore/aft PD: commanded acceleration along x_w (m/s^2) from ``dx = x_sp - x`` and its rate."""
    return gains.k_px * dx_m + gains.k_dx * dx_rate_mps


def guidance_vertical(dh_m: Any, dh_rate_mps: Any, gains: CascadeGains) -> Any:
    """Vertical PD: commanded upward acceleration (m/s^2) from ``dH = H_sp - H`` and its rate."""
    return gains.k_pz * dh_m + gains.k_dz * dh_rate_mps


def guidance_lateral(
    dy_m: Any, dy_rate_mps: Any, dy_integral_ms: Any, wind_speed_mps: float, gains: CascadeGains
) -> Any:
    """Lateral PID: heading offset from the set-point heading (rad, clamped to +-45 deg) from
    ``dy = y_sp - y``, its rate and its time integral."""
    a_lat = gains.k_py * dy_m + gains.k_dy * dy_rate_mps + gains.k_iy * dy_integral_ms
    return np.clip(LATERAL_HEADING_SCALE * a_lat / wind_speed_mps, -HEADING_LIMIT_RAD, HEADING_LIMIT_RAD)


def speed_thrust_inverse(
    model: ClampedModel, accel_forward_mps2: Any, accel_up_mps2: Any, mass_g: float = PAPER_MASS_G
) -> tuple[Any, Any]:
    """``m A^-1 [a_fwd, a_up]``: the pitch (deg) and throttle (%) increments that the clamped
    airframe's model says produce these accelerations."""
    inv = np.linalg.inv(model.a_matrix)
    f_fwd = mass_g * np.asarray(accel_forward_mps2, dtype=np.float64)
    f_up = mass_g * np.asarray(accel_up_mps2, dtype=np.float64)
    return inv[0, 0] * f_fwd + inv[0, 1] * f_up, inv[1, 0] * f_fwd + inv[1, 1] * f_up


# -- the whole controller for a batch, compiled ----------------------------------------------------
# controller state per row
(
    X_TIME,
    X_CORRECTING,
    X_SWITCH_TIME,
    X_STILL_TIME,
    X_FILT_V,  # 2: forward, up
    _X5,
    X_FILT_E,  # 2
    _X7,
    X_FROZEN,  # 2
    _X9,
    X_V_ERROR,  # 2: v_ref - v
    _X11,
    X_A_SP_PREV,  # 2
    _X13,
    X_ACCEL,  # 2: measured, low-pass
    _X15,
    X_LAST_V,  # 2: velocity at the last new sample
    _X17,
    X_LAST_CAPTURE,
    X_PREV_V,  # 2: velocity at the previous control step
    _X20,
    X_LAT_INT,
    X_CMD,  # 3: pitch deg, heading deg, throttle %
) = range(23)
X_P0 = 25  # 2: forward and height position where the adaptation started (m)
N_CTRL_STATE = 27
# controller parameters
CTRL_PARAMS = (
    "k_px",
    "k_dx",
    "k_py",
    "k_iy",
    "k_dy",
    "k_pz",
    "k_dz",
    "k_pv",
    "k_iv",
    "k_pf",
    "k_if",
    "gamma",
    "wind_speed_mps",
    "dt_s",
    "pitch0_deg",
    "throttle0_pct",
    "ainv_00",
    "ainv_01",
    "ainv_10",
    "ainv_11",
    "heading_set_point_rad",
    "accel_filter_hz",
    "stale_after_s",
    "v_error_limit_fwd",
    "v_error_limit_up",
    "lateral_limit",
    "min_adaptation_s",
    "max_adaptation_s",
    "still_speed_mps",
    "still_time_s",
    "filter_time_s",
)
N_CTRL_PARAMS = len(CTRL_PARAMS)
_CP = {name: i for i, name in enumerate(CTRL_PARAMS)}
(
    P_K_PX,
    P_K_DX,
    P_K_PY,
    P_K_IY,
    P_K_DY,
    P_K_PZ,
    P_K_DZ,
    P_K_PV,
    P_K_IV,
    P_K_PF,
    P_K_IF,
    P_GAMMA,
    P_WIND,
    P_DT,
    P_PITCH0,
    P_THROTTLE0,
    P_AINV_00,
    P_AINV_01,
    P_AINV_10,
    P_AINV_11,
    P_HEADING_SP,
    P_ACCEL_FILTER_HZ,
    P_STALE_AFTER,
    P_V_ERROR_LIMIT,  # 2: forward, up
    _P24,
    P_LATERAL_LIMIT,
    P_MIN_ADAPTATION,
    P_MAX_ADAPTATION,
    P_STILL_SPEED,
    P_STILL_TIME,
    P_FILTER_TIME,
) = (_CP[name] for name in CTRL_PARAMS)


def initial_controller_state(n: int) -> np.ndarray:
    """(n, N_CTRL_STATE) controller state at the start of a flight."""
    x = np.zeros((n, N_CTRL_STATE))
    x[:, X_SWITCH_TIME] = np.nan
    x[:, X_LAST_CAPTURE] = np.nan
    return x


@njit(cache=True)
def cascade_step(obs: np.ndarray, x: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
    """One control period for every row: observations (n, 18), controller state (n, 27),
    parameters (n, N_CTRL_PARAMS) one row per observation row, or (1, N_CTRL_PARAMS) shared
    (see :data:`CTRL_PARAMS`); writes commands (n, 3): pitch deg, heading deg, throttle %."""
    shared = params.shape[0] == 1
    for r in range(obs.shape[0]):
        p = params[0] if shared else params[r]
        dt = p[P_DT]
        k_filt = 1.0 - math.exp(-dt / p[P_FILTER_TIME])
        xr = x[r]
        t = xr[X_TIME]
        age = obs[r, O_AGE]
        fresh = age <= p[P_STALE_AFTER]
        dx, dy, dh = -obs[r, O_ERROR], -obs[r, O_ERROR + 1], obs[r, O_ERROR + 2]  # set-point minus position; H = -z
        # forward, lateral, upward velocity
        v_f, v_y, v_u = obs[r, O_VELOCITY], obs[r, O_VELOCITY + 1], -obs[r, O_VELOCITY + 2]

        # measured acceleration: differentiate the velocity estimate between samples
        capture = t - age
        last = xr[X_LAST_CAPTURE]
        if math.isnan(last):
            xr[X_LAST_CAPTURE] = capture
            xr[X_LAST_V], xr[X_LAST_V + 1] = v_f, v_u
            xr[X_P0], xr[X_P0 + 1] = dx, dh  # the first sample: where the adaptation starts
        elif capture > last + 1e-6:
            gap = capture - last
            alpha = 1.0 - math.exp(-2.0 * math.pi * p[P_ACCEL_FILTER_HZ] * gap)
            xr[X_ACCEL] += alpha * ((v_f - xr[X_LAST_V]) / gap - xr[X_ACCEL])
            xr[X_ACCEL + 1] += alpha * ((v_u - xr[X_LAST_V + 1]) / gap - xr[X_ACCEL + 1])
            xr[X_LAST_CAPTURE] = capture
            xr[X_LAST_V], xr[X_LAST_V + 1] = v_f, v_u

        # guidance (a zero set-point while the link is silent)
        a_f = p[P_K_PX] * dx - p[P_K_DX] * v_f if fresh else 0.0
        a_u = p[P_K_PZ] * dh - p[P_K_DZ] * v_u if fresh else 0.0
        if fresh:
            xr[X_LAT_INT] = min(max(xr[X_LAT_INT] + dy * dt, -p[P_LATERAL_LIMIT]), p[P_LATERAL_LIMIT])
        a_lat = p[P_K_PY] * dy - p[P_K_DY] * v_y + p[P_K_IY] * xr[X_LAT_INT]
        d_psi = min(max(LATERAL_HEADING_SCALE * a_lat / p[P_WIND], -HEADING_LIMIT_RAD), HEADING_LIMIT_RAD)
        heading = p[P_HEADING_SP] + d_psi

        correcting = xr[X_CORRECTING] > 0.5
        # correction phase: v_ref(k) = v_ref(k-1) + dt a_sp(k-1), kept as the error v_ref - v
        if correcting:
            for j, v in ((0, v_f), (1, v_u)):
                e = xr[X_V_ERROR + j] + dt * xr[X_A_SP_PREV + j] - (v - xr[X_PREV_V + j])
                lim = p[P_V_ERROR_LIMIT + j]
                xr[X_V_ERROR + j] = min(max(e, -lim), lim)

        # semi-adaptation bookkeeping and the phase switch
        xr[X_FILT_V] += k_filt * (v_f - xr[X_FILT_V])
        xr[X_FILT_V + 1] += k_filt * (v_u - xr[X_FILT_V + 1])
        e_f = dx - xr[X_P0]  # error from the position where the adaptation started
        e_u = dh - xr[X_P0 + 1]
        xr[X_FILT_E] += k_filt * (e_f - xr[X_FILT_E])
        xr[X_FILT_E + 1] += k_filt * (e_u - xr[X_FILT_E + 1])
        switched = False
        if not correcting:
            still = abs(xr[X_FILT_V]) < p[P_STILL_SPEED] and abs(xr[X_FILT_V + 1]) < p[P_STILL_SPEED]
            xr[X_STILL_TIME] = xr[X_STILL_TIME] + dt if still else 0.0
            if (t >= p[P_MIN_ADAPTATION] and xr[X_STILL_TIME] >= p[P_STILL_TIME]) or t >= p[P_MAX_ADAPTATION]:
                switched = True
                correcting = True
                xr[X_CORRECTING] = 1.0
                xr[X_SWITCH_TIME] = t
                xr[X_FROZEN] = p[P_GAMMA] * xr[X_FILT_E]
                xr[X_FROZEN + 1] = p[P_GAMMA] * xr[X_FILT_E + 1]
                xr[X_V_ERROR] = 0.0  # v_ref starts at the measured velocity
                xr[X_V_ERROR + 1] = 0.0
                xr[X_ACCEL] = 0.0
                xr[X_ACCEL + 1] = 0.0

        # speed-thrust: the input u of m A^-1 u
        if correcting:
            ar_f = 0.0 if switched else xr[X_A_SP_PREV]
            ar_u = 0.0 if switched else xr[X_A_SP_PREV + 1]
            # the paper's k_pF, k_iF act on the forward axis, k_pV, k_iV on the vertical one
            u_f = a_f + p[P_K_PF] * (ar_f - xr[X_ACCEL]) + p[P_K_IF] * xr[X_V_ERROR] + xr[X_FROZEN]
            u_u = a_u + p[P_K_PV] * (ar_u - xr[X_ACCEL + 1]) + p[P_K_IV] * xr[X_V_ERROR + 1] + xr[X_FROZEN + 1]
            xr[X_A_SP_PREV], xr[X_A_SP_PREV + 1] = a_f, a_u
        else:
            u_f = p[P_GAMMA] * e_f
            u_u = p[P_GAMMA] * e_u
        xr[X_PREV_V], xr[X_PREV_V + 1] = v_f, v_u

        pitch_raw = p[P_PITCH0] + p[P_AINV_00] * u_f + p[P_AINV_01] * u_u
        throttle_raw = p[P_THROTTLE0] + p[P_AINV_10] * u_f + p[P_AINV_11] * u_u
        pitch = min(max(pitch_raw, PITCH_LIMITS_DEG[0]), PITCH_LIMITS_DEG[1])
        throttle = min(max(throttle_raw, THROTTLE_LIMITS_PCT[0]), THROTTLE_LIMITS_PCT[1])
        if correcting and (pitch != pitch_raw or throttle != throttle_raw):
            # the firmware's conditional integration: a saturated command zeroes the reference
            # acceleration, so that v_ref (the integrators) holds while the vehicle cannot follow
            xr[X_A_SP_PREV], xr[X_A_SP_PREV + 1] = 0.0, 0.0
        out[r, 0] = pitch
        out[r, 1] = math.degrees(heading)
        out[r, 2] = throttle
        xr[X_CMD], xr[X_CMD + 1], xr[X_CMD + 2] = pitch, out[r, 1], throttle
        xr[X_TIME] = t + dt


def _action_map(base: Any) -> tuple[np.ndarray, np.ndarray]:
    """Scale and offset with ``action = scale * command + offset`` per axis, from the env's
    :class:`~delfly_gym.envs.layout.ActionMap`.

    Taken from the map's float32 actions of two commands per axis (as in 0.1.0), not from its
    exact ``1 / scale``: the two differ in the last bit of some float32 actions, and the
    published tables were flown with this form (switching is a behaviour change to re-measure).
    """
    amap = base.action_map
    if amap.mode != "attitude":
        raise ValueError(f"env must use action_mode='attitude', got {amap.mode!r}")
    c_lo, c_hi = np.array([30.0, -10.0, 40.0]), np.array([60.0, 10.0, 60.0])
    lo = amap.to_action(**dict(zip(amap.names, c_lo.tolist(), strict=True))).astype(np.float64)
    hi = amap.to_action(**dict(zip(amap.names, c_hi.tolist(), strict=True))).astype(np.float64)
    scale = (hi - lo) / (c_hi - c_lo)
    return scale, lo - scale * c_lo


class CascadeController:
    """The paper's cascade controller for ``DelFly-PositionHold-v0`` (attitude action mode).

    Args:
        env: the env it will fly, wrapped or not (or its ``unwrapped``); the tunnel speed, the
            control period and the command-to-action conversion are read from it.
        gains: guidance and speed-thrust gains, or a function of the tunnel speed giving them
            (for a vector env whose rows fly different speeds); default the paper's column for
            the tunnel speed (:func:`~baselines.paper_tables.paper_gains`).
        model: the feed-forward force model, or a function of the tunnel speed; default the
            paper's clamped airframe interpolated at the tunnel speed
            (:func:`~baselines.paper_tables.clamped_model`).
        switch: the adaptation-to-correction rule.
        heading_set_point_rad: heading held at zero lateral error (0: nose into the wind).
        accel_filter_hz: low-pass cut-off of the differentiated velocity (the measured
            acceleration of the P term).
        stale_after_s: sample age beyond which the link counts as silent.
        integrator_limit_mps2: anti-windup: bound of the speed-thrust integral terms
            ``k_i (v_ref - v)`` (m/s^2 per axis).
        lateral_integrator_limit_deg: anti-windup: bound of the lateral integral term's share of
            the heading offset (deg).
        extrapolate: fly tunnel speeds outside :data:`FLYABLE_SPEEDS_MPS` (0.7-2.6 m/s) too,
            where it does not hold the vehicle (refused by default).

    Raises:
        ValueError: an env not in attitude action mode, or an argument out of its range.
    """

    def __init__(
        self,
        env: Any,
        gains: CascadeGains | None = None,
        model: ClampedModel | None = None,
        switch: SwitchRule | None = None,
        heading_set_point_rad: float = 0.0,
        accel_filter_hz: float = 2.0,
        stale_after_s: float = 0.25,
        integrator_limit_mps2: float = 3.0,
        lateral_integrator_limit_deg: float = 30.0,
        extrapolate: bool = False,
    ) -> None:
        base = getattr(env, "unwrapped", env)
        for attr in ("config", "action_map", "action_mode"):
            if not hasattr(base, attr):
                raise ValueError(f"env must be a DelFlyPositionHoldEnv (wrapped or not); it lacks {attr!r}")
        if base.action_mode != "attitude":
            raise ValueError(f"env must use action_mode='attitude', got {base.action_mode!r}")
        if not (math.isfinite(heading_set_point_rad) and abs(heading_set_point_rad) <= HEADING_LIMIT_RAD):
            raise ValueError(f"heading_set_point_rad must be in [-pi/4, pi/4], got {heading_set_point_rad!r}")
        for name, value, lo, hi in (
            ("accel_filter_hz", accel_filter_hz, 0.01, 100.0),
            ("stale_after_s", stale_after_s, 0.01, 10.0),
            ("integrator_limit_mps2", integrator_limit_mps2, 0.0, 20.0),
            ("lateral_integrator_limit_deg", lateral_integrator_limit_deg, 0.0, 45.0),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")
        speeds = getattr(base, "wind_speeds_mps", None)
        all_speeds = np.atleast_1d(speeds if speeds is not None else base.config.wind_speed_mps)
        lo, hi = FLYABLE_SPEEDS_MPS
        if not extrapolate and (all_speeds.min() < lo or all_speeds.max() > hi):
            raise ValueError(
                f"the cascade controller holds the vehicle at tunnel speeds {lo}-{hi} m/s (measured: outside, its "
                "gain tables and feed-forward, made for 0.8-2.4 m/s, fly it out of the test section within "
                f"seconds), got {sorted(set(all_speeds.tolist()))}; pass extrapolate=True to fly it anyway"
            )
        if not (gains is None or isinstance(gains, CascadeGains) or callable(gains)):
            raise ValueError(f"gains must be a CascadeGains, a function of the tunnel speed or None, got {gains!r}")
        if not (model is None or isinstance(model, ClampedModel) or callable(model)):
            raise ValueError(f"model must be a ClampedModel, a function of the tunnel speed or None, got {model!r}")
        # a vector env's rows may fly different tunnel speeds: one parameter row each
        speeds = getattr(base, "wind_speeds_mps", None)
        self.wind_speeds_mps = (
            np.asarray(speeds, dtype=np.float64) if speeds is not None else np.array([base.config.wind_speed_mps])
        )
        self.wind_speed_mps = float(self.wind_speeds_mps[0])
        self.dt_s = float(base.config.control_dt_s)
        self._gains_of = gains if callable(gains) else (paper_gains if gains is None else (lambda v, g=gains: g))
        self._model_of = model if callable(model) else (clamped_model if model is None else (lambda v, m=model: m))
        self.gains = self._gains_of(self.wind_speed_mps)
        self.model = self._model_of(self.wind_speed_mps)
        self.switch = switch if switch is not None else SwitchRule()
        self.heading_set_point_rad = float(heading_set_point_rad)
        self.accel_filter_hz = float(accel_filter_hz)
        self.stale_after_s = float(stale_after_s)
        self.integrator_limit_mps2 = float(integrator_limit_mps2)
        self.lateral_integrator_limit_deg = float(lateral_integrator_limit_deg)
        self._action_scale, self._action_offset = _action_map(base)
        self.params = self._parameter_rows()
        self.state = initial_controller_state(1)
        self._out = np.zeros((1, 3))

    @classmethod
    def from_firmware(
        cls, env: Any, firmware: FirmwareGains | Mapping[str, object], **kwargs: Any
    ) -> CascadeController:
        """The cascade with the guidance and speed-thrust gains of a firmware gain set, e.g. a
        flight log's airframe defines (``{"DELFLY_GUIDANCE.LATERAL_PGAIN": "80", ...}``) or a
        :class:`~baselines.firmware.FirmwareGains`, converted to the paper's units (lateral
        ``LATERAL_RATIO x gain / 1000``, speed-thrust percentages / 100, the vertical double
        pole). The attitude gains of the set are the vehicle's: fly an env made with
        ``attitude_gains=FirmwareGains.attitude_gains()``. ``kwargs``: the other arguments of
        :class:`CascadeController`.
        """
        fw = firmware if isinstance(firmware, FirmwareGains) else FirmwareGains.from_defines(firmware)
        return cls(env, gains=fw.cascade_gains(), **kwargs)

    def set_gains(self, gains: CascadeGains) -> None:
        """Fly ``gains`` from the next step on (an in-flight settings change); the
        controller's state (phase, integrators, filters) carries over."""
        if not isinstance(gains, CascadeGains):
            raise ValueError(f"gains must be a CascadeGains, got {type(gains).__name__}")
        self.gains = gains
        self._gains_of = lambda v, g=gains: g
        self.params = self._parameter_rows()

    def _parameter_rows(self) -> np.ndarray:
        """(1 or n, N_CTRL_PARAMS): one row per env row where the tunnel speeds differ."""
        speeds = self.wind_speeds_mps
        distinct, index = np.unique(speeds, return_inverse=True)
        table = np.array([self._parameter_vector(float(v)) for v in distinct])
        return table[:1] if len(distinct) == 1 else table[index]

    def _parameter_vector(self, wind_speed_mps: float) -> np.ndarray:
        g, m, sw = self._gains_of(wind_speed_mps), self._model_of(wind_speed_mps), self.switch
        a_inv = PAPER_MASS_G * np.linalg.inv(m.a_matrix)
        k_i = np.array([g.k_if, g.k_iv])  # forward, vertical
        v_lim = np.where(k_i > 0.0, self.integrator_limit_mps2 / np.maximum(k_i, 1e-12), np.inf)
        # the heading share k_iy int(dy) (pi/40) / V_W bounded: the bound on int(dy) in m s
        lat = math.radians(self.lateral_integrator_limit_deg) * wind_speed_mps / LATERAL_HEADING_SCALE
        values = {
            **{k: getattr(g, k) for k in ("k_px", "k_dx", "k_py", "k_iy", "k_dy", "k_pz", "k_dz")},
            **{k: getattr(g, k) for k in ("k_pv", "k_iv", "k_pf", "k_if", "gamma")},
            "wind_speed_mps": wind_speed_mps,
            "dt_s": self.dt_s,
            "pitch0_deg": m.pitch0_deg,
            "throttle0_pct": m.throttle0_pct,
            "ainv_00": a_inv[0, 0],
            "ainv_01": a_inv[0, 1],
            "ainv_10": a_inv[1, 0],
            "ainv_11": a_inv[1, 1],
            "heading_set_point_rad": self.heading_set_point_rad,
            "accel_filter_hz": self.accel_filter_hz,
            "stale_after_s": self.stale_after_s,
            "v_error_limit_fwd": v_lim[0],
            "v_error_limit_up": v_lim[1],
            "lateral_limit": lat / g.k_iy if g.k_iy > 0.0 else np.inf,
            "min_adaptation_s": sw.min_adaptation_s,
            "max_adaptation_s": sw.max_adaptation_s,
            "still_speed_mps": sw.still_speed_mps,
            "still_time_s": sw.still_time_s,
            "filter_time_s": sw.filter_time_s,
        }
        return np.array([float(values[k]) for k in CTRL_PARAMS])

    # -- state -------------------------------------------------------------------------------------
    def reset(self, index: int | np.ndarray | None = None) -> None:
        """Forget the flight so far (all rows, or the given rows): back to semi-adaptation."""
        fresh = initial_controller_state(1)[0]
        if index is None:
            self.state[:] = fresh
        else:
            self.state[index] = fresh

    @property
    def correcting(self) -> np.ndarray:
        """(n,) whether each row has left the semi-adaptation phase."""
        return self.state[:, X_CORRECTING] > 0.5

    @property
    def switch_time_s(self) -> np.ndarray:
        """(n,) flight time at which each row switched to the correction phase (NaN: not yet)."""
        return self.state[:, X_SWITCH_TIME].copy()

    @property
    def last_command(self) -> np.ndarray:
        """(n, 3) the last commands: pitch (deg), heading (deg), throttle (%)."""
        return self.state[:, X_CMD : X_CMD + 3].copy()

    @property
    def lateral_integral(self) -> np.ndarray:
        """(n,) the lateral integrator ``int(dy) dt`` (m s)."""
        return self.state[:, X_LAT_INT].copy()

    # -- SB3-style interface ---------------------------------------------------------------------
    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """The action for an observation (18,) or a batch (n, 18); SB3's signature.

        ``episode_start`` (bool per row) resets those rows first; the controller keeps its own
        state, so ``state`` is passed through unchanged (``None`` like a feed-forward SB3 policy).
        ``deterministic`` is accepted for compatibility: the controller has no randomness.
        """
        commands = self.step(observation, episode_start)
        actions = (commands * self._action_scale + self._action_offset).astype(np.float32)
        np.clip(actions, -1.0, 1.0, out=actions)
        return (actions[0] if np.ndim(observation) == 1 else actions), state

    def step(self, observation: np.ndarray, episode_start: np.ndarray | None = None) -> np.ndarray:
        """Advance by one control period: (n, 3) commands (pitch deg, heading deg, throttle %)
        for observations (18,) or (n, 18)."""
        obs = np.asarray(observation, dtype=np.float64)
        obs2 = obs.reshape(1, -1) if obs.ndim == 1 else obs
        if obs2.ndim != 2 or obs2.shape[1] != OBS_SIZE:
            raise ValueError(f"observation must have shape (18,) or (n, 18), got {obs.shape}")
        if not np.all(np.isfinite(obs2)):
            raise ValueError("observation must be finite")
        n = obs2.shape[0]
        if self.params.shape[0] > 1 and n != self.params.shape[0]:
            raise ValueError(
                f"observation must have one row per env row ({self.params.shape[0]}: their tunnel speeds "
                f"differ), got {n}"
            )
        if n != self.state.shape[0]:
            self.state = initial_controller_state(n)
            self._out = np.zeros((n, 3))
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.shape[0] != n:
                raise ValueError(f"episode_start must have {n} entries, got {starts.shape[0]}")
            if starts.any():
                self.reset(np.flatnonzero(starts))
        cascade_step(np.ascontiguousarray(obs2), self.state, self.params, self._out)
        return self._out.copy()
