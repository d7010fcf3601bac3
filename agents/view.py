"""Watch a controller fly, live, in MuJoCo's interactive viewer (needs a display).

    python -m agents.view                          # the paper's cascade at 1.2 m/s
    python -m agents.view -c policy --wind-speed 2.0
    python -m agents.view -c tuned --seed 3 --tunnel calm

Keys (in the viewer window): arrows move the set-point 0.1 m along x_w (up/down) and y_w
(left/right), Page Up / Page Down move it 0.1 m up / down, Home puts it back at the origin,
Backspace starts a new episode, Insert switches the tunnel's disturbances (the PIV days'
tunnel, the default; the July 2016 tuning days' rougher one; a calm tunnel without gusts or
drift) and flies the same episode again in it. The flight runs in real time; the episode
restarts when it ends. The mouse moves the camera as in MuJoCo's viewer (the tracking camera follows the
vehicle: press [ or ] to cycle the cameras).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import numpy as np

from delfly_gym.envs import DelFlyPositionHoldEnv
from delfly_gym.plant.dynamics import S_ELEV, S_FLAP_PHASE, S_RUDDER
from delfly_gym.plant.mjcf import pose_scene, render_model
from delfly_gym.plant.tunnel import PIV_DAYS, TUNING_DAYS_2016_07
from delfly_gym.rendering import has_display

from .evaluate import controller_factory

# GLFW key codes (MuJoCo's viewer passes them to the key callback)
KEYS = {
    265: (0.1, 0.0, 0.0),  # up: upstream
    264: (-0.1, 0.0, 0.0),  # down
    263: (0.0, -0.1, 0.0),  # left: port
    262: (0.0, 0.1, 0.0),  # right: starboard
    266: (0.0, 0.0, -0.1),  # page up: up (z_w points down)
    267: (0.0, 0.0, 0.1),  # page down
}
KEY_HOME, KEY_BACKSPACE, KEY_INSERT = 268, 259, 260

#: the tunnels Insert cycles through: name -> (description, env arguments)
TUNNELS: dict[str, tuple[str, dict[str, float]]] = {
    PIV_DAYS.name: ("the PIV days' tunnel (the plant's defaults)", PIV_DAYS.env_kwargs()),
    TUNING_DAYS_2016_07.name: ("the July 2016 tuning days' tunnel", TUNING_DAYS_2016_07.env_kwargs()),
    "calm": (
        "a calm tunnel (no turbulence, gusts or drift)",
        {"turbulence_intensity": 0.0, "lateral_gust_floor_mps": 0.0, "wind_drift": 0.0},
    ),
}


def build(controller: str, wind_speed_mps: float, tunnel: str) -> tuple[str, DelFlyPositionHoldEnv, object]:
    """The controller's name, the env in ``tunnel`` (a key of :data:`TUNNELS`) and the
    controller built for it. Raises ``ValueError`` for an unknown controller or tunnel."""
    if tunnel not in TUNNELS:
        raise ValueError(f"tunnel must be one of {list(TUNNELS)}, got {tunnel!r}")
    name, factory = controller_factory(controller)
    env = DelFlyPositionHoldEnv(wind_speed_mps=wind_speed_mps, episode_duration_s=3600.0, **TUNNELS[tunnel][1])
    return name, env, factory(env)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m agents.view", description=__doc__.splitlines()[0])
    p.add_argument("-c", "--controller", default="baseline", help="baseline, tuned, policy or a saved model")
    p.add_argument("--wind-speed", type=float, default=1.2, help="tunnel speed (m/s)")
    p.add_argument("--seed", type=int, default=1_000_000, help="the first episode's seed")
    p.add_argument("--tunnel", choices=list(TUNNELS), default=PIV_DAYS.name, help="the tunnel's disturbances at start")
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if not has_display():
        print(
            "error: the live view needs a display (none here: DISPLAY and WAYLAND_DISPLAY are unset); "
            "for a headless machine write videos instead: python -m agents.evaluate --video",
            file=sys.stderr,
        )
        return 2
    tunnel = args.tunnel
    try:
        name, env, controller = build(args.controller, args.wind_speed, tunnel)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    import mujoco
    import mujoco.viewer

    model = render_model()
    data = mujoco.MjData(model)
    pending: dict[str, object] = {"move": np.zeros(3), "home": False, "reset": False, "tunnel": False}

    def on_key(key: int) -> None:
        if key in KEYS:
            pending["move"] = pending["move"] + np.array(KEYS[key])
        elif key == KEY_HOME:
            pending["home"] = True
        elif key == KEY_BACKSPACE:
            pending["reset"] = True
        elif key == KEY_INSERT:
            pending["tunnel"] = True

    seed = args.seed
    obs, _ = env.reset(seed=seed)
    controller.reset()
    starts = np.ones(1, dtype=bool)
    print(
        f"{name} at {args.wind_speed:g} m/s, seed {seed}, {TUNNELS[tunnel][0]}: arrows / Page Up / Page Down move "
        "the set-point, Insert switches the tunnel"
    )
    with mujoco.viewer.launch_passive(model, data, key_callback=on_key) as viewer:
        next_t = time.perf_counter()
        while viewer.is_running():
            if pending["tunnel"]:
                names = list(TUNNELS)
                tunnel = names[(names.index(tunnel) + 1) % len(names)]
                env.close()
                _, env, controller = build(args.controller, args.wind_speed, tunnel)
                obs, _ = env.reset(seed=seed)  # the same episode again, in the other tunnel
                controller.reset()
                starts, pending["tunnel"] = np.ones(1, dtype=bool), False
                print(f"seed {seed} again in {TUNNELS[tunnel][0]}")
            if pending["reset"]:
                seed += 1
                obs, _ = env.reset(seed=seed)
                starts, pending["reset"] = np.ones(1, dtype=bool), False
            if pending["home"] or np.any(pending["move"]):
                target = np.zeros(3) if pending["home"] else env.set_point_m + pending["move"]
                obs = env.move_set_point(np.clip(target, -0.5, 0.5))
                pending["move"], pending["home"] = np.zeros(3), False
            action, _ = controller.predict(obs, episode_start=starts, deterministic=True)
            starts = np.zeros(1, dtype=bool)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                seed += 1
                obs, _ = env.reset(seed=seed)
                starts = np.ones(1, dtype=bool)
            state, sp = env.sim.state[0], env.set_point_m
            with viewer.lock():
                pose_scene(
                    model,
                    data,
                    env.sim.vehicle_qpos(0),
                    state[S_FLAP_PHASE],
                    state[S_ELEV],
                    state[S_RUDDER],
                    np.array([sp[0], -sp[1], -sp[2]]),
                )
            viewer.sync()
            next_t += env.config.control_dt_s
            time.sleep(max(0.0, next_t - time.perf_counter()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
