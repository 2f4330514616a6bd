"""Build script for fps_coords (setuptools; also an ament_python package for colcon).

The library (``fps_coords``) needs only numpy, pyerfa, astropy-iers-data and PyYAML.
The ROS 2 node suite needs rclpy and the common_interfaces messages: a colcon user
gets them from the ROS 2 install, a pip user installs them from the package index
with the ``ros`` extra (``pip install '.[ros]'``).
"""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "fps_coords"
HERE = os.path.dirname(os.path.realpath(__file__))  # colcon --symlink-install runs a symlink in build/


def _config_data_files():
    """Every file under config/ installed to share/fps_coords/config/<same path>."""
    out = {}
    for path in glob(os.path.join("config", "**", "*"), recursive=True):
        if os.path.isfile(path):
            dest = os.path.join("share", PACKAGE, os.path.dirname(path))
            out.setdefault(dest, []).append(path)
    return sorted(out.items())


ROS_REQUIRES = [
    "ros-jazzy-rclpy==7.1.6",
    "ros-jazzy-common-interfaces==5.3.6",
    "ros-jazzy-rmw-fastrtps-cpp==8.4.3",
    "mcap==1.6.0",
    "mcap-ros2-support==0.6.0",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    description="Coordinate system of a robotic Focal Plane System (SDSS-V FPS) and its ROS 2 node suite",
    long_description=open(os.path.join(HERE, "README.md"), encoding="utf-8").read(),
    long_description_content_type="text/markdown",
    license="BSD-3-Clause",
    python_requires=">=3.10",
    packages=find_packages(include=["fps_coords", "fps_coords.*", "fps_msgs_py", "fps_msgs_py.*", "launch_scripts"]),
    package_data={"fps_msgs_py": ["*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ]
    + _config_data_files(),
    install_requires=[
        "numpy>=1.26",
        "pyerfa>=2.0.1",
        "astropy-iers-data>=0.2025.1.1",
        "PyYAML>=6.0",
    ],
    extras_require={
        "ros": ROS_REQUIRES,
        "plot": ["matplotlib>=3.8"],
        "test": [
            "pytest>=8",
            "pytest-xdist>=3.5",
            "hypothesis>=6.100",
            "ros-jazzy-domain-coordinator==0.12.0",
        ],
    },
    zip_safe=False,
    entry_points={
        "console_scripts": [
            "fps-coords = fps_coords.cli:main",
            "fps-design-node = fps_coords.nodes.design:main",
            "fps-pointing-node = fps_coords.nodes.pointing:main",
            "fps-field-node = fps_coords.nodes.field:main",
            "fps-robot-node = fps_coords.nodes.robot:main",
            "fps-guider-node = fps_coords.nodes.guider:main",
            "fps-camera-node = fps_coords.nodes.camera:main",
            "fps-compose = fps_coords.nodes.compose:main",
            "fps-launch = launch_scripts.launch_suite:main",
            "fps-record = fps_coords.nodes.recorder:main",
            "fps-replay = fps_coords.nodes.player:main",
            "fps-log = fps_coords.log.cli:main",
            "fps-night = launch_scripts.night:main",
            "fps-plot = fps_coords.plot.cli:main",
            "fps-report = fps_coords.plot.cli:report_main",
            "fps-markers-node = fps_coords.nodes.markers:main",
            "fps-positioners-node = fps_coords.nodes.positioners:main",
            "fps-fvc-camera-node = fps_coords.nodes.fvc_camera:main",
            "fps-fvc-node = fps_coords.nodes.fvc:main",
        ],
    },
)
