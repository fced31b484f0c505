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


def _rectangle_points(centre, yaw, length, width):
    """A grid filling a rectangle of the given pose and size (a stand-in for mesh vertices)."""
    grid = np.stack(np.meshgrid(np.linspace(-0.5, 0.5, 7), np.linspace(-0.5, 0.5, 5)), axis=-1).reshape(-1, 2)
    local = grid * [length, width]
    c, s = np.cos(yaw), np.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + centre


@pytest.mark.parametrize("yaw", [0.0, 0.4, -1.2, 2.9])
def test_footprint_rectangle_recovers_a_rotated_rectangle(yaw):
    corners = task.footprint_rectangle(_rectangle_points([0.5, -0.1], yaw, 0.08, 0.03))
    assert corners.dtype == np.float32 and corners.shape == (4, 2)
    cx, cy, long_yaw, length, width = task.rectangle_geometry(corners)
    assert (cx, cy) == pytest.approx((0.5, -0.1), abs=1e-6)
    assert (length, width) == pytest.approx((0.08, 0.03), abs=1e-6)
    assert np.sin(2 * (long_yaw - yaw)) == pytest.approx(0.0, abs=1e-5)  # the axis, up to a half turn
    assert np.cos(2 * (long_yaw - yaw)) == pytest.approx(1.0, abs=1e-5)


def test_footprint_features_are_seen_from_the_gripper_and_blind_to_a_half_turn():
    corners = task.footprint_rectangle(_rectangle_points([0.55, 0.02], 0.7, 0.1, 0.04))
    features = task.footprint_features(corners, (0.5, 0.0, 0.3), gripper_yaw=0.2)
    dx, dy, sin2, cos2, length, width = features
    assert (dx, dy) == pytest.approx((0.05, 0.02), abs=1e-6)
    assert (sin2, cos2) == pytest.approx((np.sin(1.0), np.cos(1.0)), abs=1e-5)
    assert (length, width) == pytest.approx((0.1, 0.04), abs=1e-6)
    turned = task.footprint_features(corners, (0.5, 0.0, 0.3), gripper_yaw=0.2 + np.pi)
    assert turned == pytest.approx(features, abs=1e-6)


def test_compose_features_appends_the_footprint_in_name_order():
    corners = task.footprint_rectangle(_rectangle_points([0.6, 0.1], 0.3, 0.09, 0.05))
    gripper, down = (0.5, 0.0, 0.3), (1.0, 0.0, 0.0, 0.0)
    names = task.feature_names(include_object_yaw=True, include_object_footprint=True)
    obs = task.compose_features(gripper, down, (0.6, 0.1, 0.02), (0, 0, 0, 1), 2, 8, True, corners)
    assert len(obs) == len(names) and obs.dtype == np.float32
    values = dict(zip(names, obs, strict=True))
    expected = task.footprint_features(corners, gripper, task.yaw_from_quaternion(down))
    assert [values[n] for n in task.FOOTPRINT_FEATURES] == pytest.approx(expected, abs=1e-6)
    assert values["steps_left"] == pytest.approx(0.75)
    plain = task.compose_features(gripper, down, (0.6, 0.1, 0.02), (0, 0, 0, 1), 2, 8, True)
    assert len(plain) == len(task.feature_names(include_object_yaw=True))
    low, high = task.feature_bounds(names)
    assert np.all(obs >= low) and np.all(obs <= high)


def test_footprint_rectangle_leaves_out_non_finite_points_and_needs_one():
    points = np.vstack([_rectangle_points([0.5, 0.0], 0.3, 0.06, 0.02), [[np.nan, np.nan], [np.inf, 0.0]]])
    expected = task.footprint_rectangle(_rectangle_points([0.5, 0.0], 0.3, 0.06, 0.02))
    np.testing.assert_array_equal(task.footprint_rectangle(points), expected)
    np.testing.assert_array_equal(task.footprint_rectangle([[0.4, 0.1]]), np.tile(np.float32([0.4, 0.1]), (4, 1)))
    with pytest.raises(ValueError, match="finite point"):
        task.footprint_rectangle([[np.nan, 0.0]])


def _triangle(centre, yaw):
    """A wedge 10 cm long: 8 cm wide at its local -x end, a point at +x (its area centroid 1/3 of the way)."""
    local = np.array([[-0.05, -0.04], [-0.05, 0.04], [0.05, 0.0]])
    c, s = np.cos(yaw), np.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + centre


