"""Message <-> numpy conversion for the contract, with validation.

Every ``*_from_msg`` raises ``MessageRejected(reason, detail)`` on malformed input; the nodes count
rejects by ``reason`` and keep running. Large payloads go through bytes / ``array.array``, never
through Python lists of floats (slow to convert).

Episode message (``/episodes``, std_msgs/Float32MultiArray), one row per transition::

    obs (D) | action (A) | reward | next_obs (D) | done | object_id | final_rel_x | final_rel_y | final_rel_z

    layout.dim[0]: label "transitions actor=<id> session=<hex> seq=<n>", size T, stride T * F
    layout.dim[1]: label "fields obs=<D> action=<A>",       size F = 2 D + A + 6, stride F

D = len(feature_names) (features without any HER goal), A = action size (1 for a discrete index).
``final_rel`` is the terminal state's object_dx/dy/dz (what the GER fits), repeated on every row.
``session`` is random per actor process: a respawned actor starts a new stream at seq 0, which the
learner does not mistake for duplicates; within one (actor, session) stream seq counts 0, 1, 2, ...

With a run key (kuka_rl.ros.auth) ``/episodes`` and ``/policy_weights`` carry one more dim, last,
labelled ``hmac-sha256=<64 hex>`` (size 0), the HMAC of the other dims and the data; the receiver
checks it (``check_tag``) before it reads anything else of the message. Standard message types
stay standard: nothing else changes.

Acknowledgement message (``/episode_acks``, std_msgs/UInt8MultiArray), one per actor stream::

    layout.dim[0]: label "acks learner=<hex> stream=<actor/session> done=<0|1> stamp=<ns>", size 16 R
    data: R ranges [start, end) of the seqs the learner has stored, int64 little-endian pairs

``stream=*`` (no ranges) with ``done=1`` tells every actor that the learner's budget is done. With a run
key it carries the tag too: a forged ack could make an actor drop episodes the learner never stored.

Hostile input: subscribers check the serialized size first (``bounded_subscription``), and every
sender-controlled string that reaches a log is cut short (``clip``).
"""

from __future__ import annotations

import array
import json
import math
import re
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point32, PolygonStamped, PoseStamped, TwistStamped
from sensor_msgs.msg import JointState, PointCloud2, PointField
from std_msgs.msg import Float32MultiArray, MultiArrayDimension, UInt8MultiArray

from kuka_rl.ros import auth, contract
from kuka_rl.task import MAX_FOOTPRINT_SIDE, convex_hull, feature_bounds, relative_columns
from kuka_rl.training.episode import Episode

EPISODE_EXTRA_FIELDS = 6  # reward, done, object_id, final_rel_x/y/z
_ID_RE = re.compile(r"^[A-Za-z0-9_./-]{1,64}$")
_TRANSITIONS_RE = re.compile(r"^transitions actor=(\S{1,64}) session=([0-9a-f]{1,32}) seq=(\d{1,12})$")
_FIELDS_RE = re.compile(r"^fields obs=(\d{1,4}) action=(\d{1,3})$")
_WEIGHTS_RE = re.compile(r"^version=(\d{1,12}) session=([0-9a-f]{1,32}) stamp=(\d{1,20})$")
_ACKS_RE = re.compile(r"^acks learner=([0-9a-f]{1,32}) stream=(\*|[A-Za-z0-9_./-]{1,64}/[0-9a-f]{1,32}) "
                      r"done=([01]) stamp=(\d{1,20})$")
TAG_PREFIX = "hmac-sha256="
_TAG_RE = re.compile(r"^hmac-sha256=([0-9a-f]{64})$")
EPISODES_TAG_DOMAIN = b"kuka_rl /episodes v1"
WEIGHTS_TAG_DOMAIN = b"kuka_rl /policy_weights v1"
ACKS_TAG_DOMAIN = b"kuka_rl /episode_acks v1"
#: Ranges one ack message may carry (the learner keeps at most this many per stream: kuka_rl.ros.streams).
MAX_ACK_RANGES = 64
ALL_STREAMS = "*"
#: Characters of a sender-controlled string that reach a log line.
LOG_TEXT_CHARS = 120
#: Slack on a weights message's size over the receiver's own policy payload (header, labels, tag).
WEIGHTS_SIZE_SLACK = 65_536


def clip(text: object, limit: int = LOG_TEXT_CHARS) -> str:
    """``text`` cut to ``limit`` characters (with its full length named): a 5 MB frame_id must not be
    logged whole."""
    text = str(text)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


class MessageRejected(ValueError):
    """A malformed message; ``reason`` is a short counter key ("length", "non_finite", ...). The detail
    is clipped (``clip``): it may quote what the sender wrote."""

    def __init__(self, reason: str, detail: str) -> None:
        detail = clip(detail, 3 * LOG_TEXT_CHARS)
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail
        #: (stream, seq) of a tagged episode refused for what it holds (``episode_from_msg``)
        self.episode_key: tuple[str, int] | None = None


