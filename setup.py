"""ament_python / setuptools build of the gpi_ros package.

``colcon build`` on a full ROS 2 install and ``pip install -e .`` (what ``make``
does in the pip-only set-up) both use this file.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "gpi_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["gpi_ros", "gpi_ros.*", "plant_sim", "plant_sim.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"share/{PACKAGE}/config/suite", glob("config/suite/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        # setup.cfg puts the console scripts in lib/gpi_ros (ros2 run); this one also goes on PATH
        # (colcon's setup.bash adds <prefix>/bin), as the README calls gpi-ros directly
        ("bin", ["scripts/gpi-ros"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="gpi_ros developers",
    maintainer_email="dev@gpi-ros.local",
    description="Adaptive model-free optimal vibration control (GPI / integral RL) on ROS 2",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "gpi-ros = gpi_ros.cli:main",
            "plant_sim = gpi_ros.entry_points:plant_sim",
            "gpi_controller = gpi_ros.entry_points:gpi_controller",
            "lqr_controller = gpi_ros.entry_points:lqr_controller",
            "recorder = gpi_ros.entry_points:recorder",
            "composed = gpi_ros.entry_points:composed",
        ],
    },
)
