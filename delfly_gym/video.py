"""Videos of seeded flights: the same flight for every controller, with the time, the true
position error and the PIV-ready state drawn on each frame.

    from delfly_gym.video import record_flight, side_by_side
    frames = record_flight(CascadeController, wind_speed_mps=1.2, seed=1_000_000)
    write_video(frames, "paper_cascade_1.2.mp4")

MP4s go through imageio's ffmpeg plugin (``imageio-ffmpeg``, a dependency), GIFs through
Pillow. A controller is anything the evaluation flies: ``factory(env) -> controller`` with
``reset()`` and SB3's ``predict``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .metrics import PIV_THRESHOLD_M
from .plant.checks import is_real_number

READY_RGB = (60, 220, 90)
NOT_READY_RGB = (235, 235, 235)


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        return ImageFont.load_default()


def overlay(frame: np.ndarray, lines: Sequence[str], ready: bool) -> np.ndarray:
    """``frame`` with ``lines`` of text at its top left, the last one green when ``ready``."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    size = max(12, frame.shape[0] // 26)
    font = _font(size)
    for i, text in enumerate(lines):
        colour = READY_RGB if (ready and i == len(lines) - 1) else NOT_READY_RGB
        draw.text((8, 6 + i * (size + 4)), text, fill=colour, font=font, stroke_width=2, stroke_fill=(0, 0, 0))
    return np.asarray(image)


def record_flight(
    controller_factory: Callable[[Any], Any],
    wind_speed_mps: float,
    seed: int,
    start_s: float = 30.0,
    length_s: float = 10.0,
    camera: str = "track",
    width: int = 640,
    height: int = 480,
    label: str = "",
    env_kwargs: dict[str, Any] | None = None,
) -> np.ndarray:
    """Fly the seeded flight with the controller and return the frames (T, H, W, 3) of the
    ``length_s`` after ``start_s``, one per control step, each with the controller's name,
    the tunnel speed and seed, the flight time, the true position error and whether the rms
    over the last 2 s is below 25 mm in every axis (the env's ``piv_ready``)."""
    from .envs import DelFlyPositionHoldEnv

    if not (start_s >= 0.0 and length_s > 0.0):
        raise ValueError(f"start_s must be >= 0 and length_s > 0, got {start_s}, {length_s}")
    env = DelFlyPositionHoldEnv(
        wind_speed_mps=wind_speed_mps,
        episode_duration_s=start_s + length_s,
        render_mode="rgb_array",
        render_camera=camera,
        render_width=width,
        render_height=height,
        **(env_kwargs or {}),
    )
    controller = controller_factory(env)
    obs, _ = env.reset(seed=seed)
    controller.reset()
    starts = np.ones(1, dtype=bool)
    frames = []
    try:
        done = False
        while not done:
            action, _ = controller.predict(obs, episode_start=starts, deterministic=True)
            starts = np.zeros(1, dtype=bool)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            t = info["sim_time_s"]
            if t >= start_s - 1e-9 or done:
                e = 1000.0 * np.asarray(info["position_error_m"])
                state = "PIV-ready" if info["piv_ready"] else f"not PIV-ready (rms > {1000 * PIV_THRESHOLD_M:.0f} mm)"
                if terminated:
                    state = "ended: " + next(
                        k for k in ("crashed", "out_of_bounds", "battery_empty", "numerical_error") if info[k]
                    )
                lines = [
                    f"{label + '  ' if label else ''}V_W {wind_speed_mps:g} m/s  seed {seed}",
                    f"t {t:6.2f} s   error x {e[0]:+6.1f}  y {e[1]:+6.1f}  z {e[2]:+6.1f} mm",
                    state,
                ]
                frames.append(overlay(env.render(), lines, bool(info["piv_ready"])))
    finally:
        env.close()
    return np.stack(frames)


def side_by_side(*videos: np.ndarray) -> np.ndarray:
    """Videos of equal frame size next to each other (the shorter ones hold their last frame)."""
    n = max(len(v) for v in videos)
    padded = [np.concatenate([v, np.repeat(v[-1:], n - len(v), axis=0)]) if len(v) < n else v for v in videos]
    return np.concatenate(padded, axis=2)


def gif_durations_ms(n_frames: int, fps: float) -> list[int]:
    """Per-frame GIF delays (ms) that keep the video's clock: GIF counts delays in whole
    centiseconds, so 30 fps (33.3 ms) alternates 30 and 40 ms, each frame ending at its own
    time rounded to 10 ms (one fixed delay would play 10-20 % fast or slow)."""
    if not (is_real_number(fps) and 0.0 < fps <= 50.0):
        raise ValueError(f"fps must be a number in (0, 50] for a GIF (its delays are whole centiseconds), got {fps!r}")
    ends = [10 * math.floor((k + 1) * 100.0 / fps + 0.5) for k in range(n_frames)]
    return [b - a for a, b in zip([0, *ends[:-1]], ends, strict=True)]


def write_video(frames: np.ndarray, path: str | Path, fps: float = 30.0) -> Path:
    """Write ``frames`` as an H.264 MP4 (``.mp4``) or an animated GIF (``.gif``)."""
    import imageio.v3 as iio

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if p.suffix == ".gif":
        iio.imwrite(p, frames, duration=gif_durations_ms(len(frames), fps), loop=0, plugin="pillow")
    elif p.suffix == ".mp4":
        iio.imwrite(p, frames, fps=fps, codec="libx264", plugin="FFMPEG", macro_block_size=8)
    else:
        raise ValueError(f"path must end in .mp4 or .gif, got {str(p)!r}")
    return p