# ------------------------------------------------------------------------------------ subscribing


def bounded_subscription(node: Any, msg_type: Any, topic: str, callback: Callable[[Any], None], qos_profile: Any,
                         max_bytes: int, on_reject: Callable[[MessageRejected], None]) -> Any:
    """A subscription that receives the serialized message, rejects it when it is over ``max_bytes``
    (reason ``oversize``) and only then deserializes it for ``callback``: an oversized message costs a
    length check, never the time to build its Python objects."""
    from rclpy.serialization import deserialize_message

    def on_raw(raw: bytes) -> None:
        if len(raw) > max_bytes:
            on_reject(MessageRejected("oversize", f"{len(raw)} bytes, at most {max_bytes} accepted"))
            return
        try:
            msg = deserialize_message(raw, msg_type)
        except Exception as error:  # noqa: BLE001 - whatever the bytes were, the node goes on
            on_reject(MessageRejected("deserialize", f"not a {msg_type.__name__}: {error}"))
            return
        callback(msg)

    return node.create_subscription(msg_type, topic, on_raw, qos_profile, raw=True)


def check_stamp(stamp_ns: int, now_ns: int, tolerance_s: float, what: str) -> None:
    """The upper bound of every stamp check: ``future_stamp`` when ``stamp_ns`` is further ahead of the
    receiver's clock ``now_ns`` than ``tolerance_s``."""
    ahead = stamp_ns - now_ns
    if ahead > tolerance_s * 1e9:
        raise MessageRejected("future_stamp", f"{what} stamped {ahead / 1e9:.3g} s ahead of this node's clock "
                              f"(tolerance {tolerance_s:g} s)")


# ------------------------------------------------------------------------------ authentication


def _array_parts(msg: Any, data: bytes) -> list[bytes]:
    parts = []
    for dim in msg.layout.dim:
        parts += [dim.label.encode(), struct.pack(">QQ", int(dim.size), int(dim.stride))]
    return [*parts, struct.pack(">Q", int(msg.layout.data_offset)), data]


def _data_bytes(msg: Any) -> bytes:
    if isinstance(msg, Float32MultiArray):
        data = msg.data
        values = np.frombuffer(data, dtype=np.float32) if isinstance(data, array.array) else np.asarray(
            data, dtype=np.float32)
        return values.astype("<f4", copy=False).tobytes()
    data = msg.data
    return data.tobytes() if isinstance(data, array.array) else bytes(data)


def sign(msg: Any, key: bytes, domain: bytes) -> Any:
    """Appends the ``hmac-sha256=<hex>`` dim to a Float32/UInt8MultiArray (in place; returns it)."""
    digest = auth.tag(key, domain, _array_parts(msg, _data_bytes(msg)))
    msg.layout.dim = [*msg.layout.dim, MultiArrayDimension(label=TAG_PREFIX + digest, size=0, stride=0)]
    return msg


def check_tag(msg: Any, key: bytes | None, domain: bytes) -> None:
    """With a key: the last dim must be a valid tag (``untagged``, ``bad_tag``), removed once checked.
    Without one, a tagged message is refused (``unexpected_tag``): the two ends disagree on the key."""
    dims = list(msg.layout.dim)
    match = _TAG_RE.match(dims[-1].label) if dims else None
    tagged = bool(dims) and dims[-1].label.startswith(TAG_PREFIX)
    if key is None:
        if tagged:
            raise MessageRejected("unexpected_tag", "message carries an HMAC tag but this node has no run key "
                                  "(parameter run_key_file)")
        return
    if not tagged:
        raise MessageRejected("untagged", "no hmac-sha256 dim: this graph requires the run key")
    if match is None:
        raise MessageRejected("bad_tag", "the hmac-sha256 dim is not 64 hex digits")
    msg.layout.dim = dims[:-1]
    if not auth.verify(key, domain, _array_parts(msg, _data_bytes(msg)), match.group(1)):
        raise MessageRejected("bad_tag", "HMAC does not match: another key, or the message was changed")


# ------------------------------------------------------------------------------------------- time


def stamp_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def _doubles(values: Any) -> array.array:
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


# ------------------------------------------------------------------------------------ joint states


def joint_state_msg(names: Sequence[str], positions: Sequence[float], stamp: Time) -> JointState:
    msg = JointState()
    msg.header.stamp = stamp
    msg.header.frame_id = contract.WORLD_FRAME
    msg.name = list(names)
    msg.position = _doubles(positions)
    return msg


def joint_state_from_msg(msg: JointState, expected_names: Sequence[str] | None = None) -> dict[str, float]:
    names, pos = list(msg.name), np.asarray(msg.position, dtype=np.float64)
    if len(names) != len(pos):
        raise MessageRejected("length", f"{len(names)} joint names but {len(pos)} positions")
    if not np.all(np.isfinite(pos)):
        raise MessageRejected("non_finite", "joint positions contain NaN/inf")
    if expected_names is not None and names != list(expected_names):
        raise MessageRejected("names", f"joint names {clip(names[:3])}... differ from the configured ones")
    return dict(zip(names, pos.tolist(), strict=True))


