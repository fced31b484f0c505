"""ament_python package that is also pip-installable.

On a ROS 2 install (`colcon build`), setup.cfg puts the executables in lib/kuka_rl, where
`ros2 run kuka_rl <exe>` looks; with pip they land on the venv's PATH.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "kuka_rl"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["kuka_rl*", "sim_node*", "actor_node*", "learner_node*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
    ],
    include_package_data=True,
    package_data={"kuka_rl": ["assets/*.safetensors", "assets/*.json"]},
    python_requires=">=3.10",
    install_requires=[],  # pinned in requirements.txt; ROS installs provide them via package.xml
    zip_safe=True,
    maintainer="kuka_rl developers",
    description="ROS 2 robot-learning stack for Kuka grasping in PyBullet",
    license="MIT",
    entry_points={
        "console_scripts": [
            "kuka_rl = kuka_rl.cli:main",
            "sim_node = sim_node.sim_node:main",
            "actor_node = actor_node.actor_node:main",
            "learner_node = learner_node.learner_node:main",
        ],
    },
)
