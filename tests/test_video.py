"""Videos of seeded flights (issue 15): frames with the overlay, MP4 and GIF files, the
evaluation command's --video."""

import imageio.v3 as iio
import numpy as np
import pytest

from baselines import CascadeController
from delfly_gym.video import gif_durations_ms, overlay, record_flight, side_by_side, write_video


def test_a_recorded_flight_has_one_frame_per_step_with_its_overlay(tmp_path):
    frames = record_flight(CascadeController, 1.2, 7, start_s=1.0, length_s=1.0, width=160, height=120, label="paper")
    assert frames.shape == (31, 120, 160, 3) and frames.dtype == np.uint8  # the step at 1 s and 30 more
    again = record_flight(CascadeController, 1.2, 7, start_s=1.0, length_s=1.0, width=160, height=120, label="paper")
    np.testing.assert_array_equal(frames, again)  # the same seeded flight, the same video
    plain = np.full((120, 160, 3), 90, dtype=np.uint8)
    assert not np.array_equal(overlay(plain, ["t 1.00 s"], False), plain)
    green = overlay(plain, ["a", "PIV-ready"], True)
    assert (green[:, :, 1].astype(int) - green[:, :, 0]).max() > 100  # the ready line is green
    mp4 = write_video(frames, tmp_path / "v.mp4")
    gif = write_video(frames[::2], tmp_path / "v.gif", fps=15)
    assert len(iio.imread(mp4, plugin="FFMPEG")) == len(frames)
    assert iio.imread(gif, index=None).shape[0] == 16
    # the GIF keeps the clock: its delays (whole centiseconds) add up to the frames' time
    from PIL import Image

    with Image.open(gif) as im:
        delays = []
        for k in range(im.n_frames):
            im.seek(k)
            delays.append(im.info["duration"])
    assert set(delays) <= {60, 70} and sum(delays) == 10 * round(16 * 100 / 15)
    assert gif_durations_ms(3, 30.0) == [30, 40, 30] and sum(gif_durations_ms(300, 30.0)) == 10_000
    assert min(gif_durations_ms(100, 50.0)) == 20  # no zero delays (half-up rounding)
    for bad in (0.0, -5.0, 120.0, float("nan"), True):
        with pytest.raises(ValueError, match="fps"):
            gif_durations_ms(3, bad)
    both = side_by_side(frames, frames[:10])
    assert both.shape == (31, 120, 320, 3) and np.array_equal(both[-1, :, 160:], frames[9])
    with pytest.raises(ValueError, match=r"\.mp4 or \.gif"):
        write_video(frames, tmp_path / "v.avi")


def test_the_evaluation_writes_the_videos(tmp_path):
    from agents.evaluate import main

    args = ["-c", "baseline", "-c", "tuned", "--speeds", "1.2", "--episodes", "1", "--settle", "1"]
    args += ["--duration", "1", "--no-extra", "--no-plots", "--no-progress", "--out", str(tmp_path)]
    args += ["--video-seconds", "1", "--video"]
    assert main(args) == 0
    names = sorted(p.name for p in (tmp_path / "videos").iterdir())
    assert names == [
        "paper_cascade_1.2.mp4",
        "side_by_side_1.2.gif",
        "side_by_side_1.2.mp4",
        "tuned_cascade_1.2.mp4",
    ]
    assert main([*args[:-1], "--overwrite", "--video", "--video-camera", "top"]) == 2


def test_the_live_view_explains_itself_without_a_display(monkeypatch, capsys):
    from agents import view

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(view, "has_display", lambda: False)
    assert view.main(["-c", "baseline"]) == 2
    assert "needs a display" in capsys.readouterr().err
    monkeypatch.setattr(view, "has_display", lambda: True)
    assert view.main(["-c", "no/such/model.zip"]) == 2  # a bad controller: a clear error first
    assert "error:" in capsys.readouterr().err


def test_the_live_views_tunnels_switch_the_disturbances():
    """Insert cycles the live view's tunnel: each rebuilds the env with that tunnel's
    disturbances (the calm one flies the same seed with less wander)."""
    from agents import view

    configs = {}
    for tunnel in view.TUNNELS:
        _, env, controller = view.build("baseline", 1.2, tunnel)
        obs, _ = env.reset(seed=5)
        errors = []
        for _ in range(2400):
            action, _ = controller.predict(obs)
            obs, _, terminated, truncated, info = env.step(action)
            errors.append(info["position_error_m"])
            assert not (terminated or truncated)
        configs[tunnel] = (env.config, float(np.sqrt(np.mean(np.square(errors[900:])))))  # after 30 s
    calm, _ = configs["calm"]
    assert calm.turbulence_intensity == calm.wind_drift == calm.lateral_gust_floor_mps == 0.0
    assert configs["tuning-days-2016-07"][0].wind_drift == 0.05 and configs["piv-days"][0].wind_drift == 0.017
    assert configs["calm"][1] < configs["piv-days"][1] < configs["tuning-days-2016-07"][1]
    with pytest.raises(ValueError, match="tunnel must be one of"):
        view.build("baseline", 1.2, "stormy")


def test_gymnasiums_record_video_writes_the_episode_with_the_video_extra(tmp_path):
    pytest.importorskip("moviepy", reason='RecordVideo needs moviepy: pip install -e ".[video]"')
    import gymnasium as gym
    from gymnasium.wrappers import RecordVideo

    from delfly_gym import ENV_ID

    env = gym.make(ENV_ID, render_mode="rgb_array", render_width=160, render_height=120, episode_duration_s=1.0)
    assert env.metadata["render_fps"] == 30
    env = RecordVideo(env, str(tmp_path), episode_trigger=lambda episode: True, disable_logger=True)
    env.reset(seed=0)
    controller = CascadeController(env.unwrapped)
    obs, _ = env.reset(seed=0)
    controller.reset()
    steps = 0
    done = False
    while not done:
        action, _ = controller.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
        steps += 1
    env.close()
    videos = sorted(tmp_path.glob("*.mp4"))
    assert [v.name for v in videos] == ["rl-video-episode-0.mp4", "rl-video-episode-1.mp4"]
    frames = iio.imread(videos[1], plugin="FFMPEG")
    assert frames.shape[1:] == (120, 160, 3) and steps <= len(frames) <= steps + 1  # one frame a step
    assert frames[-1].std() > 5  # a picture, not a blank frame
