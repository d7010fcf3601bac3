import gymnasium as gym
import numpy as np

from delfly_gym import ENV_ID


def test_rgb_array_frame_is_not_blank():
    env = gym.make(ENV_ID, render_mode="rgb_array", render_width=320, render_height=240)
    env.reset(seed=0)
    env.step(env.unwrapped.trim_action())
    frame = env.render()
    env.close()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0  # a scene, not a flat colour
    # the vehicle is dark against the backdrop near the image centre
    centre = frame[80:160, 110:210].astype(float)
    assert centre.min() < 60


def test_frames_larger_than_the_default_buffer_and_a_physics_model_without_geometry():
    env = gym.make(ENV_ID, render_mode="rgb_array", render_width=1280, render_height=720)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (720, 1280, 3) and frame.std() > 5.0
    assert env.unwrapped.sim.model.ngeom == 0  # visual geometry lives in the render model only