# ------------------------------------------------------------------------------------------ poses


def pose_msg(position: Sequence[float], orientation: Sequence[float], stamp: Time) -> PoseStamped:
    """``orientation`` is (x, y, z, w), as PyBullet gives it."""
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = contract.WORLD_FRAME
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(v) for v in position)
    q.x, q.y, q.z, q.w = (float(v) for v in orientation)
    return msg


def pose_from_msg(msg: PoseStamped) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """(position, orientation (x, y, z, w)); the frame must be ``world`` and the quaternion unit length."""
    if msg.header.frame_id != contract.WORLD_FRAME:
        raise MessageRejected("frame", f"frame_id {clip(msg.header.frame_id)!r}, expected {contract.WORLD_FRAME!r}")
    p, q = msg.pose.position, msg.pose.orientation
    position = (p.x, p.y, p.z)
    orientation = (q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in position + orientation):
        raise MessageRejected("non_finite", "pose contains NaN/inf")
    norm = math.sqrt(sum(v * v for v in orientation))
    if abs(norm - 1.0) > 1e-3:
        raise MessageRejected("quaternion", f"orientation is not a unit quaternion (norm {norm:.4f})")
    return position, orientation


# -------------------------------------------------------------------------------------- footprint

FOOTPRINT_CORNERS = 4
#: A footprint is a rectangle within this relative tolerance of its longest side, plus an absolute one:
#: float32 corners of a tray-sized scene are off by ~1e-7 m from the rectangle they were rounded from.
FOOTPRINT_RELATIVE_TOLERANCE = 1e-3
FOOTPRINT_ABSOLUTE_TOLERANCE_M = 1e-6


def footprint_to_msg(corners: np.ndarray, stamp: Time, top_z: float = 0.0) -> PolygonStamped:
    """The footprint rectangle (4 x 2 world-xy corners, ``kuka_rl.task.footprint_rectangle``) as a polygon at
    z = ``top_z``, the world z of the object's highest point (``footprint_top_z_from_msg``); float32 corners and
    height are carried exactly (Point32 is float32)."""
    return _polygon_msg(np.asarray(corners, dtype=np.float32).reshape(FOOTPRINT_CORNERS, 2), stamp, top_z)


def _polygon_msg(xy: np.ndarray, stamp: Time, z: float = 0.0) -> PolygonStamped:
    """Points (N x 2 float32, world xy) as a polygon at height ``z`` in frame ``world``."""
    msg = PolygonStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = contract.WORLD_FRAME
    msg.polygon.points = [Point32(x=float(x), y=float(y), z=float(z)) for x, y in xy]
    return msg


def footprint_from_msg(msg: PolygonStamped) -> np.ndarray:
    """The footprint's corners (4 x 2 float32, world xy): frame ``world``, 4 finite points forming a rectangle
    whose sides are at most ``MAX_FOOTPRINT_SIDE``; their z is the object's height (``footprint_top_z_from_msg``)."""
    if msg.header.frame_id != contract.WORLD_FRAME:
        raise MessageRejected("frame", f"frame_id {clip(msg.header.frame_id)!r}, expected {contract.WORLD_FRAME!r}")
    points = msg.polygon.points
    if len(points) != FOOTPRINT_CORNERS:
        raise MessageRejected("size", f"{len(points)} points, a footprint has {FOOTPRINT_CORNERS} corners")
    if not all(math.isfinite(v) for p in points for v in (p.x, p.y, p.z)):
        raise MessageRejected("non_finite", "footprint contains NaN/inf")
    corners = np.asarray([(p.x, p.y) for p in points], dtype=np.float32)
    sides = np.roll(corners, -1, axis=0).astype(np.float64) - corners  # c0->c1, c1->c2, c2->c3, c3->c0
    lengths = np.hypot(sides[:, 0], sides[:, 1])
    tolerance = FOOTPRINT_RELATIVE_TOLERANCE * lengths.max() + FOOTPRINT_ABSOLUTE_TOLERANCE_M
    opposite_gap = max(np.hypot(*(sides[0] + sides[2])), np.hypot(*(sides[1] + sides[3])))
    corner_dot = abs(float(sides[0] @ sides[1])) / max(lengths[0], lengths[1], FOOTPRINT_ABSOLUTE_TOLERANCE_M)
    if opposite_gap > tolerance or corner_dot > tolerance:
        raise MessageRejected("shape", f"the 4 corners in order are not a rectangle (opposite sides differ by "
                              f"{opposite_gap:.3g} m, a corner is off square by {corner_dot:.3g} m)")
    if lengths.max() > MAX_FOOTPRINT_SIDE:
        raise MessageRejected("range", f"a footprint side of {lengths.max():.3g} m, at most {MAX_FOOTPRINT_SIDE} m")
    return corners


