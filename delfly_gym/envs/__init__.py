"""Gymnasium environments of delfly-gym."""

from .position_hold import DelFlyPositionHoldEnv

__all__ = ["DelFlyPositionHoldEnv"]
