"""Agent hyperparameters are range-checked when their config is built: a bad value fails at load time (the
config schema builds it), not at the first gradient step or, worse, trains on nonsense."""

import pytest

from kuka_rl.agents import make_config


@pytest.mark.parametrize("agent, params, message", [
    ("td3", {"policy_delay": 0}, "policy_delay must be >= 1"),
    ("td3", {"target_noise": -0.1}, "target_noise must be >= 0"),
    ("td3", {"target_noise_clip": -1.0}, "target_noise_clip must be >= 0"),
    ("td3", {"noise": "bogus"}, "unknown noise 'bogus'"),
    ("td3", {"actor_smoothing": -0.1}, "actor_smoothing must be >= 0"),
    ("td3", {"tau": 1.5}, r"tau must lie in \[0, 1\]"),
    ("ddpg", {"noise_sigma": -1.0}, "noise_sigma must be >= 0"),
    ("ddpg", {"final_init": 0.0}, "final_init must be > 0"),
    ("ddpg", {"critic_weight_decay": -1e-3}, "critic_weight_decay must be >= 0"),
    ("ddpg", {"actor_lr": 0.0}, "actor_lr must be > 0"),
    ("sac", {"log_std_min": 5.0}, "log_std_min must be < log_std_max"),
    ("sac", {"init_alpha": 0.0}, "init_alpha must be > 0"),
    ("ddqn", {"loss": "bogus"}, "unknown loss 'bogus'"),
    ("ddqn", {"huber_delta": -1.0}, "huber_delta must be > 0"),
    ("ddqn", {"target_update_interval": 0}, "target_update_interval must be >= 1"),
    ("ddqn", {"eps_start": 5.0}, r"eps_start must lie in \[0, 1\]"),
    ("ddqn", {"eps_decay_steps": -5}, "eps_decay_steps must be >= 0"),
    ("ddqn", {"max_grad_norm": 0.0}, "max_grad_norm must be > 0"),
    ("ddqn", {"learning_rate": -1e-4}, "learning_rate must be > 0"),
])
def test_out_of_range_hyperparameters_are_refused_by_the_config(agent, params, message):
    with pytest.raises(ValueError, match=message):
        make_config(agent, **params)


@pytest.mark.parametrize("agent, params", [
    ("td3", {"target_noise": 0.0, "target_noise_clip": 0.0, "noise": "none", "tau": 1.0}),
    ("ddpg", {"final_init": None, "noise": "ou", "noise_sigma": 0.0}),
    ("sac", {"log_std_min": -5.0, "log_std_max": -4.0}),
    ("ddqn", {"eps_decay_steps": 0, "max_grad_norm": None, "eps_start": 0.0, "eps_end": 0.0}),
])
def test_edge_values_that_mean_off_or_at_once_are_accepted(agent, params):
    assert all(getattr(make_config(agent, **params), k) == v for k, v in params.items())
