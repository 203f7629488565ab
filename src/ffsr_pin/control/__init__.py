"""Controllers: the shared interface and the control laws."""

from .adaptive_nn import AdaptiveNNRobustController
from .base import Controller, tracking_errors
from .baselines import ComputedTorqueController, PDController
from .rbf import RBFNetwork

__all__ = [
    "AdaptiveNNRobustController",
    "ComputedTorqueController",
    "Controller",
    "PDController",
    "RBFNetwork",
    "tracking_errors",
]
