"""ROS 2 nodes (thin wrappers of gpi_ros.core)."""
