"""Classical controllers for ``DelFly-PositionHold-v0``, starting with the source paper's.

``paper_tables`` holds the paper's gains and its clamped-airframe force model; the cascade
controller that flies them is built on top.
"""

from .paper_tables import CascadeGains, ClampedModel, clamped_model, paper_gains

__all__ = ["CascadeGains", "ClampedModel", "clamped_model", "paper_gains"]
