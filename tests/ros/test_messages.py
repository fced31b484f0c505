"""Conversions of the contract, no processes: the actor composes the in-process env's observation."""

import math
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point32, PolygonStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField

from kuka_rl.envs import KukaGraspEnv
from kuka_rl.ros import contract
from kuka_rl.ros.messages import (
    Episode,
    EpisodeLayout,
    MessageRejected,
    action_to_twist,
    cloud_from_msg,
    cloud_to_msg,
    decode_policy,
    encode_policy,
    episode_from_msg,
    episode_msg,
    episode_status_from_msg,
    footprint_from_msg,
    footprint_to_msg,
    footprint_top_z_from_msg,
    pose_msg,
    silhouette_from_msg,
    silhouette_to_msg,
    status_msg,
    twist_to_action,
    weights_from_msg,
    weights_msg,
)
from kuka_rl.ros.remote_arm import features_from_messages
from kuka_rl.task import (
    MAX_FOOTPRINT_SIDE,
    convex_hull,
    discrete_to_continuous,
    feature_names,
    footprint_rectangle,
)

STAMP = Time(sec=12, nanosec=345)


def _over_the_wire(msg):
    return deserialize_message(serialize_message(msg), type(msg))


def _composed(env: KukaGraspEnv, step: int) -> np.ndarray:
    ee, gripper_orn, obj, obj_orn = env.observed_poses
    footprint = silhouette = top_z = cloud = None
    if env.include_object_footprint:
        msg = _over_the_wire(footprint_to_msg(env.observed_footprint, STAMP, env.observed_top_z))
        footprint = footprint_from_msg(msg)
        if env.include_object_height:
            top_z = footprint_top_z_from_msg(msg)
    if env.include_object_silhouette:
        silhouette = silhouette_from_msg(_over_the_wire(silhouette_to_msg(env.observed_silhouette, STAMP)))
    if env.include_object_heightmap:
        cloud = cloud_from_msg(_over_the_wire(cloud_to_msg(env.observed_cloud, STAMP)))
    return features_from_messages(pose_msg(ee, gripper_orn, STAMP), pose_msg(obj, obj_orn, STAMP), step,
                                  env.include_object_yaw, footprint, silhouette, top_z, cloud)


@pytest.mark.parametrize(("include_object_footprint", "include_object_silhouette", "include_object_height",
                          "include_object_heightmap"),
                         [(False, False, False, False), (True, False, False, False), (True, True, False, False),
                          (True, True, True, False), (True, False, True, False), (True, True, False, True)])
@pytest.mark.parametrize("include_object_yaw", [False, True])
def test_actor_composes_the_in_process_observation(include_object_yaw, include_object_footprint,
                                                   include_object_silhouette, include_object_height,
                                                   include_object_heightmap):
    env = KukaGraspEnv(include_object_yaw=include_object_yaw, include_object_footprint=include_object_footprint,
                       include_object_silhouette=include_object_silhouette, include_object_height=include_object_height,
                       include_object_heightmap=include_object_heightmap)
    rng = np.random.default_rng(0)
    assert env.feature_names == feature_names(include_object_yaw, include_object_footprint, include_object_silhouette,
                                              include_object_height, include_object_heightmap)
    try:
        for episode in range(2):
            obs, info = env.reset(seed=episode)
            assert obs.shape == (len(env.feature_names),)
            assert np.array_equal(_composed(env, 0), obs)
            done = False
            while not done:
                obs, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 3))
                done = terminated or truncated
                assert np.array_equal(_composed(env, info["step"]), obs)  # exact, also at the grasp step
    finally:
        env.close()


def _rectangle(centre=(0.55, 0.02), length=0.12, width=0.05, yaw=0.4) -> np.ndarray:
    """A float32 footprint as the env makes it (``footprint_rectangle`` of a rotated point cloud)."""
    rng = np.random.default_rng(7)
    local = rng.uniform(-0.5, 0.5, (200, 2)) * (length, width)
    local[:4] = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]) * (length, width)
    c, s = math.cos(yaw), math.sin(yaw)
    return footprint_rectangle(local @ np.array([[c, s], [-s, c]]) + centre)


