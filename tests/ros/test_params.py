"""declare_node on real rclpy nodes: typed descriptors generated from the schema, bad values refused naming
the key, and the launcher's layering (``--params-file`` base, then the method) equal to ``load_config``."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from kuka_rl.config import METHODS, NODE_PARAMS, SECTIONS, config_layers, load_config, method_config_path
from kuka_rl.devtools.launch import namespaced_params_file
from kuka_rl.ros.params import ParameterError, declare_node
from tests.ros.graph import new_domain_id

NAMESPACES = {"learner_node": "", "sim_node": "/arm0", "actor_node": "/arm0"}  # as kuka_rl launch starts them


@pytest.fixture(autouse=True)
def _local_only(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@contextlib.contextmanager
def ros(*args: str) -> Iterator[Context]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=new_domain_id(), signal_handler_options=SignalHandlerOptions.NO,
               args=["test", "--ros-args", *args] if args else ["test"])
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


def make_node(ctx: Context, section: str, **kwargs):
    return rclpy.create_node(section, namespace=NAMESPACES[section] or None, context=ctx,
                             start_parameter_services=False, enable_rosout=False, **kwargs)


def test_descriptors_are_typed_with_ranges_and_overrides_are_validated():
    config_path = method_config_path("ddpg_per_ger")
    with ros("-p", f"config:={config_path}", "-p", "batch_size:=8", "-p", "agent_params.noise_sigma:=1",
             "-p", "weights_every:=5") as ctx:
        node = make_node(ctx, "learner_node")
        config, own = declare_node(node, "learner_node")
        assert config.learner.batch_size == 8 and config.learner.method == "ddpg_per_ger"
        assert config.learner.agent_params == {"hidden_sizes": [400, 300], "noise": "gaussian", "noise_sigma": 1}
        assert (own.out, own.weights_every, own.metrics_period_s) == ("runs/learner", 5, 1.0)

        def describe(name):
            return node.describe_parameter(name)

        batch = describe("batch_size")
        assert batch.type == ParameterType.PARAMETER_INTEGER and batch.read_only and not batch.dynamic_typing
        assert "learner_node.batch_size" in batch.description
        assert (batch.integer_range[0].from_value, batch.integer_range[0].to_value) == (1, 2**63 - 1)
        alpha = describe("per_alpha")
        assert alpha.type == ParameterType.PARAMETER_DOUBLE
        assert (alpha.floating_point_range[0].from_value, alpha.floating_point_range[0].to_value) == (0.0, 1.0)
        sigma = describe("ger_min_sigma")
        assert sigma.floating_point_range[0].from_value > 0 and math.isinf(sigma.floating_point_range[0].to_value)
        assert describe("her").type == ParameterType.PARAMETER_BOOL and not describe("her").integer_range
        method = describe("method")
        assert method.type == ParameterType.PARAMETER_STRING and "ddpg_per_ger_3d" in method.additional_constraints
        assert describe("agent_params.hidden_sizes").type == ParameterType.PARAMETER_INTEGER_ARRAY
        assert describe("agent_params.noise_sigma").type == ParameterType.PARAMETER_DOUBLE
        assert node.get_parameter("agent_params.noise_sigma").value == 1.0  # the int override, as a double
        assert describe("resume").type == ParameterType.PARAMETER_BOOL
        assert describe("metrics_period_s").floating_point_range[0].from_value > 0
        assert node.get_parameter("batch_size").value == 8 and node.get_parameter("weights_every").value == 5
        names = {*SECTIONS["learner_node"].model_fields, *NODE_PARAMS["learner_node"].model_fields} - {"agent_params"}
        assert all(not describe(n).dynamic_typing and describe(n).read_only for n in names)
        node.destroy_node()


def test_sim_and_actor_own_parameters_from_parameter_overrides():
    with ros() as ctx:
        sim = make_node(ctx, "sim_node", parameter_overrides=[
            Parameter("seed", value=3), Parameter("publish_clock", value=False), Parameter("physics", value="fast")])
        config, own = declare_node(sim, "sim_node")
        assert (own.seed, own.publish_clock, own.joint_names) == (3, False, [])
        assert config.sim.physics == "fast"
        assert sim.describe_parameter("joint_names").type == ParameterType.PARAMETER_STRING_ARRAY
        assert sim.describe_parameter("seed").integer_range[0].from_value == 0
        assert "exact, fast" in sim.describe_parameter("physics").additional_constraints
        sim.destroy_node()
        actor = make_node(ctx, "actor_node", parameter_overrides=[
            Parameter("config", value=str(method_config_path("ddqn"))), Parameter("actor_id", value="left.arm")])
        config, own = declare_node(actor, "actor_node", require_file=True)
        assert config.discrete and (own.actor_id, own.seed, own.episodes) == ("left.arm", -1, 0)
        assert "matches" in actor.describe_parameter("actor_id").additional_constraints
        actor.destroy_node()


@pytest.mark.parametrize("section, args, message", [
    ("learner_node", ["-p", "batch_size:=0"], "learner_node.batch_size must be >= 1, got 0"),
    ("learner_node", ["-p", "batch_size:=3.0"], "learner_node.batch_size must be an integer, got 3.0"),
    ("learner_node", ["-p", "weights_every:=0"], "learner_node.weights_every must be >= 1, got 0"),
    ("learner_node", ["-p", "batch_sise:=3"], "learner_node has no parameter 'batch_sise'"),
    ("learner_node", ["-p", "agent_params.gama:=0.9"], "learner_node.agent_params.gama is not a ddpg hyperparameter"),
    ("sim_node", ["-p", "height_hack:=maybe"], "sim_node.height_hack must be true or false, got 'maybe'"),
    ("sim_node", ["-p", "seed:=-1"], "sim_node.seed must be >= 0, got -1"),
    ("actor_node", [], "parameter 'config' is required"),
    ("actor_node", ["-p", "config:=config/ddpg.yaml", "-p", "actor_id:=a b"], "actor_node.actor_id must match"),
    ("actor_node", ["-p", "config:=/nonexistent.yaml"], "'/nonexistent.yaml' does not exist"),
])
def test_bad_values_are_refused_naming_the_key(section, args, message):
    with ros(*args) as ctx:
        node = make_node(ctx, section)
        with pytest.raises(ParameterError) as error:
            declare_node(node, section, require_file=section == "actor_node")
        assert message in str(error.value)
        node.destroy_node()


def _python(value):
    return value if isinstance(value, str | bool | int | float) else list(value)


def _flat(config, section: str) -> dict:
    params = dict(config.to_dict()[section]["ros__parameters"])
    for key, value in params.pop("agent_params", {}).items():
        params[f"agent_params.{key}"] = value
    return params


@pytest.mark.parametrize("method", list(METHODS))
def test_ros_layering_of_base_and_method_file_equals_load_config(method, tmp_path):
    expected = load_config(method_config_path(method))
    layers = config_layers(method_config_path(method))
    assert len(layers) == 2  # config/base.yaml, then the method file
    files = []
    for k, layer in enumerate(layers):  # what kuka_rl launch passes: the /**/ rewrite of each layer, in order
        (tmp_path / str(k)).mkdir()
        files += ["--params-file", str(namespaced_params_file(layer, tmp_path / str(k)))]
    with ros(*files) as ctx:  # the params files alone: ROS's own merge of base then overlay
        for section in SECTIONS:
            node = make_node(ctx, section)
            given = {name: _python(p.value) for name, p in node._parameter_overrides.items()}
            want = _flat(expected, section)
            assert given == {name: want[name] for name in given}, section
            default = SECTIONS[section]().model_dump()
            assert all(want[key] == default[key] for key in default if key not in given and key != "agent_params")
            node.destroy_node()
    with ros(*files, "-p", f"config:={method_config_path(method)}") as ctx:  # what the nodes then build
        for section in SECTIONS:
            node = make_node(ctx, section)
            config, _ = declare_node(node, section, require_file=section == "actor_node")
            assert config == expected, section
            for name, value in _flat(expected, section).items():
                assert _python(node.get_parameter(name).value) == value, f"{section}.{name}"
            node.destroy_node()


def test_launcher_passes_the_base_then_the_method_file():
    import io

    from kuka_rl.devtools.launch import launch_graph

    out = io.StringIO()
    assert launch_graph(method_config_path("ddpg_per"), actors=1, dry_run=True, out=out) == 0
    for line in out.getvalue().splitlines():
        files = [arg for arg in line.split() if arg.endswith(".yaml") and "params_" in arg]
        assert [f.rsplit("/", 1)[-1] for f in files] == ["params_base.yaml", "params_ddpg_per.yaml"], line