def footprint_top_z_from_msg(msg: PolygonStamped) -> float:
    """The world z of the object's highest point: the highest z of a footprint's points (``footprint_from_msg``
    validates the message first), within ``contract.MAX_TOP_Z_M`` of the world origin."""
    top_z = max(p.z for p in msg.polygon.points)
    if abs(top_z) > contract.MAX_TOP_Z_M:
        raise MessageRejected("range", f"footprint height z = {top_z:.3g} m, at most {contract.MAX_TOP_Z_M} m from "
                              "the world origin")
    return top_z


def silhouette_to_msg(hull: np.ndarray, stamp: Time) -> PolygonStamped:
    """The silhouette's convex hull (M x 2 world xy, ``kuka_rl.task.convex_hull``) as a polygon at z = 0;
    float32 points are carried exactly."""
    return _polygon_msg(np.asarray(hull, dtype=np.float32).reshape(-1, 2), stamp)


def silhouette_from_msg(msg: PolygonStamped) -> np.ndarray:
    """The silhouette's outline (M x 2 float32, world xy): frame ``world``, 1 to ``contract.MAX_SILHOUETTE_POINTS``
    finite points, no two further apart than ``MAX_FOOTPRINT_SIDE``. Its convex hull is what the features read,
    so a driver may send the outline unordered or not convex; z is not used."""
    if msg.header.frame_id != contract.WORLD_FRAME:
        raise MessageRejected("frame", f"frame_id {clip(msg.header.frame_id)!r}, expected {contract.WORLD_FRAME!r}")
    points = msg.polygon.points
    if not 1 <= len(points) <= contract.MAX_SILHOUETTE_POINTS:
        raise MessageRejected("size", f"{len(points)} points, a silhouette has 1 to {contract.MAX_SILHOUETTE_POINTS}")
    if not all(math.isfinite(v) for p in points for v in (p.x, p.y, p.z)):
        raise MessageRejected("non_finite", "silhouette contains NaN/inf")
    outline = np.asarray([(p.x, p.y) for p in points], dtype=np.float32)
    spread = outline.astype(np.float64)
    diameter = float(np.sqrt(((spread[:, None, :] - spread[None, :, :]) ** 2).sum(axis=-1).max()))
    if diameter > MAX_FOOTPRINT_SIDE:
        raise MessageRejected("range", f"silhouette points {diameter:.3g} m apart, at most {MAX_FOOTPRINT_SIDE} m")
    return convex_hull(outline)


#: The one point layout ``object_cloud`` carries: x, y, z float32 at offsets 0, 4, 8, little-endian, 12 bytes a point
CLOUD_FIELDS = (("x", 0), ("y", 4), ("z", 8))
CLOUD_POINT_STEP = 12


def cloud_to_msg(points: np.ndarray, stamp: Time) -> PointCloud2:
    """The object's top-surface points (N x 3 float32, world) as an unorganized PointCloud2 (height 1); the
    float32 coordinates are carried exactly."""
    xyz = np.ascontiguousarray(np.asarray(points, dtype="<f4").reshape(-1, 3))
    msg = PointCloud2()
    msg.header.stamp = stamp
    msg.header.frame_id = contract.WORLD_FRAME
    msg.height, msg.width = 1, len(xyz)
    msg.fields = [PointField(name=name, offset=offset, datatype=PointField.FLOAT32, count=1)
                  for name, offset in CLOUD_FIELDS]
    msg.is_bigendian, msg.point_step, msg.row_step = False, CLOUD_POINT_STEP, CLOUD_POINT_STEP * len(xyz)
    msg.data = xyz.tobytes()
    msg.is_dense = True
    return msg


def cloud_from_msg(msg: PointCloud2) -> np.ndarray:
    """The object's top-surface points (N x 3 float32, world): frame ``world``, fields x, y, z FLOAT32 (offsets
    0, 4, 8; more fields after them are skipped), little-endian, ``data`` the size its header says, 0 to
    ``contract.MAX_CLOUD_POINTS`` finite points, none further than ``MAX_FOOTPRINT_SIDE`` from another."""
    if msg.header.frame_id != contract.WORLD_FRAME:
        raise MessageRejected("frame", f"frame_id {clip(msg.header.frame_id)!r}, expected {contract.WORLD_FRAME!r}")
    fields = [(f.name, f.offset, f.datatype, f.count) for f in msg.fields[: len(CLOUD_FIELDS)]]
    if fields != [(name, offset, PointField.FLOAT32, 1) for name, offset in CLOUD_FIELDS] or msg.is_bigendian:
        raise MessageRejected("layout", f"fields {clip(fields)}{' big-endian' if msg.is_bigendian else ''}; "
                              "expected x, y, z FLOAT32 at offsets 0, 4, 8, little-endian")
    count = msg.height * msg.width
    if count > contract.MAX_CLOUD_POINTS:
        raise MessageRejected("size", f"{count} points, at most {contract.MAX_CLOUD_POINTS}")
    if msg.point_step < CLOUD_POINT_STEP or msg.row_step != msg.point_step * msg.width or (
            len(msg.data) != msg.row_step * msg.height):
        raise MessageRejected("size", f"{len(msg.data)} data bytes for {msg.height} x {msg.width} points of "
                              f"{msg.point_step} bytes (row_step {msg.row_step})")
    raw = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(count, msg.point_step)
    xyz = np.ascontiguousarray(raw[:, :CLOUD_POINT_STEP]).view("<f4").reshape(count, 3)
    points = xyz.astype(np.float32, copy=False)  # native float32: no copy on a little-endian host
    if not np.isfinite(points).all():
        raise MessageRejected("non_finite", "cloud contains NaN/inf")
    span = float(np.ptp(points.astype(np.float64), axis=0).max()) if count else 0.0
    if span > MAX_FOOTPRINT_SIDE:
        raise MessageRejected("range", f"cloud spans {span:.3g} m along an axis, at most {MAX_FOOTPRINT_SIDE} m")
    return points