def test_footprint_round_trip_is_exact():
    rng = np.random.default_rng(0)
    for _ in range(200):
        length = rng.uniform(0.01, 0.3)
        corners = _rectangle(centre=rng.uniform(-1, 1, 2), length=length, width=length * rng.uniform(0.05, 1.0),
                             yaw=rng.uniform(-math.pi, math.pi))
        msg = _over_the_wire(footprint_to_msg(corners, STAMP))
        assert msg.header.frame_id == contract.WORLD_FRAME and msg.header.stamp == STAMP
        back = footprint_from_msg(msg)
        assert back.dtype == np.float32 and np.array_equal(back, corners)
    square = _rectangle(length=0.05, width=0.05)  # a square, and the short side first: both are rectangles
    assert np.array_equal(footprint_from_msg(footprint_to_msg(square, STAMP)), square)
    short_first = np.roll(_rectangle(), 1, axis=0)
    assert np.array_equal(footprint_from_msg(footprint_to_msg(short_first, STAMP)), short_first)


def test_the_footprint_carries_the_object_height_exactly_and_refuses_one_out_of_range():
    corners = _rectangle()
    for top_z in (float(np.float32(-0.1234567)), 0.0, float(np.float32(0.31))):
        msg = _over_the_wire(footprint_to_msg(corners, STAMP, top_z))
        assert footprint_top_z_from_msg(msg) == top_z and np.array_equal(footprint_from_msg(msg), corners)
    msg = footprint_to_msg(corners, STAMP, -0.1)
    msg.polygon.points[2].z = -0.05  # a camera's corners at different heights: the highest counts
    assert footprint_top_z_from_msg(msg) == pytest.approx(-0.05)
    msg.polygon.points[1].z = contract.MAX_TOP_Z_M * 1.01
    with pytest.raises(MessageRejected) as error:
        footprint_top_z_from_msg(msg)
    assert error.value.reason == "range"


def _footprint_msg(corners) -> PolygonStamped:
    msg = footprint_to_msg(_rectangle(), STAMP)
    msg.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in corners]
    return msg


@pytest.mark.parametrize(("reason", "corners"), [
    ("size", _rectangle()[:3]),
    ("size", np.concatenate([_rectangle(), _rectangle()[:1]])),
    ("size", np.zeros((0, 2))),
    ("non_finite", np.where([[True, True], [False, True], [True, True], [True, True]], _rectangle(), np.nan)),
    ("non_finite", np.where([[True, True], [True, True], [True, False], [True, True]], _rectangle(), np.inf)),
    ("shape", _rectangle()[[0, 1, 3, 2]]),  # a rectangle's corners out of order: a bow tie
    ("shape", _rectangle() + [[0.0, 0.0], [0.0, 0.0], [0.01, 0.0], [0.01, 0.0]]),  # a parallelogram
    ("shape", _rectangle() + [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.002, 0.0]]),  # a corner moved 2 mm
    ("range", _rectangle(length=MAX_FOOTPRINT_SIDE * 1.01, width=0.05)),
    ("range", _rectangle(length=1e6, width=1e5)),
])
def test_malformed_footprints_are_rejected_with_their_reason(reason, corners):
    with pytest.raises(MessageRejected) as error:
        footprint_from_msg(_over_the_wire(_footprint_msg(corners)))
    assert error.value.reason == reason


def test_silhouette_round_trip_is_exact_and_any_outline_gives_its_hull():
    rng = np.random.default_rng(1)
    for _ in range(50):
        hull = convex_hull(rng.uniform(-0.06, 0.06, (40, 2)) + rng.uniform(-1, 1, 2))
        back = silhouette_from_msg(_over_the_wire(silhouette_to_msg(hull, STAMP)))
        assert back.dtype == np.float32 and np.array_equal(back, hull)
        shuffled = silhouette_to_msg(np.vstack([rng.permutation(hull), hull.mean(axis=0)]), STAMP)  # + an inside point
        assert np.array_equal(silhouette_from_msg(shuffled), hull)
    assert silhouette_from_msg(silhouette_to_msg(np.float32([[0.5, 0.1]]), STAMP)).shape == (1, 2)


def _silhouette_msg(points, frame=contract.WORLD_FRAME) -> PolygonStamped:
    msg = silhouette_to_msg(np.zeros((0, 2)), STAMP)
    msg.header.frame_id = frame
    msg.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in points]
    return msg


