"""KukaGraspEnv: API conformance, spaces, determinism, feature semantics, splits, validation."""

from collections import Counter

import numpy as np
import pybullet as p
import pytest
from gymnasium.utils.env_checker import check_env

from kuka_rl.envs import DEFAULT_OBJECT_IDS, KukaGraspEnv, held_out_ids, train_split_ids
from kuka_rl.envs.scripted import scripted_action
from kuka_rl.task import feature_names as env_feature_names


def run_episode(env, policy, seed):
    obs, info = env.reset(seed=seed)
    trajectory = [obs]
    rewards = []
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        trajectory.append(obs)
        rewards.append(reward)
        done = terminated or truncated
    return np.stack(trajectory), rewards, info


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"action_type": "discrete"},
        {"height_hack": False},
        {"height_hack": False, "action_type": "discrete"},
        {"include_object_yaw": True},
        {"include_object_yaw": True, "include_object_footprint": True},
        {"include_object_footprint": True, "include_object_silhouette": True},
        {"include_object_footprint": True, "include_object_heightmap": True},
        {"observation": "image"},
    ],
    ids=["cont-hack", "disc-hack", "cont-nohack", "disc-nohack", "yaw", "footprint", "silhouette", "heightmap",
         "image"],
)
def test_gymnasium_check_env(kwargs):
    env = KukaGraspEnv(**kwargs)
    try:
        check_env(env, skip_render_check=True)
    finally:
        env.close()


def test_action_spaces_follow_height_hack():
    spaces = {}
    for hack in (True, False):
        for kind in ("continuous", "discrete"):
            env = KukaGraspEnv(height_hack=hack, action_type=kind)
            spaces[hack, kind] = env.action_space
            env.close()
    assert spaces[True, "continuous"].shape == (3,)
    assert spaces[False, "continuous"].shape == (4,)
    assert spaces[True, "discrete"].n == 7
    assert spaces[False, "discrete"].n == 9


def test_image_observation_shape():
    env = KukaGraspEnv(observation="image")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (48, 48, 3) and obs.dtype == np.uint8
    assert obs.std() > 0  # a real picture, not a blank frame
    env.close()


def test_same_seed_and_actions_give_same_episode(env):
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(8, 3))
    other = KukaGraspEnv()

    def actions_policy():
        it = iter(actions)
        return lambda obs: next(it)

    a = run_episode(env, actions_policy(), seed=123)
    run_episode(env, actions_policy(), seed=7)  # a different episode in between
    b = run_episode(env, actions_policy(), seed=123)
    c = run_episode(other, actions_policy(), seed=123)
    other.close()
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[0], c[0])
    assert a[1] == b[1] == c[1]


def test_different_seeds_give_different_starts(env):
    first, _ = env.reset(seed=1)
    second, _ = env.reset(seed=2)
    assert not np.array_equal(first, second)


def test_feature_semantics_match_the_simulator(env):
    obs, info = env.reset(seed=5)
    obs, *_ = env.step(np.array([0.5, -0.3, 0.2]))
    names = env.feature_names
    ee = env.arm.end_effector_position()
    obj = p.getBasePositionAndOrientation(env._object_uids[0], physicsClientId=env._client)[0]
    f = dict(zip(names, obs, strict=True))
    assert f["gripper_x"] == pytest.approx(ee[0], abs=1e-6)
    assert f["gripper_z"] == pytest.approx(ee[2], abs=1e-6)
    assert f["object_dx"] == pytest.approx(obj[0] - ee[0], abs=1e-6)
    assert f["object_dy"] == pytest.approx(obj[1] - ee[1], abs=1e-6)
    assert f["object_dz"] == pytest.approx(obj[2] - ee[2], abs=1e-6)
    assert f["steps_left"] == pytest.approx(7 / 8)


def test_feature_names_are_documented_and_required():
    env = KukaGraspEnv(include_object_yaw=True)
    names = env.feature_names
    env.close()
    for required in ("gripper_x", "gripper_y", "gripper_z", "gripper_yaw", "object_dx", "object_dy", "object_dz"):
        assert required in names
    assert "object_yaw_sin" in names and "object_yaw_cos" in names
    assert len(names) == len(set(names))


