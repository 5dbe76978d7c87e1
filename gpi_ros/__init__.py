"""gpi_ros: adaptive model-free optimal vibration control on ROS 2.

The numerical core lives in :mod:`gpi_ros.core` (never imports rclpy); the ROS 2
nodes in :mod:`gpi_ros.nodes` and :mod:`plant_sim.plant_node` are thin wrappers
around it.
"""

__version__ = "0.1.0"
