"""Shared fixtures: environments are costly to build (two physics worlds), so reuse them."""

import pytest

from kuka_rl.envs import KukaGraspEnv


@pytest.fixture(scope="session")
def env() -> KukaGraspEnv:
    e = KukaGraspEnv()
    yield e
    e.close()


@pytest.fixture(scope="session")
def train_env() -> KukaGraspEnv:
    e = KukaGraspEnv(objects="train")
    yield e
    e.close()


# Tests that start ROS 2 processes or contexts are marked to run on one pytest-xdist worker (`make test` runs two).
# pytest-xdist 3.8 with this pytest spreads them over both workers anyway (checked 2026-12-21), so two graphs could
# meet on one domain id: tests/ros/graph.new_domain_id gives each worker domain ids of its own.
ROS_TEST_FILES = ("tests/ros/", "tests/training/test_learner.py", "tests/test_cli.py", "tests/devtools/test_bag.py")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.nodeid.startswith(ROS_TEST_FILES):
            item.add_marker(pytest.mark.xdist_group("ros"))
