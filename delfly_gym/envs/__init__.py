"""Gymnasium environments of delfly-gym: the single env and its native batched vector env."""

from .position_hold import DelFlyPositionHoldEnv
from .vector_position_hold import DelFlyPositionHoldVectorEnv

__all__ = ["DelFlyPositionHoldEnv", "DelFlyPositionHoldVectorEnv"]
