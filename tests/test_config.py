"""Config files: every method loads; bad values fail before training with the key named."""

import typing

import numpy as np
import pytest
import yaml

from kuka_rl.config import (
    CONFIG_DIR,
    METHODS,
    NODE_PARAMS,
    SECTIONS,
    Config,
    SimConfig,
    config_from_dict,
    config_layers,
    load_config,
    load_yaml,
    method_config_path,
    read_params_file,
    validate_node_params,
)


@pytest.mark.parametrize("method", list(METHODS))
def test_each_method_config_loads(method):
    config = load_config(method_config_path(method))
    assert config.learner.method == method
    assert config.discrete == (config.learner.agent == "ddqn")


def test_report_defaults():
    ddpg = load_config(method_config_path("ddpg_per_ger"))
    assert ddpg.learner.agent_params["hidden_sizes"] == [400, 300]
    assert ddpg.learner.agent_params["noise_sigma"] == 1.0
    assert ddpg.per_alpha == 0.4 and ddpg.per_error_bound == 2.0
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
        ({"sim_node.include_object_silhouette": True}, "sim_node.include_object_silhouette"),  # no footprint
        ({"sim_node.include_object_height": True}, "sim_node.include_object_height"),  # no footprint
        ({"sim_node.include_object_height": "tall"}, "sim_node.include_object_height"),
        ({"sim_node.include_object_heightmap": True}, "sim_node.include_object_heightmap"),  # no footprint
        ({"sim_node.include_object_heightmap": "yes please"}, "sim_node.include_object_heightmap"),
        ({"robot_node.x": 1}, "robot_node"),
        ({"learner_node.burn_in_file": "/nonexistent/buffer.safetensors"}, "learner_node.burn_in_file"),
        ({"learner_node.seed": 2**31 // 100}, "learner_node.seed"),  # launch's sim seeds 100 * seed + k must fit
        ({"learner_node.torch_threads": 100_000}, "learner_node.torch_threads"),
        ({"learner_node.buffer_capacity": 10**11}, "learner_node.buffer_capacity"),
        ({"sim_node.num_objects": 17}, "sim_node.num_objects"),
        ({"learner_node.agent_params.noise": "bogus"}, "learner_node.agent_params"),
        ({"learner_node.agent_params.final_init": -1.0}, "learner_node.agent_params"),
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
    with pytest.raises(ValueError, match="is a folder, not a file"):
        load_config(tmp_path)
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"learner_node:\n  ros__parameters:\n    batch_size: 4 # \xff\n")
    with pytest.raises(ValueError, match="binary.yaml' is not UTF-8 text"):
        load_config(binary)


def test_a_key_written_twice_is_refused_not_silently_overwritten(tmp_path):
    twice = tmp_path / "twice.yaml"
    twice.write_text("learner_node:\n  ros__parameters:\n    batch_size: 4\n    batch_size: 8\n")
    with pytest.raises(ValueError, match="found the key 'batch_size' twice"):
        load_config(twice)
    assert load_yaml("a: &x {b: 1}\nc:\n  <<: *x\n  b: 2\n", "merge") == {"a": {"b": 1}, "c": {"b": 2}}


def test_an_exponent_without_a_dot_is_a_float_in_a_file_as_on_the_command_line(tmp_path):
    # PyYAML (YAML 1.1) alone reads 1e-4 as the string "1e-4", which the strict schema refuses
    mine = tmp_path / "mine.yaml"
    mine.write_text("learner_node:\n  ros__parameters:\n    agent_params:\n      actor_lr: 1e-4\n"
                    "      critic_lr: -2.5E+0\n      hidden_sizes: [16]\n")
    data = read_params_file(mine)["learner_node"]["ros__parameters"]["agent_params"]
    assert data == {"actor_lr": 1e-4, "critic_lr": -2.5, "hidden_sizes": [16]}
    assert load_yaml("[1e3, 1.5e-3, .5e1, '1e-4', 1e, e5, 10]", "test") == [1000.0, 1.5e-3, 5.0, "1e-4", "1e", "e5", 10]
    with pytest.raises(ValueError, match=r"^--set 'a=\[1,' is not valid YAML"):
        load_yaml("[1,", "--set 'a=[1,'")


# ---------------------------------------------------------------------------- base + overlay layering

# What the full method files held before they became config/base.yaml + overlays (commit 0ea181f). Every
# file shared these values (and per_alpha 0.4, now the report scheme's own, checked below) ...
FORMER_SHARED = {
    "sim_node.objects": "default", "sim_node.num_objects": 1,
    "actor_node.explore": True, "actor_node.sim_timeout_s": 5.0,
    "learner_node.seed": 0, "learner_node.episodes": 50_000, "learner_node.batch_size": 64,
    "learner_node.buffer_capacity": 100_000, "learner_node.warmup_steps": 1_000, "learner_node.updates_per_step": 1.0,
    "learner_node.per_scheme": "report", "learner_node.per_error_bound": 0.0, "learner_node.her_strategy": "final",
    "learner_node.her_k": 4, "learner_node.ger_min_successes": 5, "learner_node.ger_refit_every": 100,
    "learner_node.burn_in_file": "", "learner_node.burn_in_transitions": 10_000,
    "learner_node.checkpoint_every": 1_000, "learner_node.tensorboard": True,
    # ... and these were absent from every file (schema defaults then and now):
    "learner_node.her_only_failed": True, "learner_node.her_tolerance": 0.01,
    "learner_node.ger_burn_in_max_episodes": 2_000, "learner_node.torch_threads": 1,
}
_HIDDEN = {"hidden_sizes": [400, 300]}
_DDPG = {**_HIDDEN, "noise": "gaussian", "noise_sigma": 1.0}
# ... and differed in: action_type, height_hack, include_object_yaw, agent, agent_params, replay, her, ger_mode, ger_dim
FORMER_SPECIFIC = {
    "ddqn": ("discrete", True, False, "ddqn", _HIDDEN, "uniform", False, "none", 2),
    "ddqn_per": ("discrete", True, False, "ddqn", _HIDDEN, "per", False, "none", 2),
    "ddpg": ("continuous", True, False, "ddpg", _DDPG, "uniform", False, "none", 2),
    "ddpg_per": ("continuous", True, False, "ddpg", _DDPG, "per", False, "none", 2),
    "ddpg_her": ("continuous", True, False, "ddpg", _DDPG, "uniform", True, "none", 2),
    "ddpg_per_ger": ("continuous", True, False, "ddpg", _DDPG, "per", False, "prior", 2),
    "td3": ("continuous", True, False, "td3", {**_HIDDEN, "noise_sigma": 0.1}, "uniform", False, "none", 2),
    "sac": ("continuous", True, False, "sac", _HIDDEN, "uniform", False, "none", 2),
    "ddpg_per_ger_scratch": ("continuous", True, False, "ddpg", _DDPG, "per", False, "from_scratch", 2),
    "ddpg_per_ger_potential": ("continuous", True, False, "ddpg", _DDPG, "per", False, "potential", 2),
    "ddpg_per_ger_yaw": ("continuous", True, True, "ddpg", _DDPG, "per", False, "prior", 2),
    "ddpg_per_ger_3d": ("continuous", False, False, "ddpg", _DDPG, "per", False, "prior", 3),
}


def flat(config) -> dict:
    return {f"{section}.{key}": value for section, node in config.to_dict().items()
            for key, value in node["ros__parameters"].items()}


def former_values(method: str) -> dict:
    action, hack, yaw, agent, agent_params, replay, her, ger_mode, ger_dim = FORMER_SPECIFIC[method]
    return {**FORMER_SHARED, "sim_node.action_type": action, "sim_node.height_hack": hack,
            "sim_node.include_object_yaw": yaw, "learner_node.method": method, "learner_node.agent": agent,
            "learner_node.agent_params": agent_params, "learner_node.replay": replay, "learner_node.her": her,
            "learner_node.ger_mode": ger_mode, "learner_node.ger_dim": ger_dim}


def test_former_table_covers_every_method_but_the_newer_recipes():
    assert set(FORMER_SPECIFIC) == set(METHODS) - {"recipe", "recipe_sac"}


@pytest.mark.parametrize("method", list(FORMER_SPECIFIC))
def test_layered_method_file_gives_the_former_full_file(method):
    config = load_config(method_config_path(method))
    values = flat(config)
    new_keys = {"sim_node.physics": "exact", "learner_node.ger_min_sigma": 1e-3, "learner_node.per_alpha": 0.0,
                "learner_node.n_step": 1, "learner_node.burn_in_scripted": False, "learner_node.snapshot_every": 0,
                "sim_node.future_tolerance_s": 2.0, "actor_node.future_tolerance_s": 2.0,
                "actor_node.stall_timeout_s": 60.0, "actor_node.weights_session_timeout_s": 30.0,
                "actor_node.episodes_per_weights": 0, "sim_node.include_object_footprint": False,
                "sim_node.include_object_silhouette": False, "sim_node.include_object_height": False,
                "sim_node.include_object_heightmap": False, "learner_node.normalize_features": False,
                "learner_node.mirror_transitions": False}
    assert values == {**former_values(method), **new_keys}
    assert config.per_alpha == 0.4  # the former files' explicit 0.4 is the report scheme's own


def test_the_recipe_is_td3_with_its_documented_ingredients():
    config = load_config(method_config_path("recipe"))
    s, lc = config.sim, config.learner
    assert (lc.agent, lc.n_step, lc.updates_per_step, lc.warmup_steps, lc.episodes) == ("td3", 3, 4.0, 0, 1500)
    assert lc.burn_in_scripted and lc.burn_in_transitions == 5000 and not lc.burn_in_file
    assert lc.agent_params == {"hidden_sizes": [400, 300], "noise_sigma": 0.1, "critic_layer_norm": True}
    assert not s.include_object_yaw and s.include_object_footprint and s.physics == "fast"
    assert lc.snapshot_every == 100 and lc.replay == "uniform"
    assert config.actor.episodes_per_weights == 1


def test_the_sac_recipe_differs_from_the_recipe_in_its_agent_only():
    recipe, sac = flat(load_config(method_config_path("recipe"))), flat(load_config(method_config_path("recipe_sac")))
    differing = {key for key in recipe.keys() | sac.keys() if recipe.get(key) != sac.get(key)}
    assert differing == {"learner_node.method", "learner_node.agent", "learner_node.agent_params"}
    assert sac["learner_node.agent_params"] == {"hidden_sizes": [400, 300], "critic_layer_norm": True,
                                              "init_alpha": 0.01}


@pytest.mark.parametrize("method", list(METHODS))
def test_method_files_hold_only_what_differs_from_the_base(method):
    base = yaml.safe_load((CONFIG_DIR / "base.yaml").read_text())
    overlay = yaml.safe_load(method_config_path(method).read_text())
    for section, node in overlay.items():
        shared = base.get(section, {}).get("ros__parameters", {})
        for key, value in node["ros__parameters"].items():
            assert shared.get(key) != value, f"{method}: {section}.{key} repeats config/base.yaml"
    assert config_layers(method_config_path(method)) == [CONFIG_DIR / "base.yaml", method_config_path(method)]


def test_base_file_is_read_under_a_file_beside_it_and_merges_nested_keys(tmp_path):
    (tmp_path / "base.yaml").write_text("learner_node:\n  ros__parameters:\n    batch_size: 16\n"
                                        "    agent_params: {hidden_sizes: [8, 8]}\n")
    overlay = tmp_path / "mine.yaml"
    overlay.write_text("learner_node:\n  ros__parameters:\n    agent_params: {noise_sigma: 0.5}\n")
    config = load_config(overlay)
    assert config.learner.batch_size == 16
    assert config.learner.agent_params == {"hidden_sizes": [8, 8], "noise_sigma": 0.5}
    assert config_layers(tmp_path / "base.yaml") == [tmp_path / "base.yaml"]
    alone = tmp_path / "elsewhere" / "mine.yaml"
    alone.parent.mkdir()
    alone.write_text(overlay.read_text())
    assert load_config(alone).learner.batch_size == Config().learner.batch_size  # no base beside it


# ---------------------------------------------------------------------------- scheme-dependent defaults


def test_schaul_scheme_runs_with_its_own_alpha_and_beta_annealing():
    from kuka_rl.training.learning import make_buffer

    schaul = load_config(method_config_path("ddpg_per"), {"learner_node.per_scheme": "schaul"})
    assert schaul.per_alpha == 0.6
    buffer = make_buffer(schaul, 4, (3,), np.float32)
    assert (buffer.scheme, buffer.alpha, buffer.beta0) == ("schaul", 0.6, 0.4)
    buffer._num_samples = buffer.beta_steps  # the end of the schedule
    assert buffer.beta == 1.0
    report = make_buffer(load_config(method_config_path("ddpg_per")), 4, (3,), np.float32)
    assert (report.scheme, report.alpha) == ("report", 0.4)
    explicit = load_config(method_config_path("ddpg_per"), {"learner_node.per_scheme": "schaul",
                                                            "learner_node.per_alpha": 0.5})
    assert explicit.per_alpha == 0.5


def test_ger_min_sigma_reaches_the_ger():
    from kuka_rl.rewards import DEFAULT_MIN_SIGMA
    from kuka_rl.training.learning import make_ger

    assert make_ger(load_config(method_config_path("ddpg_per_ger"))).min_sigma == DEFAULT_MIN_SIGMA
    wide = load_config(method_config_path("ddpg_per_ger_3d"), {"learner_node.ger_min_sigma": 0.05})
    assert make_ger(wide).min_sigma == 0.05


# ---------------------------------------------------------------------------- the schema itself


@pytest.mark.parametrize(
    "override, message",
    [
        ({"learner_node.batch_size": 0}, "learner_node.batch_size must be >= 1, got 0"),
        ({"learner_node.her": 1}, "learner_node.her must be true or false, got 1"),
        ({"learner_node.ger_min_sigma": 0.0}, "learner_node.ger_min_sigma must be > 0"),
        ({"learner_node.per_error_bound": 0.001}, "learner_node.per_error_bound must be 0 (auto) or >= 0.01"),
        ({"learner_node.updates_per_step": float("nan")}, "learner_node.updates_per_step must be finite"),
        ({"sim_node.physics": "quick"},
         "sim_node.physics must be one of 'exact', 'fast' or 'fast_randomized', got 'quick'"),
        ({"learner_node.batch_sise": 3}, "learner_node.batch_sise is an unknown key; valid: method, "),
    ],
)
def test_messages_name_the_dotted_key(override, message):
    with pytest.raises(ValueError) as error:
        load_config(method_config_path("ddpg"), override)
    assert message in str(error.value)


def test_float_keys_take_ints_and_int_keys_refuse_bools_and_floats():
    config = load_config(method_config_path("ddpg"), {"actor_node.sim_timeout_s": 3, "learner_node.per_alpha": 1})
    assert config.actor.sim_timeout_s == 3.0 and isinstance(config.actor.sim_timeout_s, float)
    for value in (True, 64.0):
        with pytest.raises(ValueError, match="learner_node.batch_size must be an integer"):
            load_config(method_config_path("ddpg"), {"learner_node.batch_size": value})


def test_physics_key_defaults_to_exact_and_takes_fast():
    assert load_config(method_config_path("ddpg")).sim.physics == "exact"
    assert load_config(method_config_path("ddpg"), {"sim_node.physics": "fast"}).sim.physics == "fast"


def test_allowed_object_sets_are_the_envs():
    from kuka_rl.envs.objects import OBJECT_SETS

    assert typing.get_args(SimConfig.model_fields["objects"].annotation) == OBJECT_SETS


def test_node_params_validate_and_do_not_shadow_run_keys():
    for section, model in NODE_PARAMS.items():
        assert not set(model.model_fields) & set(SECTIONS[section].model_fields), section
    actor = validate_node_params("actor_node", {"actor_id": "arm0", "status_period_s": 2})
    assert (actor.actor_id, actor.seed, actor.episodes, actor.status_period_s) == ("arm0", -1, 0, 2.0)
    learner = validate_node_params("learner_node", {})
    assert (learner.out, learner.resume, learner.weights_every, learner.metrics_period_s) == (
        "runs/learner", False, 50, 1.0)
    for section, values, message in (
            ("actor_node", {"actor_id": "a b"}, "actor_node.actor_id must match"),
            ("actor_node", {"seed": -2}, "actor_node.seed must be >= -1, got -2"),
            ("learner_node", {"weights_every": 0}, "learner_node.weights_every must be >= 1, got 0"),
            ("sim_node", {"joint_names": ["J0", ""]}, "sim_node.joint_names must not hold an empty name"),
            ("sim_node", {"sead": 1}, "sim_node.sead is an unknown key")):
        with pytest.raises(ValueError) as error:
            validate_node_params(section, values)
        assert message in str(error.value)


def test_descriptions_cite_sources_the_repository_ships():
    for model in [*SECTIONS.values(), *NODE_PARAMS.values()]:
        for name, field in model.model_fields.items():
            assert field.description, name
            assert "DESIGN" not in field.description, name


@pytest.mark.parametrize("method", ["ddqn", "ddpg_her", "ddpg_per_ger"])
def test_mirror_transitions_need_continuous_actions_without_her_or_ger(method):
    with pytest.raises(ValueError, match="learner_node.mirror_transitions"):
        load_config(method_config_path(method), {"learner_node.mirror_transitions": True})
    recipe = load_config(method_config_path("recipe"), {"learner_node.mirror_transitions": True})
    assert recipe.learner.mirror_transitions
    with pytest.raises(ValueError, match="include_object_heightmap"):  # a height map's cells have no mirror image
        load_config(method_config_path("recipe"), {"learner_node.mirror_transitions": True,
                                                   "sim_node.include_object_heightmap": True})
