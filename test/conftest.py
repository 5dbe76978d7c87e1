"""Test-session setup: loopback-only DDS and a ROS domain of the run's own.

``make test`` exports a ROS_DOMAIN_ID chosen per run; a bare ``pytest`` picks one
from the process id, so concurrent runs never see each other.
"""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