def test_info_carries_what_ger_needs(env):
    obs, info = env.reset(seed=3)
    assert info["object_id"] in DEFAULT_OBJECT_IDS
    assert info["rel_x"] == pytest.approx(float(obs[env.feature_names.index("object_dx")]))
    _, _, _, _, info = env.step(np.zeros(3))
    assert set(info) >= {"object_id", "grasp_success", "rel_x", "rel_y", "rel_z"}


def test_height_hack_lowers_gripper_every_step(env):
    obs, _ = env.reset(seed=0)
    z = [obs[2]]
    for _ in range(3):
        obs, *_ = env.step(np.zeros(3))
        z.append(obs[2])
    assert all(b < a - 0.03 for a, b in zip(z, z[1:], strict=False))


def test_without_height_hack_the_policy_controls_height():
    env = KukaGraspEnv(height_hack=False)
    obs, _ = env.reset(seed=0)
    z0 = obs[2]
    for _ in range(3):
        obs, *_ = env.step(np.array([0.0, 0.0, 0.0, 0.0]))
    assert abs(obs[2] - z0) < 0.03  # dz = 0 holds the height
    env.close()


def test_episode_ends_within_max_steps_and_reward_is_binary(env):
    rng = np.random.default_rng(1)
    for seed in range(3):
        _, rewards, _ = run_episode(env, lambda obs: rng.uniform(-1, 1, 3), seed)
        assert len(rewards) <= 8
        assert all(r in (0.0, 1.0) for r in rewards)


def test_splits_are_disjoint_and_complete():
    train, test = set(train_split_ids()), set(held_out_ids())
    assert not train & test
    assert len(train) == 900 and len(test) == 100
    assert all(i % 10 == 0 for i in test)
    assert set(DEFAULT_OBJECT_IDS) <= train


def test_train100_is_the_first_hundred_training_objects_with_the_default_ten():
    from kuka_rl.envs.objects import resolve_object_ids

    ids = resolve_object_ids("train100")
    assert len(ids) == 100 and ids == train_split_ids()[:100] and ids[-1] == 111
    assert set(DEFAULT_OBJECT_IDS) <= set(ids) and not set(ids) & set(held_out_ids())


def test_mix_draws_the_default_ten_half_the_time_from_the_training_split():
    from kuka_rl.envs.objects import MIX_DEFAULT_SHARE, object_draws, resolve_object_ids

    draws = object_draws("mix")
    assert resolve_object_ids("mix") == train_split_ids() and set(draws) == set(train_split_ids())
    assert sum(d in DEFAULT_OBJECT_IDS for d in draws) / len(draws) == MIX_DEFAULT_SHARE
    assert all(object_draws(s) == resolve_object_ids(s) for s in ("default", "train100", "train", "test"))
    env = KukaGraspEnv(objects="mix")
    try:
        rng = np.random.default_rng(0)
        drawn = [env.sample_drops(rng)[0][0] for _ in range(2000)]
    finally:
        env.close()
    share = np.mean([d in DEFAULT_OBJECT_IDS for d in drawn])
    assert abs(share - 0.5) < 0.05 and len(set(drawn) - set(DEFAULT_OBJECT_IDS)) > 500


def test_mix_flat_draws_the_flat_objects_three_times_as_often_as_the_mix():
    from kuka_rl.envs.objects import (
        FLAT_DRAW_WEIGHT,
        MIX_DEFAULT_SHARE,
        is_flat_object,
        object_draws,
        object_extents,
        resolve_object_ids,
    )

    assert object_extents(578)[0] < 0.01 and is_flat_object(578) and not is_flat_object(4)  # a stick; a block
    assert object_extents(168) is None and not is_flat_object(168)  # its mesh has no finite vertex
    assert resolve_object_ids("mix_flat") == train_split_ids()
    mix, flat_mix = Counter(object_draws("mix")), Counter(object_draws("mix_flat"))
    assert set(flat_mix) == set(train_split_ids())
    others = [i for i in train_split_ids() if i not in DEFAULT_OBJECT_IDS]
    flat = [i for i in others if is_flat_object(i)]
    assert 150 < len(flat) < 400
    assert all(flat_mix[i] == FLAT_DRAW_WEIGHT * mix[i] == FLAT_DRAW_WEIGHT for i in flat)
    assert all(flat_mix[i] == 1 for i in others if i not in flat)
    share = sum(flat_mix[i] for i in DEFAULT_OBJECT_IDS) / sum(flat_mix.values())
    assert abs(share - MIX_DEFAULT_SHARE) < 0.005