# --------------------------------------------------------------------------------------- commands


def action_to_twist(action: Sequence[float], height_hack: bool, stamp: Time) -> TwistStamped:
    """The env's continuous action (dx, dy, [dz,] da) in [-1, 1] as an end-effector velocity command."""
    a = [float(v) for v in action]
    want = 3 if height_hack else 4
    if len(a) != want:
        raise ValueError(f"action must have {want} values, got {len(a)}")
    msg = TwistStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = contract.WORLD_FRAME
    lin, ang = msg.twist.linear, msg.twist.angular
    lin.x = a[0] * contract.LINEAR_SPEED_PER_UNIT
    lin.y = a[1] * contract.LINEAR_SPEED_PER_UNIT
    lin.z = -contract.LINEAR_SPEED_PER_UNIT if height_hack else a[2] * contract.LINEAR_SPEED_PER_UNIT
    ang.z = a[-1] * contract.YAW_RATE_PER_UNIT
    return msg


def twist_to_action(msg: TwistStamped, height_hack: bool) -> np.ndarray:
    """The env's continuous action for a command: displacement / DV, yaw / DA, clipped to [-1, 1]."""
    if msg.header.frame_id != contract.WORLD_FRAME:
        raise MessageRejected("frame", f"frame_id {clip(msg.header.frame_id)!r}, expected {contract.WORLD_FRAME!r}")
    lin, ang = msg.twist.linear, msg.twist.angular
    values = (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
    if not all(math.isfinite(v) for v in values):
        raise MessageRejected("non_finite", f"twist contains NaN/inf: {values}")
    v = contract.LINEAR_SPEED_PER_UNIT
    parts = [lin.x / v, lin.y / v] + ([] if height_hack else [lin.z / v]) + [ang.z / contract.YAW_RATE_PER_UNIT]
    return np.clip(np.asarray(parts, dtype=np.float64), -1.0, 1.0)


# ------------------------------------------------------------------------------------- diagnostics


def status_msg(name: str, values: Mapping[str, Any], stamp: Time, hardware_id: str = "",
               message: str = "") -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    status = DiagnosticStatus(level=DiagnosticStatus.OK, name=name, message=message, hardware_id=hardware_id)
    status.values = [KeyValue(key=k, value=_text(v)) for k, v in values.items()]
    msg.status = [status]
    return msg


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, dict | list | tuple):
        return json.dumps(value)
    return str(value)


def status_from_msg(msg: DiagnosticArray, name: str, required: Sequence[str] = ()) -> dict[str, str]:
    """Key/values of the status called ``name``; rejects a message without it or missing keys."""
    for status in msg.status:
        if status.name == name:
            values = {kv.key: kv.value for kv in status.values}
            missing = [k for k in required if k not in values]
            if missing:
                raise MessageRejected("layout", f"status {name!r} lacks keys {missing}")
            return values
    raise MessageRejected("layout", f"no DiagnosticStatus named {name!r}")


@dataclass(frozen=True)
class EpisodeStatus:
    episode: int
    step: int
    reward: float
    done: bool
    grasp_success: bool
    object_id: int


def episode_status_from_msg(msg: DiagnosticArray) -> EpisodeStatus:
    v = status_from_msg(msg, contract.EPISODE_STATUS_NAME, ("episode", "step", "reward", "done", "grasp_success",
                                                             "object_id"))
    try:
        out = EpisodeStatus(int(v["episode"]), int(v["step"]), float(v["reward"]), _bool(v["done"]),
                            _bool(v["grasp_success"]), int(v["object_id"]))
    except ValueError as error:
        raise MessageRejected("value", f"episode status: {error}") from None
    if not math.isfinite(out.reward):
        raise MessageRejected("non_finite", "episode status reward is NaN/inf")
    if not 0 <= out.step <= contract.MAX_EPISODE_STEPS:
        raise MessageRejected("value", f"episode status step {out.step} outside 0..{contract.MAX_EPISODE_STEPS}")
    return out


def _bool(text: str) -> bool:
    if text in ("true", "True", "1"):
        return True
    if text in ("false", "False", "0"):
        return False
    raise ValueError(f"not a boolean: {text!r}")


