"""Controllers: the shared interface and the control laws."""

from .base import Controller, tracking_errors
from .baselines import ComputedTorqueController, PDController

__all__ = ["ComputedTorqueController", "Controller", "PDController", "tracking_errors"]
