"""Plant models and the ROS 2 plant simulator node.

:mod:`plant_sim.models` and :mod:`plant_sim.zoh` are pure numpy/scipy (no rclpy):
the offline runner and the ROS node step the very same model objects.
"""

from .models import DuffingChain, LinearPlant, MassSpringChain, NonlinearPlant, Plant
from .zoh import ZohStep, discretize

__all__ = ["DuffingChain", "LinearPlant", "MassSpringChain", "NonlinearPlant", "Plant", "ZohStep", "discretize"]
