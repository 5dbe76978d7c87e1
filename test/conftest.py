"""Test-session setup: loopback-only DDS and a ROS domain of the run's own.

``make test`` exports a ROS_DOMAIN_ID chosen per run; a bare ``pytest`` picks one
from the process id, so concurrent runs never see each other.
"""

import os

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))


@pytest.fixture()
def ros():
    """rclpy's default context, initialized for one test and shut down after it."""
    import rclpy

    rclpy.init(args=[])
    try:
        yield
    finally:
        rclpy.shutdown()
