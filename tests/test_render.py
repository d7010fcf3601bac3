import gymnasium as gym
import numpy as np
import pytest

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


def _dark_pixels_centroid(frame):
    """Where the dark vehicle is (the fuselage and tail are near-black; the backdrop is not)."""
    dark = frame.max(axis=2) < 40
    ys, xs = np.nonzero(dark[: int(0.7 * frame.shape[0])])  # above the floor
    return xs.mean() / frame.shape[1], ys.mean() / frame.shape[0]


def test_every_camera_draws_and_the_tracking_camera_follows():
    import pytest

    frames = {}
    for cam in ("track", "side", "behind", "wide"):
        env = gym.make(ENV_ID, render_mode="rgb_array", render_width=320, render_height=240, render_camera=cam)
        env.reset(seed=0)
        frames[cam] = env.render()
        assert frames[cam].std() > 5.0, cam
        env.close()
    env = gym.make(ENV_ID, render_mode="rgb_array", render_width=320, render_height=240)  # default: track
    env.reset(seed=0)
    before = _dark_pixels_centroid(env.render())
    env.unwrapped.sim.vehicle_qpos(0)[0] += 0.5  # 0.5 m upstream: out of the side view's middle
    env.unwrapped.sim.vehicle_qpos(0)[2] += 0.3
    after = _dark_pixels_centroid(env.render())
    assert abs(after[0] - before[0]) < 0.05 and abs(after[1] - before[1]) < 0.05  # still in place
    with pytest.raises(ValueError, match="render_camera must be one of"):
        gym.make(ENV_ID, render_mode="rgb_array", render_camera="top")


def test_a_headless_machine_selects_an_offscreen_backend(monkeypatch):
    import pytest

    from delfly_gym import rendering

    for var in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(rendering.sys, "platform", "linux")
    monkeypatch.setattr(rendering.sys, "modules", {k: v for k, v in rendering.sys.modules.items() if k != "mujoco"})
    found = {"EGL": None, "OSMesa": "libOSMesa.so.8"}
    monkeypatch.setattr(rendering.ctypes.util, "find_library", found.get)
    assert rendering.select_headless_backend() == "osmesa"  # no EGL: software
    monkeypatch.delenv("MUJOCO_GL")
    found["EGL"] = "libEGL.so.1"
    assert rendering.select_headless_backend() == "egl"
    assert rendering.select_headless_backend() is None  # yours (now set) is kept
    monkeypatch.delenv("MUJOCO_GL")
    found["EGL"] = found["OSMesa"] = None
    assert rendering.select_headless_backend() is None
    with pytest.raises(RuntimeError, match="apt install libegl1"):
        rendering.check_rendering()
    found["EGL"] = "libEGL.so.1"  # EGL exists, but mujoco was imported first: say what to set
    with pytest.raises(RuntimeError, match="MUJOCO_GL=egl set before mujoco is imported"):
        rendering.check_rendering()
    monkeypatch.setenv("DISPLAY", ":0")
    assert rendering.select_headless_backend() is None  # a display: MuJoCo's default


def test_the_wings_flap_and_the_set_point_is_drawn():
    """The render model poses the four wings from the flap phase (different frames at different
    phases) and draws the set-point marker where the env's set-point is; the physics model
    stays the bare free body."""
    from delfly_gym.plant.mjcf import WING_JOINTS, render_model

    env = gym.make(ENV_ID, render_mode="rgb_array", render_width=320, render_height=240, render_camera="side")
    env.reset(seed=0, options={"exact_trim": True})
    base = env.unwrapped
    from delfly_gym.plant.dynamics import S_FLAP_PHASE

    base.sim.state[0, S_FLAP_PHASE] = 0.0
    closed = env.render().astype(float)
    model, data = base._scene
    opening = [data.qpos[model.joint(j).qposadr[0]] for j in WING_JOINTS]
    base.sim.state[0, S_FLAP_PHASE] = np.pi
    opened = env.render().astype(float)
    wide = [data.qpos[model.joint(j).qposadr[0]] for j in WING_JOINTS]
    assert all(abs(w) > abs(c) + 0.3 for w, c in zip(wide, opening, strict=True))  # 22 deg more open
    assert np.abs(opened - closed).mean() > 0.5  # and it shows
    assert np.allclose(data.mocap_pos[0], 0.0)
    base.set_point_m = [0.1, 0.0, -0.05]
    env.render()
    np.testing.assert_allclose(data.mocap_pos[0], [0.1, 0.0, 0.05])  # MuJoCo's world: z up
    assert render_model().nmocap == 1 and base.sim.model.nbody == 2 and base.sim.model.nq == 7
    env.close()


def test_the_tail_deflects_and_the_tunnel_and_piv_plane_are_drawn():
    """The elevator and rudder follow the simulated servos (signs: trailing edge up is nose
    up), and the render model holds the nozzle, the PIV light sheet and its 170 mm field of
    view (150 mm downstream of the tail at the 1.2 m/s trim), none of which the physics has."""
    import mujoco

    from delfly_gym.plant.mjcf import physics_model, pose_scene, render_model

    model = render_model(320, 240)
    data = mujoco.MjData(model)
    qpos = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    pose_scene(model, data, qpos, 0.0, 0.2, -0.1, np.zeros(3))
    assert data.qpos[model.joint("elevator").qposadr[0]] == -0.2
    assert data.qpos[model.joint("rudder").qposadr[0]] == -0.1
    elevator_te = data.geom_xpos[model.body("elevator").geomadr[0]].copy()
    pose_scene(model, data, qpos, 0.0, 0.0, 0.0, np.zeros(3))
    neutral_te = data.geom_xpos[model.body("elevator").geomadr[0]].copy()
    assert abs(elevator_te[2] - neutral_te[2]) == pytest.approx(0.025 * np.sin(0.2))  # its centre, 25 mm aft
    names = {model.geom(i).name for i in range(model.ngeom)}
    fov = [f"piv_fov_{side}" for side in ("top", "bottom", "port", "starboard")]
    assert {"nozzle_top", "nozzle_bottom", "nozzle_left", "nozzle_right", "piv_sheet", *fov} <= names
    edges = np.array([model.geom(n).pos for n in fov])
    span_y, span_z = np.ptp(edges[:, 1]), np.ptp(edges[:, 2])
    assert span_y == pytest.approx(0.17) and span_z == pytest.approx(0.17)  # the paper's 170 mm x 170 mm
    assert np.all(edges[:, 1] <= 1e-9)  # MuJoCo's y = -y_w: the starboard half-wings' side
    tail_x = -0.175 * np.cos(np.radians(50.0))  # the elevator's trailing edge at the 1.2 m/s trim
    assert tail_x - model.geom("piv_sheet").pos[0] == pytest.approx(0.15, abs=0.02)
    assert physics_model(1).ngeom == 0
