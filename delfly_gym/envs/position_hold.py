"""``DelFly-PositionHold-v0``: hold a DelFly II still in the wind tunnel, precisely enough for PIV."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..plant.attitude import AttitudeGains
from ..plant.dynamics import S_ELEV, S_FLAP_PHASE, S_RUDDER
from ..plant.mjcf import CAMERAS, pose_scene, render_model
from ..plant.simulator import TunnelSimulator
from ..rendering import check_rendering
from .core import PositionHoldCore
from .kernels import new_step_output
from .layout import DEFAULT_REWARD_WEIGHTS, OBS_HIGH, OBS_LOW, OBS_NAMES, ActionMap, info_of_row

__all__ = [
    "DEFAULT_REWARD_WEIGHTS",
    "OBS_NAMES",
    "DelFlyPositionHoldEnv",
    "check_actions",
    "check_options",
    "check_set_point",
    "info_row",
]
_OPTIONS = ("set_point_m", "exact_trim")

_ROW0 = np.zeros(1, dtype=np.int64)
_RENDER_MODES = ("human", "rgb_array")


def check_set_point(value: Any, name: str, rows: int | None = None) -> np.ndarray:
    """A set-point (tunnel frame, m) as float64 (3,), or (rows, 3) where ``rows`` is given;
    ``ValueError`` naming ``name`` otherwise."""
    try:
        sp = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        sp = np.zeros(0)
    shapes = ((3,),) if rows is None else ((3,), (rows, 3))
    if sp.shape not in shapes or not np.all(np.isfinite(sp)):
        extra = "" if rows is None else f" (or one row of three per env, ({rows}, 3))"
        raise ValueError(f"{name} must be three finite numbers{extra}, got {value!r}")
    return sp


def check_actions(actions: Any, shape: tuple[int, ...], name: str = "action") -> np.ndarray:
    """``actions`` as a C-contiguous float32 or float64 array of ``shape`` (other real dtypes
    converted); ``ValueError`` naming ``name`` for another shape, a non-number or a non-finite
    entry is left to the kernel (which names the row)."""
    if type(actions) is np.ndarray and actions.dtype in (np.float32, np.float64):
        a = actions
    else:
        try:
            a = np.asarray(actions)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be real numbers, got {actions!r}") from exc
        if a.dtype.kind not in "fiu":
            raise ValueError(f"{name} must be real numbers, got {actions!r} (dtype {a.dtype})")
        a = a.astype(np.float64)
    if a.shape != shape:
        if a.shape == (1, *shape) and len(shape) == 1:
            a = a.reshape(shape)  # a batch of one, (1, 3), for the single env
        else:
            raise ValueError(f"{name} must have shape {shape}, got {np.shape(actions)}")
    return a if a.flags.c_contiguous else np.ascontiguousarray(a)


def check_options(options: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
    """Reset options as a dict with only ``allowed`` keys (None: empty); ``exact_trim`` a bool."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"options must be a dict with keys among {list(allowed)} or None, got {options!r}")
    unknown = set(options) - set(allowed)
    if unknown:
        raise ValueError(f"options keys must be among {list(allowed)}, got {sorted(map(str, unknown))}")
    if "exact_trim" in options and not isinstance(options["exact_trim"], (bool, np.bool_)):
        raise ValueError(f"options['exact_trim'] must be True or False, got {options['exact_trim']!r}")
    return options


