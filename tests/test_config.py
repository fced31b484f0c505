"""Config files: every method loads; bad values fail before training with the key named."""

import pytest

from kuka_rl.config import METHODS, Config, config_from_dict, load_config, method_config_path


@pytest.mark.parametrize("method", list(METHODS))
def test_each_method_config_loads(method):
    config = load_config(method_config_path(method))
    assert config.learner.method == method
    assert config.discrete == (config.learner.agent == "ddqn")


def test_report_defaults():
    ddpg = load_config(method_config_path("ddpg_per_ger"))
    assert ddpg.learner.agent_params["hidden_sizes"] == [400, 300]
    assert ddpg.learner.agent_params["noise_sigma"] == 1.0
    assert ddpg.learner.per_alpha == 0.4 and ddpg.per_error_bound == 2.0
    assert ddpg.learner.burn_in_transitions == 10_000
    assert load_config(method_config_path("ddpg_per")).per_error_bound == 1.0
    assert load_config(method_config_path("ddpg_her")).learner.her_strategy == "final"
    three_d = load_config(method_config_path("ddpg_per_ger_3d"))
    assert not three_d.sim.height_hack and three_d.learner.ger_dim == 3


def test_round_trip_through_dict():
    config = load_config(method_config_path("ddpg_per_ger_yaw"))
    assert config_from_dict(config.to_dict()) == config
    assert isinstance(config, Config)


@pytest.mark.parametrize(
    "override, key",
    [
        ({"learner_node.batch_sise": 3}, "learner_node.batch_sise"),
        ({"learner_node.batch_size": "64"}, "learner_node.batch_size"),
        ({"learner_node.batch_size": 0}, "learner_node.batch_size"),
        ({"learner_node.her": 1}, "learner_node.her"),
        ({"learner_node.agent": "ppo"}, "learner_node.agent"),
        ({"learner_node.method": "magic"}, "learner_node.method"),
        ({"learner_node.ger_mode": "banana"}, "learner_node.ger_mode"),
        ({"learner_node.per_alpha": 1.5}, "learner_node.per_alpha"),
        ({"learner_node.ger_dim": 3}, "learner_node.ger_dim"),
        ({"learner_node.agent_params.gama": 0.9}, "learner_node.agent_params.gama"),
        ({"learner_node.agent_params.gamma": 1.5}, "learner_node.agent_params.gamma"),
        ({"learner_node.agent_params.hidden_sizes": [0]}, "learner_node.agent_params.hidden_sizes"),
        ({"sim_node.action_type": "discrete"}, "sim_node.action_type"),
        ({"sim_node.objects": "everything"}, "sim_node.objects"),
        ({"sim_node.num_objects": 2.5}, "sim_node.num_objects"),
        ({"robot_node.x": 1}, "robot_node"),
        ({"learner_node.burn_in_file": "/nonexistent/buffer.safetensors"}, "learner_node.burn_in_file"),
    ],
)
def test_bad_values_name_the_key(override, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        load_config(method_config_path("ddpg_per_ger"), overrides=override)


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_config(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("learner_node: [1, 2\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_config(bad)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert load_config(empty) == Config()