@pytest.mark.parametrize(("reason", "msg"), [
    ("frame", _silhouette_msg([[0.5, 0.0], [0.6, 0.0], [0.55, 0.05]], frame="camera")),
    ("size", _silhouette_msg([])),
    ("size", _silhouette_msg(np.zeros((contract.MAX_SILHOUETTE_POINTS + 1, 2)))),
    ("non_finite", _silhouette_msg([[0.5, 0.0], [np.nan, 0.0], [0.55, 0.05]])),
    ("range", _silhouette_msg([[0.5, 0.0], [0.5 + MAX_FOOTPRINT_SIDE, 0.1], [0.55, 0.05]])),
])
def test_malformed_silhouettes_are_rejected_with_their_reason(reason, msg):
    with pytest.raises(MessageRejected) as error:
        silhouette_from_msg(_over_the_wire(msg))
    assert error.value.reason == reason


def test_cloud_round_trip_is_exact_and_extra_fields_are_skipped():
    rng = np.random.default_rng(2)
    points = rng.uniform(-0.06, 0.06, (300, 3)).astype(np.float32) + np.float32([0.55, 0.0, -0.15])
    back = cloud_from_msg(_over_the_wire(cloud_to_msg(points, STAMP)))
    assert back.dtype == np.float32 and np.array_equal(back, points)
    assert cloud_from_msg(cloud_to_msg(np.zeros((0, 3)), STAMP)).shape == (0, 3)  # nothing seen: no points
    wide = _cloud_msg(points, point_step=16)  # a camera's x, y, z, rgb
    wide.fields.append(PointField(name="rgb", offset=12, datatype=PointField.FLOAT32, count=1))
    assert np.array_equal(cloud_from_msg(_over_the_wire(wide)), points)


def _cloud_msg(points, point_step=12, frame=contract.WORLD_FRAME) -> PointCloud2:
    """A cloud of ``points`` with ``point_step`` bytes a point (x, y, z first), in ``frame``."""
    msg = cloud_to_msg(np.zeros((0, 3)), STAMP)
    xyz = np.ascontiguousarray(np.asarray(points, dtype="<f4").reshape(-1, 3))
    raw = np.zeros((len(xyz), point_step), dtype=np.uint8)
    raw[:, :12] = xyz.view(np.uint8).reshape(len(xyz), 12)
    msg.header.frame_id, msg.width, msg.point_step = frame, len(xyz), point_step
    msg.row_step, msg.data = point_step * len(xyz), raw.tobytes()
    return msg


def _with(msg, **fields):
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


_POINTS = [[0.5, 0.0, -0.15], [0.55, 0.02, -0.16]]


@pytest.mark.parametrize(("reason", "msg"), [
    ("frame", _cloud_msg(_POINTS, frame="camera_depth_optical_frame")),
    ("layout", _with(_cloud_msg(_POINTS), is_bigendian=True)),
    ("layout", _with(_cloud_msg(_POINTS), fields=[PointField(name=n, offset=o, datatype=PointField.FLOAT64, count=1)
                                                  for n, o in (("x", 0), ("y", 8), ("z", 16))])),
    ("layout", _with(_cloud_msg(_POINTS), fields=[])),
    ("size", _cloud_msg(np.zeros((contract.MAX_CLOUD_POINTS + 1, 3)))),
    ("size", _with(_cloud_msg(_POINTS), width=3)),  # the header says more points than the data holds
    ("size", _with(_cloud_msg(_POINTS), point_step=8, row_step=16)),
    ("size", _with(_cloud_msg(_POINTS), height=2)),
    ("non_finite", _cloud_msg([[0.5, 0.0, np.nan], [0.55, 0.02, -0.16]])),
    ("range", _cloud_msg([[0.5, 0.0, -0.15], [0.5, 0.0, -0.15 + 2 * MAX_FOOTPRINT_SIDE]])),
])
def test_malformed_clouds_are_rejected_with_their_reason(reason, msg):
    with pytest.raises(MessageRejected) as error:
        cloud_from_msg(_over_the_wire(msg))
    assert error.value.reason == reason


def test_a_footprint_in_another_frame_is_rejected():
    msg = footprint_to_msg(_rectangle(), STAMP)
    msg.header.frame_id = "camera"
    with pytest.raises(MessageRejected) as error:
        footprint_from_msg(msg)
    assert error.value.reason == "frame"
    msg.header.frame_id = contract.WORLD_FRAME
    msg.polygon.points[2].z = float("nan")  # z is not used, but a NaN anywhere is a broken message
    with pytest.raises(MessageRejected, match="non_finite"):
        footprint_from_msg(msg)


