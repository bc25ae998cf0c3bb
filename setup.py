from glob import glob

from setuptools import find_packages, setup

package_name = "nhsmc_ros"

NODES = ["plant_node", "reference_node", "smc_node", "recorder", "player"]

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/config/suite", glob("config/suite/*.yaml")),
        ("share/" + package_name + "/config/suite/scenarios",
         glob("config/suite/scenarios/*.yaml")),
        ("share/" + package_name + "/config/sweeps", glob("config/sweeps/*.yaml")),
        ("share/" + package_name + "/config/robot", glob("config/robot/*")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/models", glob("models/*.xml")),
    ],
    install_requires=["setuptools", "numpy", "scipy", "pyyaml", "matplotlib", "mcap", "zstandard",
                      "lz4"],
    extras_require={
        "ros": ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces"],
        "mujoco": ["mujoco"],
        "sweep": ["dask[distributed]", "pyarrow"],
        "test": ["pytest", "hypothesis", "mcap-ros2-support", "rosbags",
                 "colcon-common-extensions", "ruff", "mypy"],
    },
    zip_safe=True,
    maintainer="nhsmc developers",
    maintainer_email="dev@nhsmc.invalid",
    description="Robust sliding-mode trajectory tracking for nonholonomic mechanical systems",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [f"{name} = {package_name}.nodes.{name}:main" for name in NODES]
        + ["nhsmc = nhsmc_ros.cli:main"],
    },
)