# ----------------------------------------------------------------------------------------- episodes


@dataclass(frozen=True)
class EpisodeLayout:
    obs_dim: int  # features, without any HER goal
    action_dim: int  # 1 for a discrete index

    @property
    def fields(self) -> int:
        return 2 * self.obs_dim + self.action_dim + EPISODE_EXTRA_FIELDS


def episode_msg(ep: Episode, run_key: bytes | None = None) -> Float32MultiArray:
    t = len(ep.reward)
    layout = EpisodeLayout(ep.obs.shape[1], ep.action.reshape(t, -1).shape[1])
    if not _ID_RE.match(ep.actor_id):
        raise ValueError(f"actor id {ep.actor_id!r} must match {_ID_RE.pattern}")
    rows = np.concatenate([
        ep.obs, ep.action.reshape(t, -1), ep.reward.reshape(t, 1), ep.next_obs, ep.done.reshape(t, 1),
        np.full((t, 1), ep.object_id), np.broadcast_to(np.asarray(ep.final_rel, dtype=np.float64), (t, 3)),
    ], axis=1).astype(np.float32)
    msg = Float32MultiArray()
    f = layout.fields
    msg.layout.dim = [
        MultiArrayDimension(label=f"transitions actor={ep.actor_id} session={ep.session} seq={ep.seq}", size=t,
                            stride=t * f),
        MultiArrayDimension(label=f"fields obs={layout.obs_dim} action={layout.action_dim}", size=f, stride=f),
    ]
    msg.layout.data_offset = 0
    data = array.array("f")
    data.frombytes(rows.tobytes())
    msg.data = data
    return msg if run_key is None else sign(msg, run_key, EPISODES_TAG_DOMAIN)


def max_episode_bytes(layout: EpisodeLayout, max_steps: int = contract.MAX_EPISODE_STEPS) -> int:
    """The largest serialized episode message of ``layout``: ``max_steps`` rows, labels, a tag."""
    return max_steps * layout.fields * 4 + 4096


def episode_from_msg(
    msg: Float32MultiArray,
    layout: EpisodeLayout,
    known_object_ids: set[int] | frozenset[int],
    *,
    discrete_actions: int = 0,
    max_steps: int = contract.MAX_EPISODE_STEPS,
    feature_names: Sequence[str] | None = None,
    run_key: bytes | None = None,
) -> Episode:
    """Validates and decodes an episode; ``discrete_actions`` > 0: the action is an index below it.

    The tag is checked first (``check_tag``: with ``run_key``, nothing untagged or wrongly tagged is
    read further). With ``feature_names`` it must also be plausible (``check_plausible``): finite is
    not enough, one episode of 3e38s would poison the learner's networks. A tagged episode refused for
    its content carries its (stream, seq) in ``episode_key``: the same message would be refused again,
    so the learner acknowledges that seq instead of having it resent for ever.
    """
    check_tag(msg, run_key, EPISODES_TAG_DOMAIN)
    try:
        return _decode_episode(msg, layout, known_object_ids, discrete_actions, max_steps, feature_names)
    except MessageRejected as error:
        label = msg.layout.dim[0].label if len(msg.layout.dim) == 2 else ""
        if (named := _TRANSITIONS_RE.match(label)) is not None:
            error.episode_key = (f"{named.group(1)}/{named.group(2)}", int(named.group(3)))
        raise


