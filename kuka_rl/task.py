"""The grasping task as data: what the env, the ROS contract, the actor and the replay layout all read.

Nothing here imports PyBullet or ROS, so a real-robot driver, ``actor_node`` and the learner see the
task without a simulator. ``KukaGraspEnv`` (kuka_rl/envs) simulates it; ``kuka_rl.ros.contract``
maps it onto topics.

Control: an action is held for ``ACTION_REPEAT`` physics steps of ``TIME_STEP`` (``ACTION_PERIOD_S``
= 1/3 s), at most ``MAX_STEPS`` actions per episode. A continuous action is (dx, dy, [dz,] da) in
[-1, 1], in units of ``DV`` metres and ``DA`` radians (3-D with the height hack, which lowers the
gripper by DV per action on its own; 4-D without). A discrete action indexes ``discrete_actions``:
rows of -1/0/+1 in the same units (the stock env's tables).

Features (all float32, world frame, metres and radians):

=================  =====  ==========================================================================
name               unit   meaning
=================  =====  ==========================================================================
gripper_x/y/z      m      end-effector link (iiwa link 7 flange, the IK target) position
gripper_yaw        rad    heading of the gripper link's x axis in the world xy plane, in (-pi, pi]
object_dx/dy/dz    m      target object base position minus end-effector position
object_yaw_sin/cos  -     (optional) sin/cos of object yaw minus gripper yaw; the report lacked it
footprint_dx/dy    m      (optional) centre of the object's footprint minus end-effector position
footprint_axis_*   -      (optional) sin/cos of twice (footprint long-axis yaw minus gripper yaw): a
                          rectangle and a two-finger gripper look the same turned by pi
footprint_length   m      (optional) the footprint's long side
footprint_width    m      (optional) the footprint's short side
silhouette_*       m      (optional, with the footprint) the shape inside the rectangle, from the convex hull
                          of the silhouette (`silhouette_features`): its area centroid along / across the
                          long axis from the rectangle's centre, and its width across the long axis at
                          five stations along it; the long axis points along the gripper's y axis, so an
                          object and its half turn differ here where the rectangle cannot tell them apart
object_top_dz      m      (optional, with the footprint) the object's highest point minus the end-effector z:
                          what a top-down depth camera sees of its height
steps_left         -      (max_steps - steps taken) / max_steps, in [0, 1]; makes the horizon visible
=================  =====  ==========================================================================
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

# ---- control (the stock env's values: pybullet 3.2.7 kuka_diverse_object_gym_env.py) ----
TIME_STEP = 1.0 / 240.0
ACTION_REPEAT = 80
ACTION_PERIOD_S = ACTION_REPEAT * TIME_STEP
MAX_STEPS = 8
DV = 0.06  # metres per unit action
DA = 0.25  # wrist rotation per unit action, rad
GRASP_HEIGHT = 0.1  # the scripted grasp starts once the end effector is at z <= this
LIFT_SUCCESS_HEIGHT = 0.2  # reward 1 when an object ends above this
DROP_SPREAD = 0.3  # objects are dropped at x = 0.4 + 0.3u, y = 0.3(u - 0.5), yaw = pi/2 + 0.3 pi u
MAX_OBJECTS = 16  # objects per episode: each is dropped and settled in turn (20 took 48 s an episode on a 2-core VM)

# ---- discrete actions: (dx, dy, [dz,] da) in units of DV and DA ----
_DISCRETE_HACK = ((0, 0, 0), (-1, 0, 0), (1, 0, 0), (0, -1, 0), (0, 1, 0), (0, 0, -1), (0, 0, 1))
_DISCRETE_NO_HACK = (
    (0, 0, 0, 0), (-1, 0, 0, 0), (1, 0, 0, 0), (0, -1, 0, 0), (0, 1, 0, 0),
    (0, 0, -1, 0), (0, 0, 1, 0), (0, 0, 0, -1), (0, 0, 0, 1),
)


def discrete_actions(height_hack: bool) -> tuple[tuple[int, ...], ...]:
    """The stock env's discrete action table (7 rows with the height hack, 9 without)."""
    return _DISCRETE_HACK if height_hack else _DISCRETE_NO_HACK