def test_training_env_never_draws_test_objects(train_env):
    test = set(held_out_ids())
    seen = set()
    for seed in range(40):
        _, info = train_env.reset(seed=seed)
        seen.add(info["object_id"])
    assert seen and not seen & test


def test_test_env_draws_only_test_objects():
    env = KukaGraspEnv(objects="test")
    ids = {env.reset(seed=s)[1]["object_id"] for s in range(10)}
    env.close()
    assert ids <= set(held_out_ids())


def test_scripted_policy_beats_random(env):
    episodes = 12
    rng = np.random.default_rng(0)
    scripted = sum(run_episode(env, scripted_action, 1000 + s)[1][-1] for s in range(episodes)) / episodes
    random = sum(run_episode(env, lambda o: rng.uniform(-1, 1, 3), 1000 + s)[1][-1] for s in range(episodes))
    random /= episodes
    assert scripted >= 0.5
    assert scripted >= random + 0.25


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"objects": [5000]}, "unknown object"),
        ({"objects": [10]}, "held-out test split"),
        ({"objects": "everything"}, "unknown object set"),
        ({"objects": []}, "empty"),
        ({"objects": [1, 1]}, "duplicates"),
        ({"action_type": "joint"}, "unknown action_type"),
        ({"observation": "depth"}, "unknown observation"),
        ({"num_objects": 0}, "num_objects"),
        ({"num_objects": 1.5}, "num_objects"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_bad_constructor_arguments_raise_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        KukaGraspEnv(**kwargs)


@pytest.mark.parametrize("action", [np.array([np.nan, 0, 0]), np.zeros(4), "left"])
def test_bad_continuous_actions_raise_value_error(env, action):
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(action)


@pytest.mark.parametrize("action", [7, -1, 2.5])
def test_bad_discrete_actions_raise_value_error(action):
    env = KukaGraspEnv(action_type="discrete")
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(action)
    env.close()


def test_num_objects_places_several_objects():
    env = KukaGraspEnv(num_objects=3)
    _, info = env.reset(seed=0)
    assert len(info["object_ids"]) == 3 and len(env._object_uids) == 3
    env.close()


def test_reset_can_replay_a_scene(env):
    drops = [(3, (0.55, 0.05, 0.15), (0.0, 0.0, 0.7071068, 0.7071068))]
    first, info = env.reset(seed=1, options={"drops": drops})
    again, _ = env.reset(seed=2, options={"drops": drops})
    assert info["object_id"] == 3
    np.testing.assert_array_equal(first, again)


@pytest.mark.parametrize(
    "drops, message",
    [
        ([(10, (0.5, 0.0, 0.15), (0, 0, 0, 1))], "not in this env's object set"),
        ([(3, (0.5, 0.0), (0, 0, 0, 1))], "bad pose"),
        ([(3, (0.5, np.nan, 0.15), (0, 0, 0, 1))], "bad pose"),
        ([], "has 0 objects"),
        ("nonsense", "must be a list"),
    ],
)
def test_bad_scene_options_raise_value_error(env, drops, message):
    with pytest.raises(ValueError, match=message):
        env.reset(options={"drops": drops})


def test_footprint_is_the_settled_mesh_seen_from_above():
    from kuka_rl.envs.objects import object_mesh_vertices
    from kuka_rl.task import FOOTPRINT_FEATURES, rectangle_geometry

    env = KukaGraspEnv(include_object_yaw=True, include_object_footprint=True)
    try:
        for seed in (1, 2, 3):
            obs, info = env.reset(seed=seed)
            position, orientation = p.getBasePositionAndOrientation(env._object_uids[0], physicsClientId=env._client)
            rotation = np.asarray(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
            xy = (object_mesh_vertices(info["object_id"]) @ rotation.T + position)[:, :2]
            cx, cy, yaw, length, width = rectangle_geometry(env.observed_footprint)
            axis = np.array([np.cos(yaw), np.sin(yaw)])
            along, across = (xy - (cx, cy)) @ axis, (xy - (cx, cy)) @ (-axis[1], axis[0])
            # every vertex inside the rectangle, touching its sides: the tightest box along those axes
            assert (along.max(), -along.min()) == pytest.approx((length / 2, length / 2), abs=1e-6)
            assert (across.max(), -across.min()) == pytest.approx((width / 2, width / 2), abs=1e-6)
            assert 0 < width <= length < 0.3
            f = dict(zip(env.feature_names, obs, strict=True))
            ee = env.arm.end_effector_position()
            assert f["footprint_dx"] == pytest.approx(cx - ee[0], abs=1e-6)
            assert f["footprint_length"] == pytest.approx(length, abs=1e-6)
            assert set(FOOTPRINT_FEATURES) <= set(env.feature_names)
    finally:
        env.close()


def test_silhouette_is_the_hull_of_the_mesh_seen_from_above():
    from kuka_rl.envs.objects import object_mesh_vertices
    from kuka_rl.task import SILHOUETTE_FEATURES, convex_hull, silhouette_features, yaw_from_quaternion

    env = KukaGraspEnv(include_object_footprint=True, include_object_silhouette=True)
    try:
        for seed in (1, 2):
            obs, info = env.reset(seed=seed)
            position, orientation = p.getBasePositionAndOrientation(env._object_uids[0], physicsClientId=env._client)
            rotation = np.asarray(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
            xy = (object_mesh_vertices(info["object_id"]) @ rotation.T + position)[:, :2]
            np.testing.assert_array_equal(env.observed_silhouette, convex_hull(xy))
            hull = env.observed_silhouette.astype(np.float64)
            assert len(hull) >= 3 and np.isin(hull, xy.astype(np.float32)).all()  # hull points are mesh points
            f = dict(zip(env.feature_names, obs, strict=True))
            _, gripper_orientation = env.arm.gripper_pose()
            expected = silhouette_features(env.observed_silhouette, env.observed_footprint,
                                           yaw_from_quaternion(gripper_orientation))
            assert [f[n] for n in SILHOUETTE_FEATURES] == pytest.approx(expected, abs=1e-6)
            assert max(f[n] for n in SILHOUETTE_FEATURES[2:]) <= f["footprint_width"] + 1e-6  # cuts fit the box
    finally:
        env.close()
    with pytest.raises(ValueError, match="need the footprint"):
        KukaGraspEnv(include_object_silhouette=True)


def _step_side_by_side(env, plain_env) -> tuple[np.ndarray, np.ndarray, bool]:
    """One step of both envs with the same action: (obs, plain obs, done); the extra features change no reward."""
    action = np.float32([0.3, -0.2, 0.5])
    (obs, reward, done, _, _), (plain, reward_plain, *_) = env.step(action), plain_env.step(action)
    assert reward == reward_plain
    return obs, plain, done


def test_object_height_is_the_mesh_top_above_the_end_effector_and_changes_nothing_else():
    from kuka_rl.envs.objects import object_mesh_vertices

    with_height = KukaGraspEnv(objects="test", include_object_footprint=True, include_object_height=True)
    without = KukaGraspEnv(objects="test", include_object_footprint=True)
    heights = []
    try:
        for seed in (1, 2, 3, 4):
            obs, info = with_height.reset(seed=seed)
            plain, _ = without.reset(seed=seed)
            for _ in range(8):
                uid = with_height._object_uids[0]
                position, orientation = p.getBasePositionAndOrientation(uid, physicsClientId=with_height._client)
                rotation = np.asarray(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
                vertices = object_mesh_vertices(info["object_id"])
                top = (vertices[np.isfinite(vertices).all(axis=1)] @ rotation.T + position)[:, 2].max()
                f = dict(zip(with_height.feature_names, obs, strict=True))
                assert with_height.observed_top_z == pytest.approx(top, abs=1e-6)
                assert f["object_top_dz"] == pytest.approx(top - with_height.arm.end_effector_position()[2], abs=1e-6)
                assert np.array_equal(np.delete(obs, with_height.feature_names.index("object_top_dz")), plain)
                heights.append(top)
                obs, plain, done = _step_side_by_side(with_height, without)
                if done:
                    break
    finally:
        with_height.close()
        without.close()
    assert max(heights) - min(heights) > 0.01  # objects of different heights: the feature is not a constant
    with pytest.raises(ValueError, match="needs the footprint"):
        KukaGraspEnv(include_object_height=True)


def test_footprint_controller_ends_centred_and_square_to_the_long_side():
    env = KukaGraspEnv(include_object_yaw=True, include_object_footprint=True, physics="fast")
    names = env.feature_names
    try:
        for seed in (4, 5, 6):
            trajectory, _, _ = run_episode(env, lambda obs: scripted_action(obs, True, names), seed)
            start, grasp = (dict(zip(names, row, strict=True)) for row in (trajectory[0], trajectory[-1]))
            assert abs(grasp["footprint_dx"]) < 0.02 and abs(grasp["footprint_dy"]) < 0.02
            # the gripper's x axis within about 9 degrees of the long side's normal: 2 (axis - yaw) = -pi
            assert grasp["footprint_axis_cos2"] < -0.95
            assert grasp["footprint_axis_cos2"] <= start["footprint_axis_cos2"]
    finally:
        env.close()
    base_names = env_feature_names(include_object_yaw=True)
    base_features = trajectory[0][[names.index(n) for n in base_names]]
    assert scripted_action(base_features, True, base_names)[2] == 0.0  # no footprint: no turn


def test_footprint_of_an_object_without_geometry_is_a_finite_point():
    # random_urdfs/168's mesh has only NaN vertices: the body falls away, its footprint must stay finite
    env = KukaGraspEnv(objects=[168], include_object_yaw=True, include_object_footprint=True, physics="fast")
    try:
        obs, _ = env.reset(seed=0)
        values = dict(zip(env.feature_names, obs, strict=True))
        assert np.all(np.isfinite(obs)) and values["footprint_length"] == values["footprint_width"] == 0.0
    finally:
        env.close()


def test_the_height_map_is_read_from_rays_on_the_object_and_changes_nothing_else():
    from kuka_rl.task import HEIGHTMAP_EMPTY, HEIGHTMAP_FEATURES, heightmap_features, yaw_from_quaternion

    with_map = KukaGraspEnv(objects="test", include_object_footprint=True, include_object_heightmap=True)
    without = KukaGraspEnv(objects="test", include_object_footprint=True)
    columns = [with_map.feature_names.index(n) for n in HEIGHTMAP_FEATURES]
    try:
        for seed in (1, 2, 3):
            obs, _ = with_map.reset(seed=seed)
            plain, _ = without.reset(seed=seed)
            for _ in range(8):
                cloud = with_map.observed_cloud
                assert cloud.dtype == np.float32 and cloud.ndim == 2 and len(cloud) >= 20
                low, high = (np.asarray(v) for v in p.getAABB(with_map._object_uids[0],
                                                              physicsClientId=with_map._client))
                assert np.all(cloud >= low - 1e-3) and np.all(cloud <= high + 1e-3)  # every point on the object
                assert cloud[:, 2].max() <= with_map.observed_top_z + 0.01  # (its collision margin above the mesh)
                _, gripper_orientation = with_map.arm.gripper_pose()
                expected = np.float32(heightmap_features(cloud, with_map.observed_footprint,
                                                         yaw_from_quaternion(gripper_orientation)))
                np.testing.assert_array_equal(obs[columns], expected)
                assert obs[columns].max() == 0.0 and obs[columns].min() >= HEIGHTMAP_EMPTY
                assert np.array_equal(np.delete(obs, columns), plain)
                obs, plain, done = _step_side_by_side(with_map, without)
                if done:
                    break
    finally:
        with_map.close()
        without.close()
    with pytest.raises(ValueError, match="needs the footprint"):
        KukaGraspEnv(include_object_heightmap=True)
