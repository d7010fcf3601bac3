"""Learned controllers for ``DelFly-PositionHold-v0`` and the evaluation command.

``load_policy(path, env)`` turns a saved Stable-Baselines3 model into a controller with the
baseline's ``reset()`` / ``predict(...)``, so :func:`delfly_gym.evaluation.evaluate` scores both
alike. ``load_shipped_policy(env)`` loads the pretrained policy shipped in ``agents/models`` (see its
model card). ``python -m agents.evaluate`` flies and compares controllers.
"""

from .policy import (
    SHIPPED_POLICY,
    PolicyLoadError,
    ResidualPolicy,
    SB3Policy,
    load_policy,
    load_shipped_policy,
    shipped_policies,
    shipped_policy_path,
)

__all__ = [
    "SHIPPED_POLICY",
    "PolicyLoadError",
    "ResidualPolicy",
    "SB3Policy",
    "load_policy",
    "load_shipped_policy",
    "shipped_policies",
    "shipped_policy_path",
]