def test_convex_hull_keeps_the_outline_counter_clockwise_and_drops_inside_points():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    inside = np.array([[0.5, 0.5], [0.2, 0.7], [1.0, 0.5], [np.nan, 3.0]])  # (1, 0.5) lies on an edge
    hull = task.convex_hull(np.vstack([inside, square, square]))
    assert hull.dtype == np.float32
    assert sorted(map(tuple, hull.tolist())) == sorted(map(tuple, square.tolist()))
    x, y = hull[:, 0].astype(float), hull[:, 1].astype(float)
    assert (x * np.roll(y, -1) - np.roll(x, -1) * y).sum() / 2 == pytest.approx(1.0)  # positive: counter-clockwise
    assert task.convex_hull([[0.1, 0.2], [0.1, 0.2]]).shape == (1, 2)  # fewer than 3 distinct points: the points
    rng = np.random.default_rng(3)
    for _ in range(100):  # the hull of a hull is itself, bit for bit (the actor re-takes the received one's)
        hull = task.convex_hull(rng.normal(0.5, 0.04, (300, 2)))
        np.testing.assert_array_equal(task.convex_hull(hull), hull)


@pytest.mark.parametrize("yaw", [0.0, 0.5, 2.0, -2.5])
def test_silhouette_features_tell_a_wedge_from_its_half_turn(yaw):
    gripper_yaw = yaw - np.pi / 2  # gripper y axis along the wedge's local +x: the long axis points to its tip
    points = _triangle([0.55, 0.0], yaw)
    along, across, *widths = task.silhouette_features(task.convex_hull(points), task.footprint_rectangle(points),
                                                      gripper_yaw)
    assert along == pytest.approx(-0.05 / 3, abs=1e-6) and across == pytest.approx(0.0, abs=1e-6)
    # the width falls linearly from 8 cm at the wide end to 0 at the tip: 8 cm x (0.5 - f) at f of the length
    assert widths == pytest.approx([0.08 * (0.5 - f) for f in task.SILHOUETTE_STATIONS], abs=1e-6)
    turned = _triangle([0.55, 0.0], yaw + np.pi)  # the same rectangle, the wedge's tip the other way
    assert task.footprint_features(task.footprint_rectangle(turned), (0.5, 0, 0.3), gripper_yaw) == pytest.approx(
        task.footprint_features(task.footprint_rectangle(points), (0.5, 0, 0.3), gripper_yaw), abs=1e-6)
    t_along, _, *t_widths = task.silhouette_features(task.convex_hull(turned), task.footprint_rectangle(turned),
                                                     gripper_yaw)
    assert t_along == pytest.approx(-along, abs=1e-6) and t_widths == pytest.approx(widths[::-1], abs=1e-6)
    # a gripper turned a half turn sees the same (the fingers are symmetric): the axis follows its y axis
    assert task.silhouette_features(task.convex_hull(points), task.footprint_rectangle(points),
                                    gripper_yaw + np.pi) == pytest.approx([-along, across, *widths[::-1]], abs=1e-6)


def test_silhouette_features_of_a_degenerate_outline_are_finite():
    for points in ([[0.4, 0.1]], [[0.4, 0.1], [0.5, 0.1]]):
        points = np.asarray(points)
        features = task.silhouette_features(task.convex_hull(points), task.footprint_rectangle(points), 0.0)
        assert len(features) == len(task.SILHOUETTE_FEATURES) and np.isfinite(features).all()
        assert features[2:] == [0.0] * len(task.SILHOUETTE_STATIONS)


def test_the_object_height_is_its_top_above_the_end_effector_and_needs_the_footprint():
    names = task.feature_names(include_object_footprint=True, include_object_height=True)
    assert names[-2:] == task.HEIGHT_FEATURES + task.TIME_FEATURES
    with pytest.raises(ValueError, match="needs the footprint"):
        task.feature_names(include_object_height=True)
    points = _triangle([0.6, 0.1], 0.3)
    gripper, down = (0.5, 0.0, 0.3), (1.0, 0.0, 0.0, 0.0)
    obs = task.compose_features(gripper, down, (0.6, 0.1, 0.02), (0, 0, 0, 1), 2, 8, False,
                                task.footprint_rectangle(points), object_top_z=0.05)
    assert len(obs) == len(names) and obs[-2] == np.float32(0.05 - 0.3) and obs[-1] == np.float32(6 / 8)
    without = task.compose_features(gripper, down, (0.6, 0.1, 0.02), (0, 0, 0, 1), 2, 8, False,
                                    task.footprint_rectangle(points))
    assert np.array_equal(np.delete(obs, -2), without)
    with pytest.raises(ValueError, match="comes with its footprint"):
        task.compose_features(gripper, down, (0.6, 0.1, 0.02), (0, 0, 0, 1), 2, 8, False, object_top_z=0.05)


