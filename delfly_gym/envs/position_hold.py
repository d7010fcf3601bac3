"""``DelFly-PositionHold-v0``: hold a DelFly II still in the wind tunnel, precisely enough for PIV."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..metrics import PIV_THRESHOLD_M, PIV_WINDOW_S
from ..plant.attitude import AttitudeGains
from ..plant.dynamics import Q_ROLL, Q_VX, Q_X, S_FLAP_HZ, S_TIME, S_VOLT, P
from ..plant.simulator import PlantConfig, TunnelSimulator
from .kernels import (
    F_BATTERY_EMPTY,
    F_CRASHED,
    F_NUMERICAL,
    F_OUT_OF_BOUNDS,
    HEADING_HALF_RANGE_DEG,
    OBS_HIGH,
    OBS_LOW,
    PITCH_CENTER_DEG,
    PITCH_HALF_RANGE_DEG,
    T_ALIVE,
    T_PIV,
    T_POSITION,
    T_THROTTLE,
    THROTTLE_CENTER_PCT,
    THROTTLE_HALF_RANGE_PCT,
    TaskBatch,
    trim_actions,
)

DEFAULT_REWARD_WEIGHTS = {"piv": 1.0, "alive": 0.5, "position": 1.0, "throttle": 0.1}
OBS_NAMES = (
    "tracked_error_x_m",
    "tracked_error_y_m",
    "tracked_error_z_m",
    "sample_age_s",
    "velocity_estimate_x_mps",
    "velocity_estimate_y_mps",
    "velocity_estimate_z_mps",
    "ahrs_roll_rad",
    "ahrs_pitch_rad",
    "ahrs_yaw_rad",
    "gyro_p_rad_s",
    "gyro_q_rad_s",
    "gyro_r_rad_s",
    "battery_voltage_v",
    "previous_action_0",
    "previous_action_1",
    "previous_action_2",
    "tunnel_speed_mps",
)
_ROW0 = np.zeros(1, dtype=np.int64)


def make_task_batch(
    n: int, config: PlantConfig, box_m: np.ndarray, weights: dict[str, float], episode_duration_s: float
) -> TaskBatch:
    """The task arrays for ``n`` episodes of this env's configuration."""
    window = max(1, int(round(PIV_WINDOW_S * config.control_rate_hz)))
    w = np.array([weights["piv"], weights["alive"], weights["position"], weights["throttle"]])
    scalars = np.array(
        [
            PIV_THRESHOLD_M,
            config.battery_params.critical_voltage_v,
            1.0 if config.battery else 0.0,
            config.fixed_voltage_v,
            config.wind_speed_mps,
            config.control_dt_s,
            episode_duration_s,
        ]
    )
    return TaskBatch(n, window, box_m, w, scalars)