def continuous_action_dim(height_hack: bool) -> int:
    return 3 if height_hack else 4


def discrete_to_continuous(index: int, height_hack: bool) -> tuple[float, ...]:
    """The continuous action equal to discrete action ``index`` (exact: the table is in units of DV, DA)."""
    table = discrete_actions(height_hack)
    if isinstance(index, bool) or not isinstance(index, int | np.integer) or not 0 <= int(index) < len(table):
        raise ValueError(f"discrete action {index!r} out of range 0..{len(table) - 1}")
    return tuple(float(v) for v in table[int(index)])


# ---- features ----
BASE_FEATURES = (
    "gripper_x", "gripper_y", "gripper_z", "gripper_yaw", "object_dx", "object_dy", "object_dz",
)
YAW_FEATURES = ("object_yaw_sin", "object_yaw_cos")
#: The object's footprint: the rectangle a top-down perception fits around its silhouette
#: (`footprint_rectangle`), in the gripper's frame.
FOOTPRINT_FEATURES = (
    "footprint_dx", "footprint_dy", "footprint_axis_sin2", "footprint_axis_cos2", "footprint_length", "footprint_width",
)
#: Where the silhouette's width is measured: fractions of the footprint's length along its long axis.
SILHOUETTE_STATIONS = (-0.4, -0.2, 0.0, 0.2, 0.4)
SILHOUETTE_FEATURES = ("silhouette_centroid_along", "silhouette_centroid_across") + tuple(
    f"silhouette_width_{k}" for k in range(len(SILHOUETTE_STATIONS)))
#: The object's height as a top-down depth camera sees it: its highest point, relative to the end effector.
HEIGHT_FEATURES = ("object_top_dz",)
#: The object's top surface as a depth camera sees it, on a grid over its footprint rectangle: cells along the long
#: axis (signed like the silhouette's) x cells across it. Each cell: the highest point in it relative to the object's
#: highest point (<= 0), or `HEIGHTMAP_EMPTY` where no point falls: hollows, notches and steps the convex
#: silhouette hides.
HEIGHTMAP_ALONG = 5
HEIGHTMAP_ACROSS = 5
HEIGHTMAP_FEATURES = tuple(f"heightmap_{i}_{j}" for i in range(HEIGHTMAP_ALONG) for j in range(HEIGHTMAP_ACROSS))
HEIGHTMAP_EMPTY = -0.1  # m: deeper than any object of the set is tall
#: A footprint side longer than this (m) is not an object this gripper can grasp: refused as input.
MAX_FOOTPRINT_SIDE = 1.0
TIME_FEATURES = ("steps_left",)
RELATIVE_FEATURES = ("object_dx", "object_dy", "object_dz")
#: Observation-space bounds per feature; positions get a wide +-5 m box.
FEATURE_RANGES: dict[str, tuple[float, float]] = {
    **{name: (-5.0, 5.0) for name in BASE_FEATURES},
    "gripper_yaw": (-math.pi, math.pi),
    "object_yaw_sin": (-1.0, 1.0),
    "object_yaw_cos": (-1.0, 1.0),
    "footprint_dx": (-5.0, 5.0),
    "footprint_dy": (-5.0, 5.0),
    "footprint_axis_sin2": (-1.0, 1.0),
    "footprint_axis_cos2": (-1.0, 1.0),
    "footprint_length": (0.0, MAX_FOOTPRINT_SIDE),
    "footprint_width": (0.0, MAX_FOOTPRINT_SIDE),
    "silhouette_centroid_along": (-MAX_FOOTPRINT_SIDE / 2, MAX_FOOTPRINT_SIDE / 2),
    "silhouette_centroid_across": (-MAX_FOOTPRINT_SIDE / 2, MAX_FOOTPRINT_SIDE / 2),
    **{f"silhouette_width_{k}": (0.0, MAX_FOOTPRINT_SIDE) for k in range(len(SILHOUETTE_STATIONS))},
    "object_top_dz": (-5.0, 5.0),
    **{name: (-MAX_FOOTPRINT_SIDE, 0.0) for name in HEIGHTMAP_FEATURES},
    "steps_left": (0.0, 1.0),
}