def test_the_silhouette_needs_the_footprint():
    names = task.feature_names(include_object_footprint=True, include_object_silhouette=True)
    assert names[-1 - len(task.SILHOUETTE_FEATURES):-1] == task.SILHOUETTE_FEATURES
    with pytest.raises(ValueError, match="need the footprint"):
        task.feature_names(include_object_silhouette=True)
    points = _triangle([0.6, 0.1], 0.3)
    gripper, down = (0.5, 0.0, 0.3), (1.0, 0.0, 0.0, 0.0)
    obs = task.compose_features(gripper, down, (0.6, 0.1, 0.02), (0, 0, 0, 1), 2, 8, False,
                                task.footprint_rectangle(points), task.convex_hull(points))
    assert len(obs) == len(names)
    values = dict(zip(names, obs, strict=True))
    expected = task.silhouette_features(task.convex_hull(points), task.footprint_rectangle(points),
                                        task.yaw_from_quaternion(down))
    assert [values[n] for n in task.SILHOUETTE_FEATURES] == pytest.approx(expected, abs=1e-6)
    with pytest.raises(ValueError, match="need the footprint"):
        task.compose_features(gripper, down, (0.6, 0.1, 0.02), (0, 0, 0, 1), 2, 8, False, None,
                              task.convex_hull(points))


def _down_gripper(yaw):
    """The gripper's orientation pointing down with its x axis at heading ``yaw``: a yaw turn after a half turn
    about x (quaternions x, y, z, w)."""
    c, s = np.cos(yaw / 2), np.sin(yaw / 2)
    return (c, s, 0.0, 0.0)  # (0, 0, s, c) * (1, 0, 0, 0)


def _yaw_only(yaw):
    return (0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2))


@pytest.mark.parametrize("seed", range(6))
def test_mirror_features_are_the_features_of_the_mirrored_scene(seed):
    rng = np.random.default_rng(seed)
    names = task.feature_names(True, True, True, True)
    gripper = (rng.uniform(0.4, 0.7), rng.uniform(-0.15, 0.15), rng.uniform(0.1, 0.5))
    gripper_yaw, object_yaw = rng.uniform(-3.1, 3.1, size=2)
    assert task.yaw_from_quaternion(_down_gripper(gripper_yaw)) == pytest.approx(gripper_yaw)
    obj = (rng.uniform(0.4, 0.7), rng.uniform(-0.15, 0.15), 0.03)
    outline = rng.normal(size=(12, 2)) * [0.05, 0.02] @ np.array([[1.0, 0.3], [0.0, 1.0]]) + obj[:2]  # lopsided
    top_z = 0.07

    def features(mirror):
        flip = np.array([1.0, -1.0]) if mirror else np.ones(2)
        points = outline * flip
        return task.compose_features(
            (gripper[0], flip[1] * gripper[1], gripper[2]), _down_gripper(flip[1] * gripper_yaw),
            (obj[0], flip[1] * obj[1], obj[2]), _yaw_only(flip[1] * object_yaw), 3, 8, True,
            task.footprint_rectangle(points), task.convex_hull(points), top_z)

    original, mirrored = features(False), features(True)
    assert np.any(np.abs(original - mirrored) > 1e-3)  # the scene is not its own mirror image
    np.testing.assert_allclose(task.mirror_features(original, names), mirrored, atol=2e-5)
    np.testing.assert_allclose(task.mirror_features(mirrored, names), original, atol=2e-5)


def test_mirror_features_work_on_batches_of_any_feature_set_and_refuse_unknown_names():
    names = task.feature_names(False, True)
    batch = np.arange(2 * len(names), dtype=np.float32).reshape(2, len(names))
    mirrored = task.mirror_features(batch, names)
    assert mirrored.shape == batch.shape and mirrored.dtype == np.float32
    for k, name in enumerate(names):
        assert np.all(mirrored[:, k] == (-batch[:, k] if name in task.MIRROR_NEGATED else batch[:, k]))
    with pytest.raises(ValueError, match="no mirror image"):
        task.mirror_features(batch[:, :2], ("gripper_x", "camera_pixel"))


def test_mirror_continuous_actions_flip_dy_and_the_wrist_turn():
    actions = np.array([[0.1, 0.2, 0.3], [-0.4, -0.5, 0.6]], dtype=np.float32)
    np.testing.assert_array_equal(task.mirror_continuous_actions(actions), actions * [1, -1, -1])
    four = np.array([0.1, 0.2, 0.3, 0.4], dtype=np.float32)
    np.testing.assert_array_equal(task.mirror_continuous_actions(four), four * [1, -1, 1, -1])
    assert actions[0, 1] == np.float32(0.2)  # a copy
    with pytest.raises(ValueError, match="3 or 4"):
        task.mirror_continuous_actions(np.zeros(2))


