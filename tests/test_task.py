"""The task spec: pybullet-free, and what the env, the contract and the replay layout read."""

import subprocess
import sys

import numpy as np
import pytest

from kuka_rl import task


def test_task_spec_and_ros_contract_do_not_import_pybullet():
    """A real-robot graph (contract, messages, actor's feature code, object ids) runs without the simulator."""
    code = (
        "import sys; import kuka_rl.task, kuka_rl.ros.contract, kuka_rl.envs.objects, kuka_rl.training.learning; "
        "bad = [m for m in ('pybullet', 'pybullet_data') if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_env_reads_the_task_spec():
    from kuka_rl.envs import KukaGraspEnv

    for hack in (True, False):
        env = KukaGraspEnv(height_hack=hack, action_type="discrete")
        assert env.action_space.n == len(task.discrete_actions(hack))
        env.close()
        env = KukaGraspEnv(height_hack=hack, include_object_yaw=True)
        assert env.action_space.shape == (task.continuous_action_dim(hack),)
        assert env.feature_names == task.feature_names(True)
        low, high = task.feature_bounds(env.feature_names)
        np.testing.assert_array_equal(env.observation_space.low, low)
        np.testing.assert_array_equal(env.observation_space.high, high)
        env.close()


def test_discrete_to_continuous_is_the_table_row():
    assert task.discrete_to_continuous(2, True) == (1.0, 0.0, 0.0)
    assert task.discrete_to_continuous(8, False) == (0.0, 0.0, 0.0, 1.0)
    for bad in (-1, 7, 1.0, True, "1"):
        with pytest.raises(ValueError):
            task.discrete_to_continuous(bad, True)


def test_relative_columns():
    names = task.feature_names(True)
    cols = task.relative_columns(names)
    assert [names[c] for c in cols] == ["object_dx", "object_dy", "object_dz"]