#: (centre, spread) of each feature from the task's geometry: the drop area (x 0.4-0.7 m, y +-0.15 m), the
#: gripper's descent (0.48 m to GRASP_HEIGHT), about one action's reach DV for relative positions, the footprints of
#: the grasped meshes (sides 5-15 cm). ``learner_node.normalize_features`` feeds the networks (x - centre) / spread,
#: inputs of order 1 instead of centimetres (the policy's precision is in the offsets). Fixed rather than fitted, so
#: a real driver's features get the transform the simulator's got, and a policy file needs no statistics.
FEATURE_NORMALIZATION: dict[str, tuple[float, float]] = {
    "gripper_x": (0.55, 0.1),
    "gripper_y": (0.0, 0.1),
    "gripper_z": (0.3, 0.1),
    "gripper_yaw": (0.0, math.pi / 2),
    "object_dx": (0.0, 0.05),
    "object_dy": (0.0, 0.05),
    "object_dz": (-0.3, 0.1),
    "object_yaw_sin": (0.0, 1.0),
    "object_yaw_cos": (0.0, 1.0),
    "footprint_dx": (0.0, 0.05),
    "footprint_dy": (0.0, 0.05),
    "footprint_axis_sin2": (0.0, 1.0),
    "footprint_axis_cos2": (0.0, 1.0),
    "footprint_length": (0.1, 0.03),
    "footprint_width": (0.08, 0.03),
    "silhouette_centroid_along": (0.0, 0.01),
    "silhouette_centroid_across": (0.0, 0.01),
    **{f"silhouette_width_{k}": (0.07, 0.03) for k in range(len(SILHOUETTE_STATIONS))},
    "object_top_dz": (-0.25, 0.1),
    **{name: (-0.05, 0.05) for name in HEIGHTMAP_FEATURES},
    "steps_left": (0.5, 0.5),
}