def _grid_cloud(centre, half_length, half_width, yaw, height=lambda u, v: 0.03, keep=lambda u, v: True):
    """Top-surface points on a 2 mm grid of a rectangle (local u along, v across), turned by ``yaw``."""
    points = []
    for u in np.arange(-half_length + 0.001, half_length, 0.002):
        for v in np.arange(-half_width + 0.001, half_width, 0.002):
            if keep(u, v):
                x = centre[0] + u * np.cos(yaw) - v * np.sin(yaw)
                y = centre[1] + u * np.sin(yaw) + v * np.cos(yaw)
                points.append((x, y, height(u, v)))
    return np.asarray(points)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0])
def test_the_height_map_shows_a_notch_and_a_step_the_convex_silhouette_hides(yaw):
    rows, columns = task.HEIGHTMAP_ALONG, task.HEIGHTMAP_ACROSS
    gripper_yaw = yaw - np.pi / 2  # the gripper's y axis along the object's local +u: rows run from -u to +u
    box = task.footprint_rectangle(_grid_cloud((0.55, 0.05), 0.05, 0.03, yaw)[:, :2])
    flat = task.heightmap_features(_grid_cloud((0.55, 0.05), 0.05, 0.03, yaw), box, gripper_yaw)
    assert flat == pytest.approx([0.0] * rows * columns, abs=1e-9)  # a flat slab: every cell at the top
    # a notch (the +u, +v corner cut away) and a 2 cm step down over the -u half
    cloud = _grid_cloud((0.55, 0.05), 0.05, 0.03, yaw, height=lambda u, v: 0.01 if u < 0 else 0.03,
                        keep=lambda u, v: not (u > 0.03 and v > 0.012))
    cells = np.asarray(task.heightmap_features(cloud, box, gripper_yaw)).reshape(rows, columns)
    assert np.all(cells[rows - 1, columns - 1] == task.HEIGHTMAP_EMPTY)  # the notch: no point there
    assert cells[:2] == pytest.approx(np.full((2, columns), -0.02), abs=1e-9)  # the lower half, 2 cm down
    assert cells[3:, :3] == pytest.approx(np.zeros((2, 3)), abs=1e-9)
    # the gripper a half turn round sees the map turned (the axis follows its y axis)
    turned = np.asarray(task.heightmap_features(cloud, box, gripper_yaw + np.pi)).reshape(rows, columns)
    np.testing.assert_allclose(turned, cells[::-1, ::-1], atol=1e-9)


def test_the_height_map_of_no_points_or_a_degenerate_footprint_is_finite():
    empty = task.heightmap_features(np.zeros((0, 3)), task.footprint_rectangle(np.array([[0.5, 0.0]])), 0.0)
    assert empty == [task.HEIGHTMAP_EMPTY] * len(task.HEIGHTMAP_FEATURES)
    point = np.array([[0.5, 0.0, 0.02]])
    cells = task.heightmap_features(point, task.footprint_rectangle(point[:, :2]), 0.0)
    assert cells.count(0.0) == 1 and cells[len(cells) // 2] == 0.0  # the one point, in the middle cell


def test_the_height_map_comes_after_the_height_needs_the_footprint_and_has_no_mirror_image():
    names = task.feature_names(include_object_footprint=True, include_object_height=True,
                               include_object_heightmap=True)
    assert names[-2 - len(task.HEIGHTMAP_FEATURES):] == (
        task.HEIGHT_FEATURES + task.HEIGHTMAP_FEATURES + task.TIME_FEATURES)
    with pytest.raises(ValueError, match="needs the footprint"):
        task.feature_names(include_object_heightmap=True)
    cloud = _grid_cloud((0.6, 0.1), 0.04, 0.02, 0.3)
    box = task.footprint_rectangle(cloud[:, :2])
    gripper, down = (0.5, 0.0, 0.3), (1.0, 0.0, 0.0, 0.0)
    obs = task.compose_features(gripper, down, (0.6, 0.1, 0.02), (0, 0, 0, 1), 2, 8, False, box, cloud=cloud)
    plain = task.compose_features(gripper, down, (0.6, 0.1, 0.02), (0, 0, 0, 1), 2, 8, False, box)
    block = slice(len(plain) - 1, len(plain) - 1 + len(task.HEIGHTMAP_FEATURES))
    assert np.array_equal(np.delete(obs, np.arange(len(obs))[block]), plain)
    np.testing.assert_array_equal(obs[block], np.float32(task.heightmap_features(
        cloud, box, task.yaw_from_quaternion(down))))
    with pytest.raises(ValueError, match="lies on the footprint"):
        task.compose_features(gripper, down, (0.6, 0.1, 0.02), (0, 0, 0, 1), 2, 8, False, cloud=cloud)
    with pytest.raises(ValueError, match="no mirror image"):
        task.mirror_feature_map(task.feature_names(include_object_footprint=True, include_object_heightmap=True))
