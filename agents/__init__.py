"""Learned controllers for ``DelFly-PositionHold-v0`` and the evaluation command.

``load_policy(path, env)`` turns a saved Stable-Baselines3 model into a controller with the
baseline's ``reset()`` / ``predict(...)``, so :func:`delfly_gym.evaluation.evaluate` scores both
alike. ``python -m agents.evaluate`` flies and compares controllers.
"""

from .policy import PolicyLoadError, ResidualPolicy, SB3Policy, load_policy

__all__ = ["PolicyLoadError", "ResidualPolicy", "SB3Policy", "load_policy"]