def test_twist_round_trip_and_validation():
    for hack, action in ((True, [0.5, -1.0, 0.25]), (False, [0.1, 0.2, -0.3, 1.0])):
        msg = action_to_twist(action, hack, STAMP)
        assert msg.header.frame_id == contract.WORLD_FRAME and msg.header.stamp == STAMP
        np.testing.assert_allclose(twist_to_action(msg, hack), action, atol=1e-12)
    msg = action_to_twist([1.0, 0.0, 0.0], True, STAMP)
    assert math.isclose(msg.twist.linear.x, 0.18) and math.isclose(msg.twist.linear.z, -0.18)
    msg.twist.linear.x = 10.0  # too fast: clipped to one unit action
    assert twist_to_action(msg, True)[0] == 1.0
    msg.twist.angular.z = float("nan")
    with pytest.raises(MessageRejected) as error:
        twist_to_action(msg, True)
    assert error.value.reason == "non_finite"
    msg = action_to_twist([0, 0, 0], True, STAMP)
    msg.header.frame_id = "base_link"
    with pytest.raises(MessageRejected, match="frame"):
        twist_to_action(msg, True)


def test_float32_actions_survive_the_twist_round_trip_bit_for_bit():
    """sim_node casts the command back to float32, the agent's dtype: the env sees the same action."""
    actions = np.random.default_rng(3).uniform(-1, 1, (2000, 3)).astype(np.float32)
    back = np.stack([twist_to_action(action_to_twist(a, True, STAMP), True) for a in actions]).astype(np.float32)
    assert np.array_equal(back, actions)


def test_discrete_actions_map_exactly_to_continuous_ones():
    discrete = KukaGraspEnv(action_type="discrete")
    continuous = KukaGraspEnv(action_type="continuous")
    try:
        a, _ = discrete.reset(seed=5)
        b, _ = continuous.reset(seed=5)
        for index in (2, 4, 6, 0, 1):
            a, ra, *_ = discrete.step(index)
            b, rb, *_ = continuous.step(np.asarray(discrete_to_continuous(index, True)))
            assert np.array_equal(a, b) and ra == rb
    finally:
        discrete.close()
        continuous.close()
    with pytest.raises(ValueError):
        discrete_to_continuous(7, True)


def _episode(t=3, obs_dim=8, object_id=3) -> Episode:
    rng = np.random.default_rng(1)
    done = np.zeros(t, dtype=np.float32)
    done[-1] = 1
    return Episode(obs=rng.normal(size=(t, obs_dim)).astype(np.float32),
                   action=rng.uniform(-1, 1, (t, 3)).astype(np.float32),
                   reward=np.array([0, 0, 1][-t:], dtype=np.float32),
                   next_obs=rng.normal(size=(t, obs_dim)).astype(np.float32), done=done, object_id=object_id,
                   final_rel=np.array([0.01, -0.02, 0.03]), actor_id="arm0", seq=7, session="0")


def test_episode_message_round_trip_and_rejects():
    layout, known = EpisodeLayout(8, 3), {3, 4}
    ep = _episode()
    ep.session = "beef01"
    back = episode_from_msg(episode_msg(ep), layout, known)
    assert (back.stream, back.seq, back.object_id, back.success) == ("arm0/beef01", 7, 3, True)
    for key in ("obs", "action", "reward", "next_obs", "done"):
        np.testing.assert_array_equal(getattr(back, key), getattr(ep, key))
    np.testing.assert_allclose(back.final_rel, ep.final_rel, atol=1e-7)

    def reason(msg, **kw):
        with pytest.raises(MessageRejected) as error:
            episode_from_msg(msg, layout, known, **kw)
        return error.value.reason

    short = episode_msg(ep)
    short.data = short.data[:-1]
    assert reason(short) == "length"
    nan = episode_msg(ep)
    nan.data[5] = float("nan")
    assert reason(nan) == "non_finite"
    assert reason(episode_msg(_episode(object_id=99))) == "unknown_object"
    assert reason(episode_msg(_episode(obs_dim=9))) == "fields"
    bad_label = episode_msg(ep)
    bad_label.layout.dim[0].label = "rows"
    assert reason(bad_label) == "layout"
    assert reason(episode_msg(ep), discrete_actions=7) == "action"


