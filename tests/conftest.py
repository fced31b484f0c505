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