def info_row(info: dict[str, Any], i: int) -> dict[str, Any]:
    """The single-env info of row ``i`` of a vector info (Python scalars, array copies)."""
    out: dict[str, Any] = {}
    for k, v in info.items():
        if k.startswith("_"):
            continue
        if isinstance(v, dict):
            out[k] = info_row(v, i)
        elif v.ndim == 1:
            out[k] = v[i].item()
        else:
            out[k] = v[i].copy()
    return out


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
    ``step()`` after the end (or before the first ``reset()``) raises
    ``gymnasium.error.ResetNeeded``.
    Terminated when the vehicle leaves the safety box (``safety_box_m``, default +-1.0 m along
    x_w, +-1.2 m in y_w and z_w: the test section), its attitude leaves the envelope
    (|roll| > 90 deg or pitch outside -30..120 deg, judged on the rotation: a nose tipped back
    past vertical reads as a pitch above 90 deg), the battery reaches its critical voltage, or
    the simulation blows up (flag ``numerical_error``; the observation stays finite). Truncated
    after ``episode_duration_s`` (default 60 s).

    ## Arguments
    ``gymnasium.make("delfly_gym:DelFly-PositionHold-v0", wind_speed_mps=1.2, ...)``; every
    keyword of :class:`~delfly_gym.plant.config.PlantConfig` (disturbances, rates, component
    parameters) plus the task's (:class:`~delfly_gym.envs.core.TaskSettings`: ``action_mode``,
    ``episode_duration_s``, ``initial_offset_m``, ``safety_box_m``, ``reward_weights``) and
    ``render_mode``, ``render_width``, ``render_height``, ``render_camera``. Invalid values raise ``ValueError``
    naming the argument and its valid range. ``gymnasium.make_vec(..., num_envs=N)`` builds
    the native vector env, where the per-vehicle settings may be sequences of N values.

    The observation, info and action layouts are declared once in
    :mod:`delfly_gym.envs.layout` (``OBSERVATION.markdown()`` prints the table above).

    ## Rendering
    ``render_mode="rgb_array"`` returns ``render_height`` x ``render_width`` (480 x 640) RGB
    frames; ``"human"`` opens MuJoCo's viewer where a display exists. ``render_camera``:
    ``"track"`` (default: follows the vehicle from starboard), ``"side"`` (the paper's figures'
    fixed view of the set-point), ``"behind"`` (upstream through the PIV sheet), ``"wide"``
    (the test section). Without a display the env selects MuJoCo's EGL backend (else OSMesa)
    before MuJoCo loads OpenGL; ``MUJOCO_GL`` set by you is kept. The drawing uses a separate
    render model: the physics model the env steps has no visual geometry.

    ## Version history
    * v0: initial release. Before 1.0 the trajectory a seed gives may change between 0.x
      releases (random streams, sampling rates, re-identified physics: the plant was
      re-identified on the July 2016 flight logs in 0.1); the calibrated statistics are
      re-checked each time (README "Calibration", "Against real flights"). In 0.2 the single
      and the vector env became one core (trajectories unchanged bit for bit, checked by
      ``scripts/digest.py``) and the vector env took per-sub-env settings. In 0.3 the on-board
      attitude loop runs at the campaign firmware's 256 Hz (its reference model and integrator
      at half their nominal 512 Hz speed) and the PIV days' mean-speed drift is 1.7 % (from 2 %,
      re-calibrated on the paper's table). 0.4 adds the AHRS's start-up error and the firmware
      complementary filter that removes it (``AhrsParams.startup_*``, ``filter_*``); the
      default starts settled, so the default trajectories are those of 0.3 bit for bit. 0.5
      adds the jet's lateral meander (``lateral_gust_floor_time_s``: the lateral floor as a slow
      process of its own, which the tuning days' tunnel uses) and the AHRS's rate low-pass of
      the 13 July 2016 firmware (``AhrsParams.rate_low_pass``); both off by default, the default
      trajectories unchanged. 0.6 adds the pitch rocking's phase against the roll rocking
      (``AeroParams.rock_pitch_phase_rad``, default 0: the default trajectories unchanged);
      0.7 adds the AHRS's gyro-bias shift at the flapping's start (``AhrsParams.startup_*_bias_rad_s``,
      ``startup_bias_time_s``; default none: the default trajectories unchanged).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(_RENDER_MODES), "render_fps": 30}

    def __init__(
        self,
        wind_speed_mps: float = 1.2,
        render_mode: str | None = None,
        render_width: int = 640,
        render_height: int = 480,
        render_camera: str = "track",
        **kwargs: Any,
    ) -> None:
        if render_mode is not None and render_mode not in _RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {list(_RENDER_MODES)}, got {render_mode!r}")
        for name, value in (("render_width", render_width), ("render_height", render_height)):
            if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and 16 <= value <= 8192):
                raise ValueError(f"{name} must be an integer in [16, 8192], got {value!r}")
        self.core = PositionHoldCore(1, wind_speed_mps=wind_speed_mps, **kwargs)
        core = self.core
        self.config = core.config
        self.render_mode = render_mode
        if render_camera not in CAMERAS:
            raise ValueError(f"render_camera must be one of {list(CAMERAS)}, got {render_camera!r}")
        self.render_width = int(render_width)
        self.render_height = int(render_height)
        self.render_camera = render_camera
        self.metadata = {**self.metadata, "render_fps": self.config.control_rate_hz}
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.observation_space = spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)
        self._out = new_step_output(1)  # the step's results, reused (what step returns is copied)
        self._ended = True  # no episode to step until reset() (then: its end until the next reset)
        self._scene = None  # the render model and its data, built on the first frame
        self._renderer = None
        self._viewer = None

    # -- the configuration ----------------------------------------------------------------------
    @property
    def sim(self) -> TunnelSimulator:
        """The plant (one vehicle)."""
        return self.core.sim

    @property
    def action_map(self) -> ActionMap:
        """Actions to physical commands and back (:class:`~delfly_gym.envs.layout.ActionMap`)."""
        return self.core.action_map

    @property
    def action_mode(self) -> str:
        return self.core.settings.action_mode

    @property
    def episode_duration_s(self) -> float:
        return self.core.settings.episode_duration_s

    @property
    def initial_offset_m(self) -> float:
        return self.core.settings.initial_offset_m

    @property
    def safety_box_m(self) -> np.ndarray:
        return np.asarray(self.core.settings.safety_box_m)

    @property
    def reward_weights(self) -> dict[str, float]:
        return dict(self.core.settings.reward_weights)

    @property
    def set_point_m(self) -> np.ndarray:
        """The set-point (tunnel frame, m); assigning it takes effect from the next step."""
        return self.core.task.set_point[0]

    @set_point_m.setter
    def set_point_m(self, value: np.ndarray) -> None:
        self.core.task.set_point[0] = check_set_point(value, "set_point_m")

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

    def start_tracking_outage(self, duration_s: float) -> None:
        """Silence the tracking link for ``duration_s`` from now (the packets the ground station
        sends in that time are lost, as in the link's own rare outages): a robustness check of
        how a controller flies on its IMU alone. ``reset()`` ends it.

        Raises:
            ValueError: ``duration_s`` not a finite number >= 0.
        """
        self.sim.start_tracking_outage(duration_s, [0])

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
        return self.core.action_map.to_action(**command)

    def action_to_command(self, action: np.ndarray) -> dict[str, float]:
        """The physical command (deg, %) an action stands for; the inverse of
        :meth:`command_to_action`."""
        return self.core.action_map.to_command(action)

    def trim_action(self) -> np.ndarray:
        """The action that holds the current episode's trim (attitude mode: trim pitch, zero
        heading, trim throttle at the present battery voltage)."""
        return self.core.trim_actions(_ROW0)[0]

    def move_set_point(self, position_m: np.ndarray) -> np.ndarray:
        """Move the set-point (tunnel frame, m) in the middle of an episode, as in the paper's
        step-response test; returns the observation relative to the new set-point."""
        self.core.task.set_point[0] = check_set_point(position_m, "position_m")
        self.core.observe(_ROW0)
        return self.core.task.obs[0].copy()

    # -- Gymnasium API ---------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = check_options(options, _OPTIONS)
        sp = check_set_point(options["set_point_m"], "options['set_point_m']") if "set_point_m" in options else None
        self.core.reset_rows(_ROW0, [self.np_random], exact_trim=bool(options.get("exact_trim", False)), set_point_m=sp)
        self._ended = False
        obs = self.core.task.obs[0].copy()
        values, flags = self.core.info()
        info = info_of_row(values[0], flags[0])
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._ended:
            raise gym.error.ResetNeeded(
                "step() needs an episode: call reset() first (the last episode ended: terminated or truncated)"
                if self.core.task.n_steps[0] > 0
                else "step() needs an episode: call reset() first"
            )
        a = check_actions(action, (3,))
        try:
            out = self.core.step(a.reshape(1, 3), self._out)
        except ValueError as exc:
            raise ValueError(f"action must be finite, got {a}") from exc
        info = info_of_row(out.info[0], out.info_flags[0])
        terminated, truncated = out.terminated[0].item(), out.truncated[0].item()
        self._ended = terminated or truncated
        if self.render_mode == "human":
            self.render()
        return out.obs[0].copy(), out.reward[0].item(), terminated, truncated, info

    # -- rendering -------------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        import mujoco

        if self._scene is None:  # the whole scene with one vehicle, posed from the physics
            check_rendering()
            model = render_model(self.render_width, self.render_height)
            self._scene = (model, mujoco.MjData(model))
        model, data = self._scene
        state = self.sim.state[0]
        sp = self.set_point_m
        pose_scene(
            model,
            data,
            self.sim.vehicle_qpos(0),
            state[S_FLAP_PHASE],
            state[S_ELEV],
            state[S_RUDDER],
            np.array([sp[0], -sp[1], -sp[2]]),  # tunnel frame to MuJoCo's world
        )
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                self._renderer = mujoco.Renderer(model, self.render_height, self.render_width)
            self._renderer.update_scene(data, camera=self.render_camera)
            return self._renderer.render()
        if self._viewer is None:
            import os
            import sys

            if sys.platform.startswith("linux") and not (
                os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
            ):
                raise RuntimeError("render_mode='human' needs a display; use render_mode='rgb_array' headless")
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(model, data)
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
        state["_scene"] = None
        return state