def test_implausible_episodes_are_rejected():
    """Finite is not enough: features outside the task's bounds, non-grasp rewards or a final_rel that is not the
    last observation's would poison the learner (one episode of 3e38s did)."""
    from kuka_rl.envs.scripted import scripted_action
    from kuka_rl.ros.messages import check_plausible
    from kuka_rl.task import feature_names
    from kuka_rl.training.episode import rollout

    env = KukaGraspEnv()
    try:
        ep, _ = rollout(env, lambda obs: scripted_action(obs, True), seed=3)
    finally:
        env.close()
    names = feature_names()
    check_plausible(ep, names)  # a real episode passes

    def rejected(**change) -> str:
        bad = Episode(**{**ep.__dict__, **{k: v.copy() if isinstance(v, np.ndarray) else v for k, v in
                                           ep.__dict__.items()}})
        for key, edit in change.items():
            edit(getattr(bad, key))
        with pytest.raises(MessageRejected) as error:
            check_plausible(bad, names)
        return error.value.reason

    assert rejected(obs=lambda a: a.__setitem__((0, 0), 3e38)) == "implausible"
    assert rejected(next_obs=lambda a: a.__setitem__((0, 7), 2.0)) == "implausible"  # steps_left above 1
    assert rejected(reward=lambda a: a.__setitem__(0, 0.5)) == "implausible"
    assert rejected(final_rel=lambda a: a.__setitem__(0, a[0] + 0.01)) == "implausible"


def test_status_and_weights_messages():
    values = {"episode": 2, "step": 3, "reward": 0.0, "done": False, "grasp_success": False, "object_id": 4}
    status = episode_status_from_msg(status_msg(contract.EPISODE_STATUS_NAME, values, STAMP))
    assert (status.step, status.done, status.object_id) == (3, False, 4)
    with pytest.raises(MessageRejected):
        episode_status_from_msg(status_msg(contract.EPISODE_STATUS_NAME, {"step": 1}, STAMP))
    import torch

    payload = encode_policy({"actor.w": torch.ones(2, 3)}, 5, "ddpg")
    version, data = weights_from_msg(weights_msg(payload, 5))
    assert version == 5 and torch.equal(decode_policy(data)["actor.w"], torch.ones(2, 3))
    with pytest.raises(MessageRejected):
        decode_policy(b"not safetensors")


def test_contract_table_names_every_endpoint():
    table = contract.markdown_table()
    for endpoint in contract.CONTRACT:
        assert f"`{endpoint.name}`" in table
    assert "transient_local" in table  # the latched weights


def test_parameters_come_from_params_files_for_namespaced_nodes_and_nested_agent_params(tmp_path, monkeypatch):
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from kuka_rl.ros.params import ParameterError, declare_config
    from tests.ros.graph import new_domain_id

    params = tmp_path / "p.yaml"  # the launcher's rewrite: /**/<node> keys reach namespaced nodes
    params.write_text("/**/learner_node:\n  ros__parameters:\n    episodes: 7\n"
                      "    agent_params: {hidden_sizes: [24, 12], noise_sigma: 0.3}\n")
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=new_domain_id(), signal_handler_options=SignalHandlerOptions.NO,
               args=["x", "--ros-args", "--params-file", str(params), "-p", f"config:={params}", "-p",
                     "batch_size:=8"])
    try:
        node = rclpy.create_node("learner_node", namespace="/a", context=ctx)
        config = declare_config(node, "learner_node")
        assert (config.learner.episodes, config.learner.batch_size) == (7, 8)
        assert config.learner.agent_params == {"hidden_sizes": [24, 12], "noise_sigma": 0.3}
        descriptor = node.describe_parameter("batch_size")
        assert "learner_node.batch_size" in descriptor.description and descriptor.read_only
        node.destroy_node()
        bare = rclpy.create_node("actor_node", context=ctx, use_global_arguments=False)  # no -p config:=
        with pytest.raises(ParameterError, match="'config' is required"):
            declare_config(bare, "actor_node", require_file=True)
        bare.destroy_node()
    finally:
        ctx.try_shutdown()


def test_the_interfaces_doc_shows_the_contract_table_of_the_code():
    from kuka_rl.ros.contract import markdown_table

    doc = (Path(__file__).resolve().parents[2] / "docs" / "interfaces.md").read_text()
    assert markdown_table().strip() in doc, "docs/interfaces.md: paste kuka_rl.ros.contract.markdown_table()"