def _decode_episode(msg: Float32MultiArray, layout: EpisodeLayout, known_object_ids: set[int] | frozenset[int],
                    discrete_actions: int, max_steps: int, feature_names: Sequence[str] | None) -> Episode:
    dims = list(msg.layout.dim)
    if len(dims) != 2 or msg.layout.data_offset != 0:
        raise MessageRejected("layout", f"expected 2 dims and data_offset 0, got {len(dims)} dims")
    m0, m1 = _TRANSITIONS_RE.match(dims[0].label), _FIELDS_RE.match(dims[1].label)
    if m0 is None or m1 is None:
        raise MessageRejected("layout", f"dim labels {clip(repr(dims[0].label))}, {clip(repr(dims[1].label))} do "
                              "not follow the contract")
    actor_id, session, seq = m0.group(1), m0.group(2), int(m0.group(3))
    t, f = int(dims[0].size), int(dims[1].size)
    got = EpisodeLayout(int(m1.group(1)), int(m1.group(2)))
    if got != layout or f != layout.fields:
        raise MessageRejected(
            "fields", f"episode has obs={got.obs_dim} action={got.action_dim} ({f} fields), this learner expects "
            f"obs={layout.obs_dim} action={layout.action_dim} ({layout.fields} fields)")
    if not 1 <= t <= max_steps:
        raise MessageRejected("steps", f"{t} transitions, expected 1..{max_steps}")
    data = np.frombuffer(msg.data, dtype=np.float32) if isinstance(msg.data, array.array) else np.asarray(
        msg.data, dtype=np.float32)
    if data.size != t * f or dims[0].stride != t * f or dims[1].stride != f:
        raise MessageRejected(
            "length", f"{data.size} values for {t} x {f} (strides {dims[0].stride}, {dims[1].stride})")
    if not np.all(np.isfinite(data)):
        raise MessageRejected("non_finite", "episode contains NaN/inf")
    rows = data.reshape(t, f)
    d, a = layout.obs_dim, layout.action_dim
    obs, action = rows[:, :d], rows[:, d:d + a]
    reward, next_obs = rows[:, d + a], rows[:, d + a + 1:2 * d + a + 1]
    done, object_ids, final_rel = rows[:, 2 * d + a + 1], rows[:, 2 * d + a + 2], rows[:, 2 * d + a + 3:]
    if np.any((done != 0) & (done != 1)) or np.any(done[:-1] != 0):
        raise MessageRejected("done", "done must be 0/1 and only the last transition may be terminal")
    if np.any(object_ids != object_ids[0]) or object_ids[0] != round(float(object_ids[0])):
        raise MessageRejected("object_id", "object id must be one integer for the whole episode")
    object_id = int(object_ids[0])
    if object_id not in known_object_ids:
        raise MessageRejected("unknown_object", f"object id {object_id} is not in this learner's object set")
    if np.any(final_rel != final_rel[0]):
        raise MessageRejected("final_rel", "final relative position differs between rows")
    if discrete_actions:
        if a != 1 or np.any(action != np.round(action)) or np.any((action < 0) | (action >= discrete_actions)):
            raise MessageRejected("action", f"discrete actions must be integers in 0..{discrete_actions - 1}")
    elif np.any(np.abs(action) > 1.0 + 1e-6):
        raise MessageRejected("action", "continuous actions must lie in [-1, 1]")
    episode = Episode(obs=obs.copy(), action=action.copy(), reward=reward.copy(), next_obs=next_obs.copy(),
                      done=done.copy(), object_id=object_id, final_rel=final_rel[0].astype(np.float64),
                      actor_id=actor_id, seq=seq, session=session)
    if feature_names is not None:
        check_plausible(episode, feature_names)
    return episode


#: Slack on the task's feature bounds (float32 rounding of yaw = pi, sin/cos = 1).
FEATURE_MARGIN = 1e-3
#: The relative object position an arm over the tray can see, in metres (the tray spans 0.3 m).
MAX_RELATIVE_DISTANCE = 1.5


def check_plausible(episode: Episode, feature_names: Sequence[str]) -> None:
    """Features inside the task's observation bounds, grasp rewards 0/1 with only the last one possibly 1,
    ``final_rel`` inside the workspace and equal to the last observation's (the one way it is derived)."""
    low, high = feature_bounds(feature_names)
    for name, rows in (("obs", episode.obs), ("next_obs", episode.next_obs)):
        outside = (rows < low - FEATURE_MARGIN) | (rows > high + FEATURE_MARGIN)
        if np.any(outside):
            column = int(np.argwhere(outside)[0][1])
            raise MessageRejected("implausible", f"{name} feature {feature_names[column]!r} outside "
                                  f"[{low[column]}, {high[column]}]")
    if np.any((episode.reward != 0) & (episode.reward != 1)) or np.any(episode.reward[:-1] != 0):
        raise MessageRejected("implausible", "rewards must be 0/1 grasp rewards, only the last one possibly 1")
    relative = np.asarray(episode.next_obs[-1, relative_columns(feature_names)], dtype=np.float64)
    if np.any(np.abs(episode.final_rel) > MAX_RELATIVE_DISTANCE):
        raise MessageRejected("implausible", f"final_rel {episode.final_rel.tolist()} outside the workspace")
    if not np.allclose(episode.final_rel, relative, atol=1e-6):
        raise MessageRejected("implausible", "final_rel differs from the last observation's object_dx/dy/dz")
    if np.any(np.abs(episode.obs[:, relative_columns(feature_names)]) > MAX_RELATIVE_DISTANCE):
        raise MessageRejected("implausible", "object position relative to the gripper outside the workspace")


# ------------------------------------------------------------------------------------------ weights


@dataclass(frozen=True)
class Weights:
    """One ``/policy_weights`` message: ``version`` counts within the learner ``session`` (random per
    learner process), ``stamp_ns`` is the learner's clock when it was published (a republished version
    gets a new stamp: the sign that the session is alive)."""

    version: int
    session: str
    stamp_ns: int
    payload: bytes


def _labelled_bytes(label: str, data: bytes, run_key: bytes | None, domain: bytes) -> UInt8MultiArray:
    """A UInt8MultiArray of one dim labelled ``label`` holding ``data`` (tagged with a run key)."""
    msg = UInt8MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=len(data), stride=len(data))]
    msg.data = data
    return msg if run_key is None else sign(msg, run_key, domain)


