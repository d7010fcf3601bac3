"""delfly-gym: a Gymnasium environment in which controllers hold a DelFly II flapping-wing robot
still in a wind tunnel, precisely enough to film its wake with PIV.

``import delfly_gym`` registers ``DelFly-PositionHold-v0``.
"""

from gymnasium.envs.registration import register, registry

from .kernel_cache import use_source_keyed_cache
from .rendering import select_headless_backend

select_headless_backend()  # before MuJoCo is imported: its OpenGL platform is chosen then

# before any kernel is declared: the compiled kernels' cache is keyed by the package's source
use_source_keyed_cache(["delfly_gym"])

__version__ = "0.7.0"

ENV_ID = "DelFly-PositionHold-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="delfly_gym.envs.position_hold:DelFlyPositionHoldEnv",
        vector_entry_point="delfly_gym.envs.vector_position_hold:DelFlyPositionHoldVectorEnv",
        max_episode_steps=None,
        disable_env_checker=False,
    )

# Keyword arguments that switch every disturbance off (for tests and ablations).
DISTURBANCES_OFF = {
    "turbulence_intensity": 0.0,
    "lateral_gust_floor_mps": 0.0,
    "wind_drift": 0.0,
    "link_latency_scale": 0.0,
    "link_loss_probability": 0.0,
    "link_outage_rate_hz": 0.0,
    "sensor_noise": 0.0,
    "battery": False,
    "rocking": 0.0,
    "misalignment": 0.0,
    "domain_randomization": 0.0,
}

__all__ = ["DISTURBANCES_OFF", "ENV_ID", "__version__"]