class DelFlyPositionHoldEnv(gym.Env[np.ndarray, np.ndarray]):
    """Hold a flapping-wing DelFly II at a fixed point of an open-jet wind tunnel.

    ## Description
    The DelFly II (23 g, X-wing clap-and-peel, conventional tail, no roll control) flies free in
    the TU Delft Open Jet Facility, as in Karasek et al., "First free-flight flow visualisation of
    a flapping-wing robot". A stereo-PIV plane behind it can film its wake when the rms position
    error over the next 2 s is below 25 mm in every axis. The plant is a MuJoCo free body with a
    quasi-steady flapping-wing aerodynamic model fitted to the paper's wind-tunnel data, the
    on-board Paparazzi attitude loop, servo and motor lags, a sagging LiPo, Dryden turbulence, an
    IMU/AHRS with heading drift, and motion tracking that reaches the autopilot over a lossy,
    jittery, delayed 30 Hz WiFi link.

    Tunnel frame ``w``: x_w upstream (against the wind), z_w down, y_w completes a right-handed
    set. Body frame ``f``: x_f to the nose, y_f starboard, z_f opposite the fin. Set-point: the
    origin, or ``reset(options={"set_point_m": ...})`` / the ``set_point_m`` attribute.

    ## Action space
    ``Box(-1, 1, (3,), float32)``. Mode ``"attitude"`` (default): set-points for the on-board
    attitude loop. Mode ``"actuator"``: the loop is bypassed.

    | idx | attitude mode                     | actuator mode                     |
    |-----|-----------------------------------|-----------------------------------|
    | 0   | pitch 45 + 45 a deg (0..90)       | elevator a x limit (+ nose up)    |
    | 1   | heading 45 a deg (-45..45)        | rudder a x limit (+ nose right)   |
    | 2   | throttle 50 + 50 a % (0..100)     | throttle 50 + 50 a % (0..100)     |

    ``env.unwrapped.command_to_action(...)`` and ``action_to_command(...)`` convert to and from
    these physical units. A NaN or infinite action raises ``ValueError``.

    ## Observation space
    ``Box((18,), float32)``: only what the autopilot could know. The AHRS estimate and the gyro
    rates are those of the foam-mounted autopilot board, in the firmware's Paparazzi body frame
    (the fuselage pitched down by the pitch offset) converted to the fuselage frame: they carry
    the board's flap-frequency rocking and the estimate's slow errors.

    | idx   | observation                                               | unit  | frame |
    |-------|-----------------------------------------------------------|-------|-------|
    | 0-2   | latest received tracking sample minus set-point (x, y, z) | m     | w     |
    | 3     | age of that sample (capture to now)                       | s     |       |
    | 4-6   | velocity estimate from the received samples (10 Hz LPF)   | m/s   | w     |
    | 7-9   | AHRS roll, pitch, yaw estimate (3-2-1) of the fuselage    | rad   | w->f  |
    | 10-12 | gyro rates p, q, r (of the autopilot board)               | rad/s | f     |
    | 13    | battery voltage                                           | V     |       |
    | 14-16 | previous action                                           | -     |       |
    | 17    | tunnel speed set-point V_W                                | m/s   |       |

    ## Rewards
    ``reward = piv + alive + position + throttle`` (each in ``info["reward_terms"]``):

    * ``piv``: ``w_piv`` when the rms of the true position error over the last 2 s is below 25 mm
      in every axis (the paper's criterion in causal form; 0 during the first 2 s);
    * ``alive``: ``w_alive`` every step (leaving the test section forfeits it);
    * ``position``: ``-w_position min(|e|^2 / (0.1 m)^2, 1)``;
    * ``throttle``: ``-w_throttle min((delta a_throttle / 0.1)^2, 1)``, steady thrust during a
      measurement.

    Default weights ``piv=1, alive=0.5, position=1, throttle=0.1`` (``reward_weights``).

    ## Starting state
    Trimmed steady flight at the tunnel speed with uniform position offsets of up to
    ``initial_offset_m`` per axis, 0.02 m/s velocity noise, 1 deg pitch and 2 deg heading noise,
    random flap phase and turbulence, sensor errors and link phase drawn from their stationary
    distributions. ``reset(options={"exact_trim": True})`` starts exactly in trim.

    ## Episode end
    Terminated when the vehicle leaves the safety box (``safety_box_m``, default +-1.0 m along
    x_w, +-1.2 m in y_w and z_w: the test section), its attitude leaves the envelope
    (|roll| > 90 deg or pitch outside -30..120 deg), the battery reaches its critical voltage, or
    the simulation blows up (flag ``numerical_error``; the observation stays finite). Truncated
    after ``episode_duration_s`` (default 60 s).

    ## Arguments
    ``gymnasium.make("delfly_gym:DelFly-PositionHold-v0", wind_speed_mps=1.2, ...)``; every
    keyword of :class:`~delfly_gym.plant.simulator.PlantConfig` (disturbances, rates, component
    parameters) plus ``action_mode``, ``episode_duration_s``, ``initial_offset_m``,
    ``safety_box_m``, ``reward_weights``, ``render_mode``, ``render_width``, ``render_height``.
    Invalid values raise ``ValueError`` naming the argument and its valid range.

    ## Version history
    * v0: initial release. Before 1.0 the trajectory a seed gives may change between 0.x
      releases (random streams, sampling rates, re-identified physics: the plant was
      re-identified on the July 2016 flight logs in 0.1); the calibrated statistics are
      re-checked each time (README "Calibration", "Against real flights").
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(
        self,
        wind_speed_mps: float = 1.2,
        action_mode: str = "attitude",
        episode_duration_s: float = 60.0,
        initial_offset_m: float = 0.05,
        safety_box_m: tuple[float, float, float] = (1.0, 1.2, 1.2),
        reward_weights: dict[str, float] | None = None,
        render_mode: str | None = None,
        render_width: int = 640,
        render_height: int = 480,
        **plant_kwargs: Any,
    ) -> None:
        if action_mode not in ("attitude", "actuator"):
            raise ValueError(f"action_mode must be 'attitude' or 'actuator', got {action_mode!r}")
        if not (isinstance(episode_duration_s, (int, float)) and 0.1 <= episode_duration_s <= 3600.0):
            raise ValueError(f"episode_duration_s must be in [0.1, 3600], got {episode_duration_s!r}")
        if not (isinstance(initial_offset_m, (int, float)) and 0.0 <= initial_offset_m <= 0.5):
            raise ValueError(f"initial_offset_m must be in [0, 0.5], got {initial_offset_m!r}")
        box = np.asarray(safety_box_m, dtype=np.float64)
        if box.shape != (3,) or not np.all(np.isfinite(box)) or np.any(box <= 0.05) or np.any(box > 5.0):
            raise ValueError(f"safety_box_m must be three half-widths in (0.05, 5] m, got {safety_box_m!r}")
        weights = dict(DEFAULT_REWARD_WEIGHTS)
        for k, v in (reward_weights or {}).items():
            if k not in weights:
                raise ValueError(f"reward_weights keys must be among {sorted(weights)}, got {k!r}")
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"reward_weights[{k!r}] must be finite and >= 0, got {v!r}")
            weights[k] = float(v)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        unknown = set(plant_kwargs) - set(PlantConfig.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown arguments {sorted(unknown)}")
        try:
            self.config = PlantConfig(wind_speed_mps=wind_speed_mps, **plant_kwargs)
        except TypeError as exc:  # wrong type for a dataclass field
            raise ValueError(str(exc)) from exc
        self.action_mode = action_mode
        self.episode_duration_s = float(episode_duration_s)
        self.initial_offset_m = float(initial_offset_m)
        self.safety_box_m = box
        self.reward_weights = weights
        self.render_mode = render_mode
        self.render_width = int(render_width)
        self.render_height = int(render_height)
        self.metadata = {**self.metadata, "render_fps": self.config.control_rate_hz}

        self.sim = TunnelSimulator(self.config, num_vehicles=1)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.observation_space = spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)
        self.task = make_task_batch(1, self.config, box, weights, self.episode_duration_s)
        self._renderer = None
        self._viewer = None

    @property
    def set_point_m(self) -> np.ndarray:
        """The set-point (tunnel frame, m); assigning it takes effect from the next step."""
        return self.task.set_point[0]

    @set_point_m.setter
    def set_point_m(self, value: np.ndarray) -> None:
        sp = np.asarray(value, dtype=np.float64)
        if sp.shape != (3,) or not np.all(np.isfinite(sp)):
            raise ValueError(f"set_point_m must be three finite numbers, got {value!r}")
        self.task.set_point[0] = sp

    def set_attitude_gains(self, gains: AttitudeGains) -> None:
        """Change the on-board attitude loop's gains from the next step on (an in-flight
        settings uplink, e.g. the flight logs' yaw D gain switched from 0 to 200); the loop's
        references and integrators carry over. ``reset()`` restores the configured gains
        (``attitude_gains``, default the paper's set for the tunnel speed).
        :meth:`AttitudeGains.from_firmware` converts the firmware's integer gains.

        Raises:
            ValueError: ``gains`` is not an :class:`~delfly_gym.plant.attitude.AttitudeGains`.
        """
        self.sim.set_attitude_gains(gains, [0])

    @property
    def attitude_gains(self) -> AttitudeGains:
        """The on-board attitude loop's gains in force."""
        return AttitudeGains.from_array(self.sim.gains[0])

    # -- unit conversions ------------------------------------------------------------------------
    def command_to_action(self, **command: float) -> np.ndarray:
        """Action for a command in physical units.

        Attitude mode: ``pitch_deg``, ``heading_deg``, ``throttle_pct``. Actuator mode:
        ``elevator_deg``, ``rudder_deg``, ``throttle_pct``. Out-of-range commands are clipped.
        """
        names = self._command_names()
        if set(command) != set(names):
            raise ValueError(
                f"command_to_action takes exactly {names} in {self.action_mode!r} mode, got {sorted(command)}"
            )
        if self.action_mode == "attitude":
            a0 = (command["pitch_deg"] - PITCH_CENTER_DEG) / PITCH_HALF_RANGE_DEG
            a1 = command["heading_deg"] / HEADING_HALF_RANGE_DEG
        else:
            lim = math.degrees(self.config.servo.limit_rad)
            a0 = command["elevator_deg"] / lim
            a1 = command["rudder_deg"] / lim
        a2 = (command["throttle_pct"] - THROTTLE_CENTER_PCT) / THROTTLE_HALF_RANGE_PCT
        return np.array([min(max(a, -1.0), 1.0) for a in (a0, a1, a2)], dtype=np.float32)

    def action_to_command(self, action: np.ndarray) -> dict[str, float]:
        """The physical command (deg, %) an action stands for; the inverse of
        :meth:`command_to_action`."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(3), -1.0, 1.0)
        throttle = THROTTLE_CENTER_PCT + THROTTLE_HALF_RANGE_PCT * a[2]
        if self.action_mode == "attitude":
            return {
                "pitch_deg": PITCH_CENTER_DEG + PITCH_HALF_RANGE_DEG * a[0],
                "heading_deg": HEADING_HALF_RANGE_DEG * a[1],
                "throttle_pct": throttle,
            }
        lim = math.degrees(self.config.servo.limit_rad)
        return {"elevator_deg": lim * a[0], "rudder_deg": lim * a[1], "throttle_pct": throttle}

    def _command_names(self) -> tuple[str, str, str]:
        if self.action_mode == "attitude":
            return ("pitch_deg", "heading_deg", "throttle_pct")
        return ("elevator_deg", "rudder_deg", "throttle_pct")

    def trim_action(self) -> np.ndarray:
        """The action that holds the current episode's trim (attitude mode: trim pitch, zero
        heading, trim throttle at the present battery voltage)."""
        return self.trim_action_of(self.sim, 0)

    def trim_action_of(self, sim: TunnelSimulator, b: int) -> np.ndarray:
        """The trim action of vehicle ``b`` of a simulator of this env's configuration (the
        arithmetic of :meth:`command_to_action`, without its argument checks: it runs at every
        reset)."""
        return self.trim_actions_of(sim, np.array([b], dtype=np.int64))[0]

    def trim_actions_of(self, sim: TunnelSimulator, rows: np.ndarray) -> np.ndarray:
        """:meth:`trim_action_of` for vehicles ``rows`` (int64) at once, (len(rows), 3) float32."""
        trims = [sim.trims[b] for b in rows.tolist()]
        c = sim.config
        volt = sim.state[rows, S_VOLT] if c.battery else np.full(len(rows), c.fixed_voltage_v)
        out = np.empty((len(rows), 3), dtype=np.float32)
        trim_actions(
            np.array([trim.pitch_rad for trim in trims]),
            np.array([trim.flap_hz for trim in trims]),
            volt,
            sim.plant[rows, P["drive_gain_hz_per_pct_v"]],
            c.drive.offset_hz,
            self.action_mode == "attitude",
            out,
        )
        return out

    def move_set_point(self, position_m: np.ndarray) -> np.ndarray:
        """Move the set-point (tunnel frame, m) in the middle of an episode, as in the paper's
        step-response test; returns the observation relative to the new set-point."""
        sp = np.asarray(position_m, dtype=np.float64)
        if sp.shape != (3,) or not np.all(np.isfinite(sp)):
            raise ValueError(f"position_m must be three finite numbers, got {position_m!r}")
        self.set_point_m = sp
        self.task.observe(self.sim.state, self.sim.link, _ROW0)
        return self.task.obs[0].copy()

    # -- Gymnasium API ---------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        if "set_point_m" in options:
            sp = np.asarray(options["set_point_m"], dtype=np.float64)
            if sp.shape != (3,) or not np.all(np.isfinite(sp)):
                raise ValueError("options['set_point_m'] must be three finite numbers")
            self.set_point_m = sp
        self.sim.reset_vehicle(
            0,
            self.np_random,
            position_offset_m=self.initial_offset_m,
            exact_trim=bool(options.get("exact_trim", False)),
        )
        self.task.begin_episodes(_ROW0, self.trim_actions_of(self.sim, _ROW0))
        self.task.observe(self.sim.state, self.sim.link, _ROW0)
        obs = self.task.obs[0].copy()
        info = self._info()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if type(action) is np.ndarray and action.shape == (3,):
            a = action
        else:
            a = np.asarray(action, dtype=np.float64).reshape(-1)
            if a.shape != (3,):
                raise ValueError(f"action must have 3 elements, got shape {np.shape(action)}")
        a0, a1, a2 = (float(v) for v in a.tolist())
        if not (math.isfinite(a0) and math.isfinite(a1) and math.isfinite(a2)):
            raise ValueError(f"action must be finite, got {a}")
        a0, a1, a2 = min(max(a0, -1.0), 1.0), min(max(a1, -1.0), 1.0), min(max(a2, -1.0), 1.0)
        task = self.task
        act = task.actions[0]
        act[0], act[1], act[2] = a0, a1, a2
        throttle = THROTTLE_CENTER_PCT + THROTTLE_HALF_RANGE_PCT * a2
        if self.action_mode == "attitude":
            self.sim.set_commands(
                0,
                math.radians(PITCH_CENTER_DEG + PITCH_HALF_RANGE_DEG * a0),
                math.radians(HEADING_HALF_RANGE_DEG * a1),
                throttle,
            )
        else:
            self.sim.set_commands(0, 0.0, 0.0, throttle, elevator=a0, rudder=a1, actuator_mode=True)
        self.sim.step()
        task.throttle_pct[0] = throttle
        task.step(self.sim.summary(), self.sim.state, self.sim.link)
        info = self._info()
        if self.render_mode == "human":
            self.render()
        return task.obs[0].copy(), task.reward[0].item(), task.terminated[0].item(), task.truncated[0].item(), info

    # -- info --------------------------------------------------------------------------------------
    def _info(self) -> dict[str, Any]:
        task = self.task
        q = self.sim.summary()[0]
        s = self.sim.state[0].tolist()
        t = task.terms[0].tolist()
        f = task.flags[0].tolist()
        return {
            "position_error_m": q[Q_X : Q_X + 3] - task.set_point[0],
            "velocity_mps": q[Q_VX : Q_VX + 3].copy(),
            "attitude_deg": q[Q_ROLL : Q_ROLL + 3] * (180.0 / math.pi),
            "throttle_pct": task.throttle_pct[0].item(),
            "flap_frequency_hz": s[S_FLAP_HZ],
            "battery_voltage_v": s[S_VOLT] if self.config.battery else self.config.fixed_voltage_v,
            "sim_time_s": s[S_TIME],
            "piv_ready": task.piv[0].item(),
            "reward_terms": {
                "piv": t[T_PIV],
                "alive": t[T_ALIVE],
                "position": t[T_POSITION],
                "throttle": t[T_THROTTLE],
            },
            "out_of_bounds": f[F_OUT_OF_BOUNDS],
            "crashed": f[F_CRASHED],
            "battery_empty": f[F_BATTERY_EMPTY],
            "numerical_error": f[F_NUMERICAL],
        }

    # -- rendering -------------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        import mujoco

        mujoco.mj_forward(self.sim.model, self.sim.data)
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                self._renderer = mujoco.Renderer(self.sim.model, self.render_height, self.render_width)
            self._renderer.update_scene(self.sim.data, camera="side")
            return self._renderer.render()
        if self._viewer is None:
            import os
            import sys

            if sys.platform.startswith("linux") and not (
                os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
            ):
                raise RuntimeError("render_mode='human' needs a display; use render_mode='rgb_array' headless")
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self.sim.model, self.sim.data)
        self._viewer.sync()
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None
        state["_viewer"] = None
        return state