def feature_normalization(names: Sequence[str]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(shift, scale) per column of ``names``: the networks see (x - shift) / scale (`FEATURE_NORMALIZATION`)."""
    unknown = [n for n in names if n not in FEATURE_NORMALIZATION]
    if unknown:
        raise ValueError(f"no normalization for features {unknown}; known: {', '.join(FEATURE_NORMALIZATION)}")
    return (tuple(FEATURE_NORMALIZATION[n][0] for n in names), tuple(FEATURE_NORMALIZATION[n][1] for n in names))


def feature_names(include_object_yaw: bool = False, include_object_footprint: bool = False,
                  include_object_silhouette: bool = False, include_object_height: bool = False,
                  include_object_heightmap: bool = False) -> tuple[str, ...]:
    if include_object_silhouette and not include_object_footprint:
        raise ValueError("the silhouette features describe the footprint's inside: they need the footprint")
    if include_object_height and not include_object_footprint:
        raise ValueError("the object's height comes with its footprint (the polygon's z): it needs the footprint")
    if include_object_heightmap and not include_object_footprint:
        raise ValueError("the height map's grid lies on the footprint rectangle: it needs the footprint")
    return (BASE_FEATURES + (YAW_FEATURES if include_object_yaw else ())
            + (FOOTPRINT_FEATURES if include_object_footprint else ())
            + (SILHOUETTE_FEATURES if include_object_silhouette else ())
            + (HEIGHT_FEATURES if include_object_height else ())
            + (HEIGHTMAP_FEATURES if include_object_heightmap else ()) + TIME_FEATURES)


def feature_bounds(names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 arrays of the features ``names`` (the env's observation space)."""
    low = np.array([FEATURE_RANGES[n][0] for n in names], dtype=np.float32)
    high = np.array([FEATURE_RANGES[n][1] for n in names], dtype=np.float32)
    return low, high


def relative_columns(names: Sequence[str]) -> list[int]:
    """Columns of (object_dx, object_dy, object_dz): the final relative position GER and HER read."""
    return [list(names).index(n) for n in RELATIVE_FEATURES]


def yaw_from_quaternion(quaternion: Sequence[float]) -> float:
    """Heading of the body x axis projected on the world xy plane.

    Euler angles flip for a gripper pointing down; the projected heading does not.
    """
    x, y, z, w = quaternion
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r10 = 2.0 * (x * y + z * w)
    return math.atan2(r10, r00)


def wrap_angle(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def footprint_rectangle(points_xy: np.ndarray) -> np.ndarray:
    """The rectangle (4 x 2 corners, world xy) around ``points_xy`` along their principal axes.

    What a top-down camera's segmentation gives a grasp planner; the simulator feeds it the object's
    mesh vertices. Non-finite points are left out. Corners run c0 -> c1 along the long side, c1 -> c2 along
    the short side; float32,
    as a geometry_msgs/Polygon carries them, so the features from a message equal the env's bit for bit.
    """
    points = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    points = points[np.isfinite(points).all(axis=1)]
    if len(points) == 0:
        raise ValueError("footprint_rectangle needs at least one finite point")
    mean = points.mean(axis=0)
    if len(points) == 1:
        return np.tile(mean, (4, 1)).astype(np.float32)
    _, axes = np.linalg.eigh(np.cov((points - mean).T))
    long_axis, short_axis = axes[:, 1], axes[:, 0]
    along, across = (points - mean) @ long_axis, (points - mean) @ short_axis
    if along.max() - along.min() < across.max() - across.min():  # degenerate spreads: keep long >= short
        long_axis, short_axis, along, across = short_axis, long_axis, across, along
    a0, a1, b0, b1 = along.min(), along.max(), across.min(), across.max()
    corners = [mean + a * long_axis + b * short_axis for a, b in ((a0, b0), (a1, b0), (a1, b1), (a0, b1))]
    return np.asarray(corners, dtype=np.float32)


def rectangle_geometry(corners: np.ndarray) -> tuple[float, float, float, float, float]:
    """(centre x, centre y, long-side yaw, length, width) of 4 corners in order around a rectangle."""
    c = np.asarray(corners, dtype=np.float64).reshape(4, 2)
    centre = c.mean(axis=0)
    first, second = c[1] - c[0], c[2] - c[1]
    if np.hypot(*second) > np.hypot(*first):
        first, second = second, first
    return (float(centre[0]), float(centre[1]), math.atan2(first[1], first[0]),
            float(np.hypot(*first)), float(np.hypot(*second)))


def convex_hull(points_xy: np.ndarray) -> np.ndarray:
    """The convex hull (M x 2, counter-clockwise, float32) of ``points_xy``: the silhouette's outline as a
    top-down segmentation gives it. Non-finite points are left out; fewer than 3 distinct points give them.

    The points are rounded to float32 first, as a geometry_msgs/Polygon carries them, so the hull of a hull is
    itself: the actor, which takes the hull of what it receives, composes the env's features bit for bit."""
    points = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    points = points[np.isfinite(points).all(axis=1)].astype(np.float32).astype(np.float64)
    points = np.unique(points, axis=0)  # sorted by x, then y
    if len(points) < 3:
        return points.astype(np.float32)

    def half(ordered: np.ndarray) -> list[np.ndarray]:
        chain: list[np.ndarray] = []
        for point in ordered:
            while len(chain) >= 2 and _cross(chain[-2], chain[-1], point) <= 0:
                chain.pop()
            chain.append(point)
        return chain

    lower, upper = half(points), half(points[::-1])
    return np.asarray(lower[:-1] + upper[:-1], dtype=np.float32)


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def silhouette_features(hull: np.ndarray, corners: np.ndarray, gripper_yaw: float) -> list[float]:
    """The `SILHOUETTE_FEATURES` of a silhouette's convex hull (`convex_hull`) inside its footprint rectangle.

    The rectangle is symmetric under a half turn, most objects are not: where the centroid sits and how the
    width runs along the long axis say which end is which, and so where to close. The axis is signed towards
    the gripper's y axis (its fingers close along x, so at a grasp the long axis lies along y, far from where
    the sign flips).
    """
    along, across, length, _ = _footprint_frame(hull, corners, gripper_yaw)
    centroid = _polygon_centroid(along, across)
    widths = [_width_at(along, across, f * length) for f in SILHOUETTE_STATIONS]
    return [centroid[0], centroid[1], *widths]


def _footprint_frame(points_xy: np.ndarray, corners: np.ndarray,
                     gripper_yaw: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(along, across, length, width): world-xy points in the footprint's frame, its long axis signed towards the
    gripper's y axis (`silhouette_features`)."""
    cx, cy, yaw, length, width = rectangle_geometry(corners)
    axis = np.array([math.cos(yaw), math.sin(yaw)])
    if axis @ np.array([-math.sin(gripper_yaw), math.cos(gripper_yaw)]) < 0:
        axis = -axis
    normal = np.array([-axis[1], axis[0]])
    relative = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2) - (cx, cy)
    return relative @ axis, relative @ normal, length, width


def heightmap_features(cloud: np.ndarray, corners: np.ndarray, gripper_yaw: float) -> list[float]:
    """The `HEIGHTMAP_FEATURES` of the object's top-surface points (N x 3, world) on its footprint rectangle.

    A point falls in the cell its footprint-frame position lies in (points just outside the rectangle count in
    the border cells); a cell holds the highest point in it, relative to the highest point of all.
    """
    points = np.asarray(cloud, dtype=np.float64).reshape(-1, 3)
    cells = np.full((HEIGHTMAP_ALONG, HEIGHTMAP_ACROSS), HEIGHTMAP_EMPTY)
    if len(points):
        along, across, length, width = _footprint_frame(points[:, :2], corners, gripper_yaw)
        heights = points[:, 2] - points[:, 2].max()
        rows, columns = _grid_index(along, length, HEIGHTMAP_ALONG), _grid_index(across, width, HEIGHTMAP_ACROSS)
        np.maximum.at(cells, (rows, columns), heights)
    return [float(v) for v in cells.reshape(-1)]


def _grid_index(offset: np.ndarray, size: float, cells: int) -> np.ndarray:
    """The cell (0 .. cells - 1) of each offset from the centre of a side ``size`` long split into ``cells``."""
    if size <= 0.0:
        return np.full(len(offset), cells // 2)
    return np.clip(np.floor((offset / size + 0.5) * cells), 0, cells - 1).astype(np.int64)


def _polygon_centroid(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Area centroid of a polygon (shoelace); the points' mean where it has no area."""
    if len(x) == 0:
        return 0.0, 0.0
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = cross.sum() / 2.0
    if abs(area) < 1e-12:
        return float(x.mean()), float(y.mean())
    return float(((x + x1) * cross).sum() / (6 * area)), float(((y + y1) * cross).sum() / (6 * area))


def _width_at(x: np.ndarray, y: np.ndarray, station: float) -> float:
    """Extent in y of a convex polygon's cut by the line x = ``station`` (0 where the line misses it)."""
    if len(x) < 3:
        return 0.0
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    crossing = (np.minimum(x, x1) <= station) & (station <= np.maximum(x, x1)) & (x != x1)
    if not crossing.any():
        return 0.0
    t = (station - x[crossing]) / (x1[crossing] - x[crossing])
    cut = y[crossing] + t * (y1[crossing] - y[crossing])
    return float(cut.max() - cut.min())


def footprint_features(corners: np.ndarray, gripper_position: Sequence[float], gripper_yaw: float) -> list[float]:
    """The `FOOTPRINT_FEATURES` of a footprint rectangle, seen from the gripper."""
    cx, cy, yaw, length, width = rectangle_geometry(corners)
    relative = 2.0 * (yaw - gripper_yaw)
    return [cx - gripper_position[0], cy - gripper_position[1], math.sin(relative), math.cos(relative), length, width]


def compose_features(
    gripper_position: Sequence[float],
    gripper_orientation: Sequence[float],
    object_position: Sequence[float],
    object_orientation: Sequence[float],
    steps_taken: int,
    max_steps: int,
    include_object_yaw: bool = False,
    footprint: np.ndarray | None = None,
    silhouette: np.ndarray | None = None,
    object_top_z: float | None = None,
    cloud: np.ndarray | None = None,
) -> np.ndarray:
    """The feature vector of `feature_names(include_object_yaw, footprint is not None, silhouette is not None,
    object_top_z is not None, cloud is not None)`, as float32.

    ``footprint``: the object's footprint rectangle (4 x 2 world-xy corners, `footprint_rectangle`);
    ``silhouette``: its silhouette's convex hull (M x 2 world xy, `convex_hull`), only with a footprint;
    ``object_top_z``: the world z of the object's highest point (the footprint polygon's z), only with a footprint;
    ``cloud``: the object's top-surface points (N x 3 world, N >= 0) for `heightmap_features`, only with a footprint.

    Written once: ``KukaGraspEnv`` calls it with PyBullet's poses, ``actor_node`` with the poses of
    the arm's messages, so in-process and ROS training see identical observations.
    """
    gripper_yaw = yaw_from_quaternion(gripper_orientation)
    values = [
        gripper_position[0], gripper_position[1], gripper_position[2], gripper_yaw,
        object_position[0] - gripper_position[0],
        object_position[1] - gripper_position[1],
        object_position[2] - gripper_position[2],
    ]
    if include_object_yaw:
        relative_yaw = wrap_angle(yaw_from_quaternion(object_orientation) - gripper_yaw)
        values += [math.sin(relative_yaw), math.cos(relative_yaw)]
    if footprint is not None:
        values += footprint_features(footprint, gripper_position, gripper_yaw)
    if silhouette is not None:
        if footprint is None:
            raise ValueError("the silhouette features need the footprint")
        values += silhouette_features(silhouette, footprint, gripper_yaw)
    if object_top_z is not None:
        if footprint is None:
            raise ValueError("the object's height comes with its footprint")
        values.append(float(object_top_z) - gripper_position[2])
    if cloud is not None:
        if footprint is None:
            raise ValueError("the height map lies on the footprint")
        values += heightmap_features(cloud, footprint, gripper_yaw)
    values.append((max_steps - steps_taken) / max_steps)
    return np.asarray(values, dtype=np.float32)


# ---- the mirror image of a transition (learner_node.mirror_transitions) ----
#: Features whose sign flips when the scene is mirrored in the world's x-z plane (y -> -y): the arm's base, the
#: table and the drop area are symmetric about it (the tray and the arm's y limits only nearly), so the mirrored
#: transition is nearly one the task could produce with the mirrored object. Yaws flip (a heading theta becomes
#: -theta); the silhouette's long axis is signed towards the gripper's y axis, which the mirror reverses, so distances
#: along it flip and its width stations run backwards.
MIRROR_NEGATED = frozenset({
    "gripper_y", "gripper_yaw", "object_dy", "object_yaw_sin", "footprint_dy", "footprint_axis_sin2",
    "silhouette_centroid_along",
})
_WIDTH_PREFIX = "silhouette_width_"


def mirror_feature_map(names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """(source column, sign) per feature column: mirrored = features[..., source] * sign."""
    names = tuple(names)
    unknown = [n for n in names if n not in FEATURE_RANGES or n in HEIGHTMAP_FEATURES]
    if unknown:
        raise ValueError(f"no mirror image is defined for features {unknown}")
    stations = len(SILHOUETTE_STATIONS)
    source = []
    for name in names:
        if name.startswith(_WIDTH_PREFIX):
            name = f"{_WIDTH_PREFIX}{stations - 1 - int(name[len(_WIDTH_PREFIX):])}"
        source.append(names.index(name))
    sign = np.array([-1.0 if n in MIRROR_NEGATED else 1.0 for n in names], dtype=np.float32)
    return np.asarray(source, dtype=np.int64), sign


def mirror_features(features: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """The features (..., D) of the mirrored scene (see `MIRROR_NEGATED`), as float32."""
    source, sign = mirror_feature_map(names)
    return np.asarray(features, dtype=np.float32)[..., source] * sign  # float32 times float32 signs


def mirror_continuous_actions(actions: np.ndarray) -> np.ndarray:
    """Continuous actions (..., 3 or 4: dx, dy, [dz,] da) of the mirrored scene: dy and the wrist turn flip."""
    mirrored = np.array(actions, dtype=np.float32, copy=True)
    if mirrored.shape[-1] not in (3, 4):
        raise ValueError(f"continuous actions have 3 or 4 values, got shape {mirrored.shape}")
    mirrored[..., 1] *= -1.0
    mirrored[..., -1] *= -1.0
    return mirrored
