"""What the autopilot measures: the IMU/AHRS on board and the motion-tracking samples that reach
it over the ground station's 30 Hz WiFi link.

AHRS: the attitude estimate is the true attitude plus slow errors, Ornstein-Uhlenbeck processes
in roll, pitch and heading. The heading error is the larger and slower one: gyro integration
drifts and the tracking system's heading corrects it only partly. Gyro rates are the true rates
plus a slowly wandering bias and white noise (flapping vibration through the foam mount). With
``AhrsParams.heading_reset_on_tracking`` (the 11 July 2016 firmware) the heading is instead
reset to the tracked heading at every packet's arrival and propagated by the gyros in between.
A flight can also start with a roll and pitch error that the firmware's complementary filter
then removes at the rate its in-flight weight allows (~44 s; the logs' climbs after control
start, :class:`AhrsParams`).

Link: OptiTrack captures the marker centroid at 120 Hz with marker noise and a fixed camera
latency, and the rigid body's heading (the yaw of the Paparazzi body frame, exact: OptiTrack's
rigid-body heading is sub-degree accurate, and the link model has no heading noise). The
ground station sends the newest capture at ~30 Hz (small send jitter); each packet suffers a
random delay (minimum plus log-normal), is lost with a fixed probability, and all packets are
lost during rare outages (a two-state process, exponential durations). The autopilot
keeps the newest capture it has received, so the sample it uses is delayed by the camera latency,
the capture quantisation, the network delay and the hold until the next packet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .checks import check_number_fields
from .streams import next_normal, next_uniform


@dataclass(frozen=True)
class AhrsParams:
    """IMU/AHRS error model (rad, rad/s, s), and the rocking of the autopilot board on its
    foam mount.

    The board (and its IMU) sits on a soft foam mount, in the orientation of the Paparazzi body
    frame (the fuselage frame pitched down by the pitch offset). The flapping excites it: the
    board rocks against the fuselage at the flap frequency, in phase with the flapping stroke,
    by ``mount_rocking_*_rad_per_n`` times the flapping thrust about the Paparazzi body's roll,
    pitch and yaw axes (signed). The AHRS estimate and the gyro rates, hence the attitude loop
    and the logged on-board attitude, carry the board's rocking; the tracking system sees only
    the fuselage's.

    The estimate's slow errors (Ornstein-Uhlenbeck, std and correlation time): roll 2.5 deg over
    30 s (the logs' wing-axis tilt wanders 2.5-4 deg below 0.1 Hz in the five flights: the
    accelerometers' gravity reference of a complementary filter on a board shaken by the
    flapping is biased by the vibration and its level), pitch 0.3 deg over 5 s, heading
    3 deg over 450 s (tracking heading corrects it only partly).

    ``heading_reset_on_tracking``: the firmware's ``AHRS_USE_GPS_HEADING_ONLY`` define
    (``ahrs_int_cmpl_quat``, Paparazzi; the airframe file's AHRS section). False (define 0 or
    absent, the 13 July 2016 flights): the slow complementary blend of the gyro heading with the
    tracking's (time constants ~5 s and ~28 s), which the heading error above (3 deg, 450 s)
    stands for. True (define 1, the 11 July 2016 flights): on every tracking packet received on
    board (~30 Hz) ``ahrs_icq_realign_heading(course)`` rotates the estimate about the vertical
    so that its heading equals the packet's tracked heading outright, and between packets the
    gyros alone propagate it. The model: at a packet's arrival ``t_a`` the heading error is set
    to ``psi_track(t_c) - psi_board(t_a)``, the tracked heading at the packet's capture time
    ``t_c`` (the 3-2-1 yaw of the fuselage's Paparazzi body frame, without the board's rocking,
    which the tracking does not see; no heading noise) less the board's heading then (the same
    yaw with the board's rocking), wrapped; then it grows by the board's yaw-axis gyro bias
    integrated (the Euler heading rate of a bias in a nearly level frame p; the gyro noise's
    integral, ~0.02 deg per packet interval, is left out) until the next packet. The estimate,
    the board's true heading plus that error, is then ``psi_track(t_c)`` plus the board's
    rotation since ``t_a``: the flap-frequency rocking enters as rock(now) - rock(t_a), and the
    yaw loop's P and I terms see the tracked heading sampled at 30 Hz with its latency. The
    reset is a rotation about the vertical, i.e. a change of the 3-2-1 yaw alone (the kernel adds
    the error to the estimate's yaw); the roll and pitch errors keep their OU processes. Timing:
    the kernel delivers packets at the end of each control period, so a reset takes effect from
    the next period with the value the firmware's estimate has then (the board's heading taken at
    the newest 120 Hz capture at or before the arrival). With it on, ``heading_error_std_rad``
    and ``heading_error_time_s`` are not used, and a reset vehicle starts with no heading error
    (its last packet just reset it). Evidence: the 11 July logs' on-board heading spread is
    8.8 / 5.0 deg (0.8 / 1.2 m/s) where replays with the blend give 4.0 / 3.4.

    **The rate low-pass** (0.5). ``rate_low_pass``: the firmware's ``AHRS_PROPAGATE_LOW_PASS_RATES``
    define ``n`` (``ahrs_int_cmpl_quat.c`` at ``DelFly_OJF_jul2016``): at each propagation
    (``propagate_hz``: one per gyro sample, every main cycle of the airframe's ``MAIN_FREQ``
    512 Hz; its ``AHRS_PROPAGATE_FREQUENCY`` 500 only sets the integration step) the body rates the AHRS
    exports are ``rate += (gyro - rate) / n``, while the attitude itself integrates the raw
    gyro; the attitude loop's D terms read the low-passed rates. The kernel applies the same
    decay per second at each physics step to the q and r rates of frame p (the ones the loop
    reads; the observation's rates stay the gyro's). At ``n`` = 10 and 512 Hz the flapping
    line (14.5 Hz) passes at 0.52 of its amplitude, 54 deg late; the heading loop's 0.5-1 Hz
    at 0.99, 6 deg late. ``n`` <= 1: off, the default (the 11 July 2016 airframe's: its
    ``AHRS.AHRS_PROPAGATE_LOW_PASS_RATES`` 0 is not the define the firmware reads; the 13 July
    airframe sets 10; which one the paper's PIV flights flew is not known, and the plant's
    calibrated defaults, trajectories and tables stay those of 0.4: with 10 the paper's table
    moves by at most 0.1 mm and 0.1 points, the tuned cascade's 0.8 m/s PIV-ready share falls
    from 89 to 79 %); the replays take it from each log
    (``baselines.firmware.rate_low_pass_of_defines``).
    Evidence: with the 13 July yaw D gain (300) the unfiltered D term put the board's yaw
    rocking into the rudder at 55 % of full deflection (std of the 10 Hz command) against the
    logs' 30-37 %; with the low-pass 33 %; the 11 July replays (off) 27 / 21 % against 31 / 18 %.

    **The start-up error and the complementary filter** (0.4). The firmware's
    ``ahrs_int_cmpl_quat`` corrects the gyro-propagated roll and pitch towards the
    accelerometers' gravity direction with a proportional gain ``2 zeta omega w`` and its gyro
    bias with an integral gain ``(omega w)^2`` (``AHRS_ACCEL_OMEGA`` 0.063 rad/s and
    ``AHRS_ACCEL_ZETA`` 0.9, the defaults: the DelFly's airframe sets neither), ``w`` the gravity
    heuristic's weight, ``1 - 3 | |a| / g - 1 |`` of the low-passed accelerometer norm bounded to
    [0.15, 1] (``AHRS_GRAVITY_HEURISTIC_FACTOR`` 30): in flapping flight the vibration holds it
    near its floor (February 2016 SD-card logs: 1.6-1.9 g rms of vibration, a mean weight of
    0.33-0.41 emulated, README "Against real flights"): at ``w`` = 0.2 (``filter_*``) an error
    starts to shrink at the rate of a 44 s time constant (``1 / (2 zeta omega w)``), 29 % of it
    is left after 44 s, it crosses zero at 82 s and overshoots to -15 % at 164 s before the bias
    estimate brings it slowly back. An
    estimate that starts a flight off by ``startup_*_error_rad`` (roll and pitch of the
    Paparazzi body frame, plus a normal spread of ``startup_error_std_rad`` per axis drawn at
    reset) decays with the linearised filter, ``e' = -2 zeta omega w e + beta``, ``beta' =
    -(omega w)^2 e`` (``beta``: the error its gyro-bias estimate takes on, zero at the start),
    advanced exactly once per control period (:func:`complementary_filter_transition`;
    ``startup_filtered_s``: how long the filter has already been at work at reset, in flapping
    flight before control start, e.g. an earlier launch in the same log; the filter's
    bias-estimate error is not added to
    the gyro rates the loop and the observation see: below 0.1 deg/s here, up to the shift's 1
    deg/s with the gyro-bias shift below). It adds to the slow
    errors above; ``PlantConfig.sensor_noise`` scales its spread like them, not the error itself
    (an initial condition, not a noise). The defaults start settled (no start-up error, no
    random draw: the paper's holds, recorded long after take-off); the July 2016 replays start
    at control start with the error of those flights (``baselines.replay``). Evidence (five
    logged flights): from control start the on-board roll (the wing axis's tilt, which no
    actuator controls: the firmware's roll integrator winds to its clamp) climbs 13-17 deg to a
    plateau and the pitch estimate, with the speed control's pitch command following it, 8-15
    deg, while the vehicle holds its position and heading (a true tilt of that size would push
    it sideways at ~2 m/s^2). This filter's response fits the roll climbs of the four first
    launches with one weight, ``w`` = 0.19-0.25, and start-up errors of 13.3-17.7 deg
    (``python -m baselines.ahrs_startup``) below the level the climbs settle at and keep for as
    long as the flights last (a gyro-bias step would decay again through the bias integrator).
    The pitch estimate climbs towards the paper's tracked trim (to 50.8 deg against 50.5 at 1.2 m/s), so
    it starts below the true attitude (at 0.8 m/s an estimate converging above it would need a
    pitch command beyond the speed control's 75 deg clamp, where the logged one stays below 66).
    What put the estimate off before control start is not in the ground logs (10 Hz attitude,
    no tracked attitude).

    **The gyro-bias shift of the throttle-up** (0.7). ``startup_roll_bias_rad_s`` /
    ``startup_pitch_bias_rad_s``: a shift ``c`` of the gyros' bias (frame p) that the flapping
    brings at control start and that decays in ``startup_bias_time_s``; the bias estimate has
    not learnt it, so the error its estimate takes on starts at the shift. With it the linearised
    filter above becomes ``e' = -2 zeta omega w e + beta``, ``beta' = -(omega w)^2 e - c / tau``,
    ``c' = -c / tau``, advanced exactly once per control period (:func:`startup_transition`;
    with ``startup_filtered_s`` the error and its bias-estimate error are advanced as before and
    the shift starts fresh: it is the run's own throttle-up's). The estimate starts right and
    goes wrong after release: -1 deg/s decaying in 22 s takes the pitch 10.6 deg off at 30 s (10.7
    at its peak near 28 s) and back within 1 deg at 120 s. The shift starts at control start,
    0.3-1.5 s after the fits' start of flapping in the first launches (at most 1.5 deg of the
    error's course). Like the bias-estimate error of the error at release, the shift's (up to
    1 deg/s) is not added to the gyro rates the loop's D terms and the observation see: through
    the pitch D gain it is worth 0.1 % of full deflection. Evidence: in the 11 July hold flights (no steps, the speed
    control holding the vehicle where its pitch trims it) the on-board pitch reads at release
    what it read in the hand, falls by 11-17 deg within 12-20 s, holds 30-45 s and climbs back
    over 60-90 s; this model fits its 1 s means with rms 1.3-1.6 deg (an error at release alone:
    2.9-4.0), the error at release 0.1 and 1.6 deg, the shift -0.77 and -1.26 deg/s, its time 24
    and 21 s (``python -m baselines.ahrs_startup --axis pitch``). Defaults: no shift.
    """

    roll_error_std_rad: float = math.radians(2.5)
    roll_error_time_s: float = 30.0
    pitch_error_std_rad: float = math.radians(0.3)
    pitch_error_time_s: float = 5.0
    heading_error_std_rad: float = math.radians(3.0)
    heading_error_time_s: float = 450.0
    gyro_bias_std_rad_s: float = math.radians(0.3)
    gyro_bias_time_s: float = 100.0
    gyro_noise_std_rad_s: float = math.radians(2.0)
    mount_rocking_roll_rad_per_n: float = -0.17
    mount_rocking_pitch_rad_per_n: float = 0.0
    mount_rocking_yaw_rad_per_n: float = 0.20
    heading_reset_on_tracking: bool = False
    startup_roll_error_rad: float = 0.0
    startup_pitch_error_rad: float = 0.0
    startup_error_std_rad: float = 0.0
    startup_filtered_s: float = 0.0
    startup_roll_bias_rad_s: float = 0.0
    startup_pitch_bias_rad_s: float = 0.0
    startup_bias_time_s: float = 22.0
    filter_omega_rad_s: float = 0.063
    filter_zeta: float = 0.9
    filter_weight: float = 0.2
    rate_low_pass: float = 1.0
    propagate_hz: float = 512.0

    def __post_init__(self) -> None:
        check_number_fields(self)
        for k, v in self.__dict__.items():
            if k == "heading_reset_on_tracking":
                if not isinstance(v, (bool, np.bool_)):
                    raise ValueError(f"AhrsParams.{k} must be True or False, got {v!r}")
                object.__setattr__(self, k, bool(v))
            elif k.startswith("mount_rocking_"):
                if not (math.isfinite(v) and abs(v) <= 2.0):
                    raise ValueError(f"AhrsParams.{k} must be finite and within +-2 rad/N, got {v!r}")
            elif k in ("startup_roll_error_rad", "startup_pitch_error_rad"):
                if not (math.isfinite(v) and abs(v) <= 0.5):
                    raise ValueError(f"AhrsParams.{k} must be finite and within +-0.5 rad, got {v!r}")
            elif k in ("startup_roll_bias_rad_s", "startup_pitch_bias_rad_s"):
                if not (math.isfinite(v) and abs(v) <= 0.2):
                    raise ValueError(f"AhrsParams.{k} must be finite and within +-0.2 rad/s, got {v!r}")
            elif not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"AhrsParams.{k} must be finite and >= 0, got {v!r}")
        for k in (
            "roll_error_time_s",
            "pitch_error_time_s",
            "heading_error_time_s",
            "gyro_bias_time_s",
            "filter_omega_rad_s",
            "filter_zeta",
        ):
            if getattr(self, k) <= 0.0:
                raise ValueError(f"AhrsParams.{k} must be > 0")
        if not 0.15 <= self.filter_weight <= 1.0:  # the firmware bounds the gravity heuristic's weight
            raise ValueError(f"AhrsParams.filter_weight must be in [0.15, 1], got {self.filter_weight!r}")
        # the firmware's settings allow 0.02-0.2 rad/s and 0.7-1.5: these bounds leave room
        if self.filter_omega_rad_s > 2.0:
            raise ValueError(f"AhrsParams.filter_omega_rad_s must be in (0, 2] rad/s, got {self.filter_omega_rad_s!r}")
        if self.filter_zeta > 5.0:
            raise ValueError(f"AhrsParams.filter_zeta must be in (0, 5], got {self.filter_zeta!r}")
        if not 0.01 <= self.startup_bias_time_s <= 3600.0:
            raise ValueError(
                f"AhrsParams.startup_bias_time_s must be in [0.01, 3600] s, got {self.startup_bias_time_s!r}"
            )
        if self.startup_filtered_s > 3600.0:
            raise ValueError(f"AhrsParams.startup_filtered_s must be in [0, 3600] s, got {self.startup_filtered_s!r}")
        if self.rate_low_pass > 1000.0:
            raise ValueError(f"AhrsParams.rate_low_pass must be in [0, 1000], got {self.rate_low_pass!r}")
        if not 50.0 <= self.propagate_hz <= 10000.0:
            raise ValueError(f"AhrsParams.propagate_hz must be in [50, 10000] Hz, got {self.propagate_hz!r}")
        if self.startup_error_std_rad > 0.2:
            raise ValueError(f"AhrsParams.startup_error_std_rad must be <= 0.2 rad, got {self.startup_error_std_rad!r}")


@dataclass(frozen=True)
class LinkParams:
    """Tracking capture and WiFi uplink (s, m, Hz)."""

    capture_rate_hz: float = 120.0
    camera_latency_s: float = 0.0056
    marker_noise_std_m: float = 0.0003
    uplink_rate_hz: float = 30.0
    send_jitter_std_s: float = 0.001
    delay_min_s: float = 0.004
    delay_median_extra_s: float = 0.006
    delay_log_sigma: float = 0.5
    loss_probability: float = 0.008
    outage_rate_hz: float = 1.0 / 120.0
    outage_mean_duration_s: float = 1.0
    velocity_filter_cutoff_hz: float = 10.0

    def __post_init__(self) -> None:
        check_number_fields(self)
        for k, v in self.__dict__.items():
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"LinkParams.{k} must be finite and >= 0, got {v!r}")
        if not 0.0 <= self.loss_probability < 1.0:
            raise ValueError(f"loss_probability must be in [0, 1), got {self.loss_probability}")
        for k in ("capture_rate_hz", "uplink_rate_hz", "velocity_filter_cutoff_hz"):
            if getattr(self, k) <= 0.0:
                raise ValueError(f"LinkParams.{k} must be > 0")

    @property
    def mean_delay_s(self) -> float:
        """Mean network delay of a packet (s)."""
        return self.delay_min_s + self.delay_median_extra_s * math.exp(0.5 * self.delay_log_sigma**2)

    def to_array(self) -> np.ndarray:
        return np.array(
            [
                self.capture_rate_hz,
                self.camera_latency_s,
                self.marker_noise_std_m,
                self.uplink_rate_hz,
                self.send_jitter_std_s,
                self.delay_min_s,
                self.delay_median_extra_s,
                self.delay_log_sigma,
                self.loss_probability,
                self.outage_rate_hz,
                self.outage_mean_duration_s,
                self.velocity_filter_cutoff_hz,
            ]
        )


(
    L_CAPTURE_RATE,
    L_CAMERA_LATENCY,
    L_MARKER_NOISE,
    L_UPLINK_RATE,
    L_SEND_JITTER,
    L_DELAY_MIN,
    L_DELAY_MEDIAN,
    L_DELAY_LOGSIG,
    L_LOSS,
    L_OUTAGE_RATE,
    L_OUTAGE_MEAN,
    L_VEL_CUTOFF,
) = range(12)
N_LINK_PARAMS = 12

# Link state: next send time, outage end, the newest received sample (capture time, position,
# tracked heading (0 unless the AHRS heading reset is on, see N_CAPTURE_FIELDS), arrival time on
# board) and the one before, the velocity estimate, packet counters, the capture ring's write
# index and count.
(
    K_NEXT_SEND,
    K_OUTAGE_UNTIL,
    K_T,
    K_X,
    K_Y,
    K_Z,
    K_HEADING,
    K_ARRIVAL,
    K_PREV_T,
    K_PREV_X,
    K_PREV_Y,
    K_PREV_Z,
    K_VX,
    K_VY,
    K_VZ,
    K_SENT,
    K_RECEIVED,
    K_RING_HEAD,
    K_RING_COUNT,
    K_NEXT_CAPTURE,
) = range(20)
N_LINK_STATE = 20
RING_SIZE = 64  # captures kept (0.53 s at 120 Hz)
PENDING_SIZE = 8  # packets in flight
NOISE_PER_SEND = 8  # normals per packet: 3 marker, delay, jitter, and 3 uniforms (loss, outage, duration)

# A capture in the ring (RING_SIZE, N_CAPTURE_FIELDS): time, true tunnel-frame position, the
# fuselage's heading (the yaw of its Paparazzi body frame: what the tracking sees) and the
# autopilot board's (the same with its rocking on the mount: what the gyros follow). The two
# headings are for the AHRS heading reset (AhrsParams.heading_reset_on_tracking) and the kernel
# writes them only for a vehicle that has it (else 0: two atan2 a capture saved)
(CAP_T, CAP_X, CAP_Y, CAP_Z, CAP_HEADING, CAP_BOARD_HEADING) = range(6)
N_CAPTURE_FIELDS = 6
# A packet in flight (PENDING_SIZE, N_PACKET_FIELDS): arrival time (inf: an empty slot), capture
# time, measured position, tracked heading
(PK_ARRIVAL, PK_T, PK_X, PK_Y, PK_Z, PK_HEADING) = range(6)
N_PACKET_FIELDS = 6


@njit(cache=True, error_model="numpy")
def record_capture(
    ring: np.ndarray,
    link: np.ndarray,
    t: float,
    x: float,
    y: float,
    z: float,
    heading: float = 0.0,
    board_heading: float = 0.0,
) -> None:
    """Store one true capture (time, tunnel-frame position, fuselage and board headings) in the
    ring buffer."""
    record_capture_row(
        ring.reshape(1, RING_SIZE, N_CAPTURE_FIELDS), link.reshape(1, -1), 0, t, x, y, z, heading, board_heading
    )


@njit(cache=True, error_model="numpy", inline="always")
def record_capture_row(
    ring: np.ndarray,
    link: np.ndarray,
    b: int,
    t: float,
    x: float,
    y: float,
    z: float,
    heading: float,
    board_heading: float,
) -> None:
    """:func:`record_capture` on row ``b`` of the batch's ring buffers and link states."""
    h = int(link[b, K_RING_HEAD])
    ring[b, h, CAP_T] = t
    ring[b, h, CAP_X] = x
    ring[b, h, CAP_Y] = y
    ring[b, h, CAP_Z] = z
    ring[b, h, CAP_HEADING] = heading
    ring[b, h, CAP_BOARD_HEADING] = board_heading
    link[b, K_RING_HEAD] = (h + 1) % RING_SIZE
    if link[b, K_RING_COUNT] < RING_SIZE:
        link[b, K_RING_COUNT] += 1


@njit(cache=True, error_model="numpy")
def _newest_capture_before(ring: np.ndarray, link: np.ndarray, t: float) -> int:
    n = int(link[K_RING_COUNT])
    h = int(link[K_RING_HEAD])
    for k in range(1, n + 1):
        i = (h - k) % RING_SIZE
        if ring[i, CAP_T] <= t + 1e-12:
            return i
    return -1


@njit(cache=True, error_model="numpy")
def heading_reset_error(ring: np.ndarray, link: np.ndarray) -> tuple[float, float]:
    """The AHRS heading error right after the newest received packet reset the heading (see
    ``AhrsParams.heading_reset_on_tracking``): its tracked heading less the board's heading at
    its arrival (the newest capture at or before it), wrapped to [-pi, pi); and the time of
    that capture (from which the gyro bias drifts the estimate). ``(nan, nan)`` where the ring
    holds no capture that old."""
    i = _newest_capture_before(ring, link, link[K_ARRIVAL])
    if i < 0:
        return math.nan, math.nan
    e = link[K_HEADING] - ring[i, CAP_BOARD_HEADING]
    e = (e + math.pi) % (2.0 * math.pi) - math.pi
    return e, ring[i, CAP_T]


@njit(cache=True, error_model="numpy")
def _deliver(
    link: np.ndarray, t_a: float, t_c: float, x: float, y: float, z: float, heading: float, p: np.ndarray
) -> None:
    if t_c <= link[K_T]:
        return  # out of order: the autopilot keeps the newest sample
    if link[K_RECEIVED] > 0:
        dt_c = t_c - link[K_T]
        if dt_c > 1e-6:
            vx = (x - link[K_X]) / dt_c
            vy = (y - link[K_Y]) / dt_c
            vz = (z - link[K_Z]) / dt_c
            if link[K_RECEIVED] > 1:
                a = 1.0 - math.exp(-2.0 * math.pi * p[L_VEL_CUTOFF] * dt_c)
                link[K_VX] += a * (vx - link[K_VX])
                link[K_VY] += a * (vy - link[K_VY])
                link[K_VZ] += a * (vz - link[K_VZ])
            else:
                link[K_VX], link[K_VY], link[K_VZ] = vx, vy, vz
    link[K_PREV_T], link[K_PREV_X], link[K_PREV_Y], link[K_PREV_Z] = link[K_T], link[K_X], link[K_Y], link[K_Z]
    link[K_T], link[K_X], link[K_Y], link[K_Z] = t_c, x, y, z
    link[K_HEADING], link[K_ARRIVAL] = heading, t_a
    link[K_RECEIVED] += 1


@njit(cache=True, error_model="numpy")
def link_update(
    link: np.ndarray,
    ring: np.ndarray,
    pending: np.ndarray,
    t_now: float,
    p: np.ndarray,
    stream: np.ndarray,
    b: int,
    noise_scale: float,
    max_sends: int,
) -> None:
    """Send every packet due by ``t_now`` (at most ``max_sends``; later ones wait for the next
    call) and deliver every packet that has arrived.

    Each send draws :data:`NOISE_PER_SEND` random numbers from row ``b`` of ``stream`` (see
    :mod:`~delfly_gym.plant.streams`): five standard normals (marker noise x3, delay, jitter),
    then three uniforms in [0, 1) (loss, outage, outage duration). ``ring`` is the
    (RING_SIZE, N_CAPTURE_FIELDS) capture ring (the CAP_* columns), ``pending`` the
    (PENDING_SIZE, N_PACKET_FIELDS) packets in flight (the PK_* columns), empty slots with
    arrival = inf.
    """
    period = 1.0 / p[L_UPLINK_RATE]
    k = 0
    while link[K_NEXT_SEND] <= t_now and k < max_sends:
        t_send = link[K_NEXT_SEND]
        n_x, n_y, n_z = next_normal(stream, b), next_normal(stream, b), next_normal(stream, b)
        n_delay, n_jitter = next_normal(stream, b), next_normal(stream, b)
        u_loss, u_outage, u_duration = next_uniform(stream, b), next_uniform(stream, b), next_uniform(stream, b)
        k += 1
        jitter = p[L_SEND_JITTER] * n_jitter
        jitter = min(max(jitter, -0.3 * period), 0.3 * period)
        link[K_NEXT_SEND] = t_send + period + jitter
        link[K_SENT] += 1
        if t_send < link[K_OUTAGE_UNTIL]:
            continue
        if u_outage < p[L_OUTAGE_RATE] * period:
            link[K_OUTAGE_UNTIL] = t_send - p[L_OUTAGE_MEAN] * math.log(1.0 - u_duration)
            continue
        if u_loss < p[L_LOSS]:
            continue
        i = _newest_capture_before(ring, link, t_send - p[L_CAMERA_LATENCY])
        if i < 0:
            continue
        delay = p[L_DELAY_MIN] + p[L_DELAY_MEDIAN] * math.exp(p[L_DELAY_LOGSIG] * n_delay)
        sigma = p[L_MARKER_NOISE] * noise_scale
        # a free slot (or the oldest packet, which would be superseded anyway)
        slot = 0
        for j in range(PENDING_SIZE):
            if pending[j, PK_ARRIVAL] == np.inf:
                slot = j
                break
            if pending[j, PK_T] < pending[slot, PK_T]:
                slot = j
        pending[slot, PK_ARRIVAL] = t_send + delay
        pending[slot, PK_T] = ring[i, CAP_T]
        pending[slot, PK_X] = ring[i, CAP_X] + sigma * n_x
        pending[slot, PK_Y] = ring[i, CAP_Y] + sigma * n_y
        pending[slot, PK_Z] = ring[i, CAP_Z] + sigma * n_z
        pending[slot, PK_HEADING] = ring[i, CAP_HEADING]
    # deliver in order of arrival
    while True:
        best = -1
        for j in range(PENDING_SIZE):
            if pending[j, PK_ARRIVAL] <= t_now and (best < 0 or pending[j, PK_ARRIVAL] < pending[best, PK_ARRIVAL]):
                best = j
        if best < 0:
            break
        _deliver(
            link,
            pending[best, PK_ARRIVAL],
            pending[best, PK_T],
            pending[best, PK_X],
            pending[best, PK_Y],
            pending[best, PK_Z],
            pending[best, PK_HEADING],
            p,
        )
        pending[best, PK_ARRIVAL] = np.inf


@njit(cache=True, error_model="numpy")
def ou_step(x: float, std: float, time_s: float, dt: float, n: float) -> float:
    """Exact step of a stationary Ornstein-Uhlenbeck process with std ``std`` and time ``time_s``."""
    a, g = ou_coefficients(std, time_s, dt)
    return ou_advance(x, a, g, n)


@njit(cache=True, error_model="numpy")
def ou_coefficients(std: float, time_s: float, dt: float) -> tuple[float, float]:
    """The decay ``a`` and noise gain ``g`` of :func:`ou_step` over ``dt``."""
    a = math.exp(-dt / time_s)
    return a, std * math.sqrt(1.0 - a * a)


@njit(cache=True, error_model="numpy")
def complementary_filter_transition(
    omega_rad_s: float, zeta: float, weight: float, dt: float
) -> tuple[float, float, float, float]:
    """The exact transition over ``dt`` of the complementary filter's linearised error
    dynamics (:class:`AhrsParams`), ``x = (e, beta)``: ``e' = -2 zeta w_n e + beta``, ``beta' =
    -w_n^2 e`` with ``w_n = omega_rad_s x weight``. Returns ``(f11, f12, f21, f22)`` of
    ``x(t + dt) = F x(t)``, ``F = exp(A dt)``, from the eigenvalues ``-zeta w_n +- w_n
    sqrt(zeta^2 - 1)``: ``F = exp(-zeta w_n dt) (c I + s (A + zeta w_n I))`` with ``(c, s)`` =
    ``(cos w_d dt, sin(w_d dt) / w_d)`` below critical damping, ``(1, dt)`` at it and ``(cosh,
    sinh / nu)`` above."""
    wn = omega_rad_s * weight
    sigma = zeta * wn
    if zeta < 1.0:
        wd = wn * math.sqrt(1.0 - zeta * zeta)
        d = math.exp(-sigma * dt)
        dc, ds = d * math.cos(wd * dt), d * math.sin(wd * dt) / wd
    elif zeta == 1.0:
        d = math.exp(-sigma * dt)
        dc, ds = d, d * dt
    else:  # exp(-sigma dt) (cosh, sinh / nu) from the two decaying exponentials (nu < sigma): no overflow
        nu = wn * math.sqrt(zeta * zeta - 1.0)
        slow, fast = math.exp((nu - sigma) * dt), math.exp(-(nu + sigma) * dt)
        dc, ds = 0.5 * (slow + fast), 0.5 * (slow - fast) / nu
    # A + sigma I = [[-sigma, 1], [-w_n^2, sigma]]
    return dc - ds * sigma, ds, -ds * wn * wn, dc + ds * sigma


@njit(cache=True, error_model="numpy")
def startup_transition(
    omega_rad_s: float, zeta: float, weight: float, bias_time_s: float, dt: float
) -> tuple[float, float, float, float, float, float, float]:
    """The exact transition over ``dt`` of the start-up error, its bias-estimate error and the
    gyro-bias shift the flapping brings (:class:`AhrsParams`), ``x = (e, beta, c)``: ``e' = -2
    zeta w_n e + beta``, ``beta' = -w_n^2 e - c / tau``, ``c' = -c / tau`` (``w_n = omega_rad_s
    x weight``, ``tau = bias_time_s``): ``exp(A dt)`` by scaling and squaring of its Taylor
    series. Returns ``(f11, f12, g1, f21, f22, g2, d)``: ``e, beta`` as
    :func:`complementary_filter_transition`'s (the same numbers to rounding), plus the shift's
    column ``(g1, g2)`` and its decay ``d = exp(-dt / tau)``."""
    wn = omega_rad_s * weight
    a = np.zeros((3, 3))
    a[0, 0], a[0, 1] = -2.0 * zeta * wn, 1.0
    a[1, 0], a[1, 2] = -wn * wn, -1.0 / bias_time_s
    a[2, 2] = -1.0 / bias_time_s
    a *= dt
    norm = 0.0
    for i in range(3):
        norm = max(norm, abs(a[i, 0]) + abs(a[i, 1]) + abs(a[i, 2]))
    k = 0
    while norm > 0.125 and k < 80:  # (AhrsParams bounds the entries: a few dozen halvings at most)
        a *= 0.5
        norm *= 0.5
        k += 1
    f = np.eye(3)
    term = np.eye(3)
    for n in range(1, 16):
        term = term @ a / n
        f = f + term
    for _ in range(k):
        f = f @ f
    return f[0, 0], f[0, 1], f[0, 2], f[1, 0], f[1, 1], f[1, 2], math.exp(-dt / bias_time_s)


@njit(cache=True, error_model="numpy", inline="always")
def ou_advance(x: float, a: float, g: float, n: float) -> float:
    """:func:`ou_step` with its coefficients (:func:`ou_coefficients`) at hand."""
    return a * x + g * n
