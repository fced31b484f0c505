"""Input normalization (`learner_node.normalize_features`): the networks see (x - shift) / scale."""

import numpy as np
import pytest
import torch

from kuka_rl.agents import make_agent
from kuka_rl.agents.networks import InputNormalization, input_normalization
from kuka_rl.config import agent_kwargs, load_config, method_config_path
from kuka_rl.task import FEATURE_NORMALIZATION, feature_names, feature_normalization
from kuka_rl.training.learning import layout_from_config


def test_normalization_maps_shift_to_zero_and_one_scale_to_one():
    norm = InputNormalization((0.5, -1.0), (0.1, 2.0))
    out = norm(torch.tensor([[0.5, -1.0], [0.6, 1.0]]))
    assert torch.allclose(out, torch.tensor([[0.0, 0.0], [1.0, 1.0]]))


@pytest.mark.parametrize("shift, scale", [((0.0,), (1.0, 1.0)), ((0.0, 0.0), (1.0, 0.0)), ((0.0, np.nan), (1.0, 1.0))])
def test_bad_normalizations_are_refused(shift, scale):
    with pytest.raises(ValueError, match="input_s"):
        input_normalization(2, shift, scale)


def test_no_normalization_is_the_identity():
    assert isinstance(input_normalization(3), torch.nn.Identity)


@pytest.mark.parametrize("name", ["td3", "sac", "ddpg", "ddqn"])
def test_a_normalized_agent_on_raw_features_acts_as_the_plain_one_on_normalized_features(name):
    """Same seed, same weights: only the input transform differs."""
    names = feature_names(include_object_footprint=True)
    shift, scale = feature_normalization(names)
    dims = {"action_dim": 7} if name == "ddqn" else {"action_dim": 3}
    plain = make_agent(name, len(names), seed=3, **dims)
    normalized = make_agent(name, len(names), seed=3, input_shift=shift, input_scale=scale, **dims)
    extra = set(normalized.policy_state_dict()) - set(plain.policy_state_dict())
    assert extra and all(".input_norm." in k for k in extra)
    assert set(plain.policy_state_dict()) <= set(normalized.policy_state_dict())
    raw = np.random.default_rng(0).normal(np.array(shift), np.array(scale), (16, len(names))).astype(np.float32)
    scaled = ((raw - np.array(shift)) / np.array(scale)).astype(np.float32)
    np.testing.assert_allclose(normalized.act(raw, explore=False), plain.act(scaled, explore=False), atol=1e-5)
    assert not np.allclose(normalized.act(raw, explore=False), plain.act(raw, explore=False), atol=1e-3)


def test_normalize_features_fills_the_agents_input_normalization_from_the_task():
    config = load_config(method_config_path("recipe"), overrides={"learner_node.normalize_features": True})
    params = agent_kwargs(config)
    layout = layout_from_config(config)
    assert len(params["input_shift"]) == len(params["input_scale"]) == layout.obs_dim
    col = layout.feature_names.index("footprint_dx")
    assert params["input_scale"][col] == FEATURE_NORMALIZATION["footprint_dx"][1]
    assert "input_shift" not in agent_kwargs(load_config(method_config_path("recipe")))


def test_with_her_the_goal_columns_are_normalized_too():
    config = load_config(method_config_path("ddpg_her"), overrides={"learner_node.normalize_features": True})
    assert len(agent_kwargs(config)["input_scale"]) == layout_from_config(config).obs_dim


def test_normalize_features_and_a_hand_set_normalization_are_refused_together():
    with pytest.raises(Exception, match="normalize_features"):
        load_config(method_config_path("recipe"), overrides={
            "learner_node.normalize_features": True, "learner_node.agent_params": {"input_scale": [1.0] * 14}})


@pytest.mark.parametrize("value, match", [([1.0] * 3, "one value per observation column"),
                                          (["a"] * 14, "finite floats"), ([0.0] * 14, "> 0"),
                                          ([float("inf")] * 14, "finite floats"),
                                          ([1] * 14, "finite floats")])
def test_a_hand_set_normalization_is_checked_when_the_config_loads(value, match):
    with pytest.raises(Exception, match=match):
        load_config(method_config_path("recipe"), overrides={
            "learner_node.agent_params": {"input_shift": [0.0] * len(value), "input_scale": value}})


def test_a_shift_without_a_scale_is_refused():
    with pytest.raises(Exception, match="set both or neither"):
        load_config(method_config_path("recipe"), overrides={"learner_node.agent_params": {"input_shift": [0.0] * 14}})


def test_a_plain_actor_refuses_the_weights_of_a_normalized_learner():
    """The buffers travel with the weights, so a learner and an actor that disagree cannot act on other inputs."""
    names = feature_names(include_object_footprint=True)
    shift, scale = feature_normalization(names)
    normalized = make_agent("td3", len(names), 3, input_shift=shift, input_scale=scale)
    plain = make_agent("td3", len(names), 3)
    with pytest.raises(RuntimeError, match="input_norm"):
        plain.load_policy_state_dict(normalized.policy_state_dict())
    twin = make_agent("td3", len(names), 3, seed=5, input_shift=shift, input_scale=scale)
    twin.load_policy_state_dict(normalized.policy_state_dict())
    obs = np.asarray(shift, dtype=np.float32)
    np.testing.assert_array_equal(twin.act(obs, explore=False), normalized.act(obs, explore=False))


def test_every_feature_has_a_normalization():
    names = feature_names(include_object_yaw=True, include_object_footprint=True, include_object_silhouette=True,
                          include_object_height=True, include_object_heightmap=True)
    assert set(names) == set(FEATURE_NORMALIZATION)
    with pytest.raises(ValueError, match="no normalization"):
        feature_normalization(("gripper_x", "nonsense"))