def _read_labelled(msg: UInt8MultiArray, run_key: bytes | None, domain: bytes, label_re: re.Pattern,
                   expected: str) -> tuple[re.Match, bytes]:
    """The tag first (``check_tag``), then one dim whose label matches ``label_re`` and a length that agrees."""
    check_tag(msg, run_key, domain)
    dims = list(msg.layout.dim)
    m = label_re.match(dims[0].label) if len(dims) == 1 else None
    if m is None:
        raise MessageRejected("layout", f"expected one dim labelled {expected!r}")
    data = msg.data.tobytes() if isinstance(msg.data, array.array) else bytes(msg.data)
    if len(data) != dims[0].size:
        raise MessageRejected("length", f"{len(data)} bytes, layout says {dims[0].size}")
    return m, data


def weights_msg(payload: bytes, version: int, session: str = "0", stamp_ns: int = 0,
                run_key: bytes | None = None) -> UInt8MultiArray:
    label = f"version={int(version)} session={session} stamp={int(stamp_ns)}"
    return _labelled_bytes(label, payload, run_key, WEIGHTS_TAG_DOMAIN)


def parse_weights(msg: UInt8MultiArray, run_key: bytes | None = None) -> Weights:
    """The tag, the label and the length; the payload is not decoded here."""
    m, data = _read_labelled(msg, run_key, WEIGHTS_TAG_DOMAIN, _WEIGHTS_RE, "version=N session=<hex> stamp=<ns>")
    return Weights(int(m.group(1)), m.group(2), int(m.group(3)), data)


def weights_from_msg(msg: UInt8MultiArray) -> tuple[int, bytes]:
    """(version, payload) of an untagged weights message."""
    weights = parse_weights(msg)
    return weights.version, weights.payload


def check_policy(state: Mapping[str, Any], want_shapes: Mapping[str, tuple[int, ...]]) -> None:
    """Decoded weights fit the receiver's agent (names, shapes) and hold finite floats only: a NaN
    policy would send NaN commands."""
    import torch

    if {k: tuple(v.shape) for k, v in state.items()} != dict(want_shapes):
        raise MessageRejected("mismatch", "weights do not fit this actor's agent (keys or shapes differ)")
    for name, tensor in state.items():
        if not tensor.is_floating_point() or not bool(torch.isfinite(tensor).all()):
            raise MessageRejected("non_finite", f"tensor {clip(name)} is not finite floating point")


def encode_policy(state: Mapping[str, Any], version: int, agent_name: str) -> bytes:
    from safetensors.torch import save as save_torch_bytes

    return save_torch_bytes({k: v.detach().contiguous() for k, v in state.items()},
                            metadata={"version": str(int(version)), "agent": agent_name})


def decode_policy(payload: bytes) -> dict[str, Any]:
    from safetensors import SafetensorError
    from safetensors.torch import load as load_torch_bytes

    try:
        return load_torch_bytes(payload)
    except (SafetensorError, ValueError, RuntimeError, UnicodeDecodeError) as error:
        raise MessageRejected("safetensors", f"weights are not valid safetensors: {error}") from None


# ------------------------------------------------------------------------------------------ acks


@dataclass(frozen=True)
class Acks:
    """One ``/episode_acks`` message: the seqs of ``stream`` that learner session ``learner`` has stored
    (``ranges``: sorted disjoint [start, end)); ``done``: its episode budget is in."""

    learner: str
    stream: str
    done: bool
    stamp_ns: int
    ranges: tuple[tuple[int, int], ...]


def max_acks_bytes() -> int:
    return MAX_ACK_RANGES * 16 + 1024


def acks_msg(acks: Acks, run_key: bytes | None = None) -> UInt8MultiArray:
    data = np.asarray(acks.ranges, dtype="<i8").reshape(-1).tobytes()
    label = f"acks learner={acks.learner} stream={acks.stream} done={int(acks.done)} stamp={int(acks.stamp_ns)}"
    return _labelled_bytes(label, data, run_key, ACKS_TAG_DOMAIN)


def parse_acks(msg: UInt8MultiArray, run_key: bytes | None = None) -> Acks:
    """The tag, the label, then the ranges (sorted, disjoint, non-negative, at most MAX_ACK_RANGES)."""
    m, data = _read_labelled(msg, run_key, ACKS_TAG_DOMAIN, _ACKS_RE,
                             "acks learner=<hex> stream=<actor/session> done=<0|1> stamp=<ns>")
    if len(data) % 16 or len(data) > MAX_ACK_RANGES * 16:
        raise MessageRejected("length", f"{len(data)} bytes: at most {MAX_ACK_RANGES} pairs of int64")
    flat = np.frombuffer(data, dtype="<i8")
    ranges = tuple((int(a), int(b)) for a, b in flat.reshape(-1, 2))
    if any(a < 0 or b <= a for a, b in ranges) or any(ranges[i][1] > ranges[i + 1][0] for i in range(len(ranges) - 1)):
        raise MessageRejected("ranges", "ack ranges must be sorted, disjoint, non-negative [start, end) pairs")
    return Acks(m.group(1), m.group(2), m.group(3) == "1", int(m.group(4)), ranges)
