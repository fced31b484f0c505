"""The arm-driver contract as rules: an id, MUST or SHOULD, the text, and a check on decoded values.

A driver (sim_node, or a real arm's adapter) that keeps the MUSTs drives an unmodified actor_node;
the SHOULDs keep it comparable with the simulator the policy was trained in. docs/real-robot.md,
"The driver contract", is the table of ``RULES`` (``markdown_table()`` writes it).

The checks take plain values (what ``kuka_rl.ros.messages`` decodes: positions, quaternions (x, y, z,
w), ``EpisodeStatus``, key/value dicts) and return ``None`` when the rule holds, else a sentence saying
how it was broken. Two users:

- ``DriverMonitor`` (used by ``RemoteArm``, so by every actor_node): runs the checks the actor can make
  on the answers it matches. A broken MUST rejects the reset or the answer with ``DriverRuleViolation``
  (the message names the rule) and is counted in ``actor_status`` ``messages_rejected`` as
  ``"<topic>:<rule id>"``; a broken SHOULD is logged once per rule and counted in ``warnings``;
- ``kuka_rl check-driver`` (kuka_rl/devtools/check_driver.py): runs every check against a live driver,
  plus the probes only a tester can make (stale, duplicate, malformed and future commands).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from kuka_rl.ros import contract
from kuka_rl.task import BASE_FEATURES, DA, GRASP_HEIGHT, MAX_STEPS, wrap_angle

MUST, SHOULD = "MUST", "SHOULD"

#: The simulated flange position after a reset (KukaGraspEnv.observed_poses, every seed: the arm goes home).
START_POSITION = (0.532, -0.001, 0.476)
START_POSITION_TOLERANCE_M = 0.02
#: The simulated gripper orientation after a reset, (x, y, z, w): pi about y (measured: (-0.0001, 1.0, 0.0002,
#: 0.0007)); its yaw (``kuka_rl.task.yaw_from_quaternion``) is pi (measured -3.14139, the same heading).
START_ORIENTATION = (0.0, 1.0, 0.0, 0.0)
START_YAW = math.pi
START_YAW_TOLERANCE_RAD = 0.35
#: Largest angle between the gripper's z axis and world -z (the sim tilts up to 16.0 deg: bench/driver_conventions.py).
POINTING_DOWN_TOLERANCE_DEG = 30.0
#: The yaw-sign check needs a commanded turn of at least this much ...
YAW_SIGN_MIN_TURN_RAD = 0.1
#: ... and calls it wrong when the gripper turned the other way by more than this fraction of it.
YAW_SIGN_WRONG_FRACTION = 0.5
MIN_ARM_JOINTS = 7  # the iiwa's
#: How far a reset stamp may be from the receiver's clock (actor_node.future_tolerance_s's default).
CLOCK_TOLERANCE_S = 2.0
STATUS_COUNTER_KEYS = tuple(k for k in contract.EPISODE_STATUS_KEYS if k.startswith("commands_") or k == "resets")
CANONICAL_BOOLEANS = ("true", "false")
DIAGNOSTIC_LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
#: Columns of the observation (kuka_rl.task.compose_features) the actor's checks read.
GRIPPER_XYZ = [BASE_FEATURES.index(n) for n in ("gripper_x", "gripper_y", "gripper_z")]
GRIPPER_YAW = BASE_FEATURES.index("gripper_yaw")


@dataclass(frozen=True)
class Rule:
    id: str
    level: str  # MUST or SHOULD
    title: str
    text: str  # the normative sentence
    actor: str  # what actor_node does when a driver breaks it (the probe checks every rule)


RULES: tuple[Rule, ...] = (
    Rule("R1", MUST, "graph",
         "In the arm's namespace: serve `reset_episode` (std_srvs/srv/Trigger), subscribe `ee_cmd` "
         "(geometry_msgs/msg/TwistStamped), publish `gripper_pose` and `object_pose` "
         "(geometry_msgs/msg/PoseStamped) and `episode_status` (diagnostic_msgs/msg/DiagnosticArray), all "
         "reliable and volatile (`kuka_rl.ros.qos`). `joint_states` is optional.",
         "waits until all five are on the graph; `ArmTimeout` 'sim not available' after `sim_timeout_s`"),
    Rule("R2", MUST, "reset response",
         "`reset_episode` answers `success: true` and `message` = JSON `{\"object_id\": int, \"episode\": int, "
         "\"stamp\": {\"sec\": int, \"nanosec\": int}}`; a failed reset answers `success: false` and "
         "`{\"error\": \"...\"}`.",
         "reset failed (`reset_episode:response`), retried at once"),
    Rule("R3", MUST, "object id",
         "`object_id` (in the response and in every `episode_status` of the episode) is one id of the run's "
         "object set, `sim_node.objects` (`kuka_rl.envs.objects.resolve_object_ids`: `default` = 1-9 and 11, "
         "`train100` = 1-111 not ending in 0, `train`, `mix` and `mix_flat` = 0-999 not ending in 0, `test` = those "
         "ending in 0).",
         "reset or answer rejected (`reset_episode:R3`, `episode_status:R3`); the learner rejects such "
         "episodes too (`unknown_object`)"),
    Rule("R4", MUST, "reset answers",
         "After a successful reset publish one `gripper_pose`, `object_pose` and `episode_status`, each "
         "stamped exactly with the response's stamp, the status at step 0, done false, reward 0.0, "
         "grasp_success false; before or after returning the response (both work).",
         "waits for the three (`ArmTimeout` 'wait_obs'); a wrong status is rejected (`episode_status:R4`)"),
    Rule("R5", MUST, "reset stamp later",
         "Each reset's stamp is later than every stamp the driver answered before (resets and commands): "
         "max(now, last answered + 1 ns), as sim_node does. Answers are matched by stamp alone.",
         "reset rejected (`reset_episode:R5`) when its stamp is not later than the last answer it used (its "
         "answers would be dropped as late)"),
    Rule("R6", MUST, "reset stamp not ahead",
         "A reset stamp is at most `actor_node.future_tolerance_s` (2 s) ahead of the actor's clock.",
         "reset refused (`reset_episode:future_stamp`)"),
    Rule("R7", SHOULD, "reset stamp clock",
         "Stamp from the driver's ROS clock (system time, synchronised with the actor's host: chrony or PTP), "
         "when the first observation is taken: at most 2 s behind the actor's clock when it asked for the "
         "reset.",
         "not checked (a slow response looks the same); accepted"),
    Rule("R8", MUST, "start yaw",
         f"After a reset the gripper points down with yaw pi: `kuka_rl.task.yaw_from_quaternion` of the "
         f"orientation is within {START_YAW_TOLERANCE_RAD} rad of pi. The simulated start orientation is "
         f"(x, y, z, w) = {START_ORIENTATION}, pi about y; pi about x, (1, 0, 0, 0), also points down but has "
         f"yaw 0.",
         "reset rejected (`gripper_pose:R8`)"),
    Rule("R9", SHOULD, "start position",
         f"After a reset the flange is within {START_POSITION_TOLERANCE_M} m of {START_POSITION} m (world), "
         f"the simulated start.",
         "warned once; accepted"),
    Rule("R10", MUST, "pointing down",
         f"In every answer the gripper's z axis is within {POINTING_DOWN_TOLERANCE_DEG:g} deg of world -z.",
         "answer rejected (`gripper_pose:R10`)"),
    Rule("R11", MUST, "message format",
         "Poses in frame `world`, in metres, finite, with a unit quaternion (x, y, z, w) (norm within 1e-3); "
         "`episode_status` holds a DiagnosticStatus named `episode` with `episode`, `step`, `reward`, `done`, "
         "`grasp_success` and `object_id` as text (integers, a float, booleans), `step` in 0..8; no message "
         f"over `contract.MAX_BYTES` ({contract.MAX_BYTES[contract.GRIPPER_POSE]} bytes a pose, "
         f"{contract.MAX_BYTES[contract.EPISODE_STATUS]} a status or joint state, serialized).",
         "message rejected (`<topic>:frame`, `non_finite`, `quaternion`, `layout`, `value`, `oversize`); the "
         "wait times out"),
    Rule("R12", MUST, "answers",
         "For every accepted command publish one `gripper_pose`, `object_pose` and `episode_status`, stamped "
         "with the command's `header.stamp` exactly, once the action is done, within `actor_node.sim_timeout_s` "
         "(5 s by default). These three are all the actor waits for; with `sim_node.include_object_footprint` "
         "also `object_footprint` (geometry_msgs/msg/PolygonStamped), with `sim_node.include_object_silhouette` "
         "`object_silhouette` (the same type), with `sim_node.include_object_heightmap` `object_cloud` "
         "(sensor_msgs/msg/PointCloud2: x, y, z FLOAT32 little-endian, the object's top surface), stamped alike.",
         "waits for the three; `ArmTimeout` 'wait_step': the episode is dropped, the reset retried"),
    Rule("R13", MUST, "answers only",
         "The answer topics carry answers only (one per reset or accepted command), no periodic re-publishing.",
         "ignores stamps it does not wait for; they crowd its inbox of 16 pending stamps"),
    Rule("R14", MUST, "step count",
         f"`step` is 0 after the reset and k in the answer to the k-th accepted command; `done` is true after "
         f"the grasp (z <= {GRASP_HEIGHT} m) and at step {MAX_STEPS} at the latest.",
         "answer rejected (`episode_status:R14`)"),
    Rule("R15", MUST, "reward",
         "`reward` is 1.0 with `grasp_success` true in the final answer of a successful grasp, else 0.0 with "
         "`grasp_success` false.",
         "answer rejected (`episode_status:R15`); the learner rejects such episodes too (`implausible`)"),
    Rule("R16", MUST, "one action",
         "An accepted command is one action: `twist.linear` (m/s) and `twist.angular.z` (rad/s) held for 1/3 s, "
         "clipped to 0.18 m/s per axis and 0.75 rad/s (0.06 m, 0.25 rad per action); with `height_hack` the "
         "gripper goes down 0.06 m whatever `linear.z` says.",
         "not checked (the probe checks the displacement)"),
    Rule("R17", MUST, "yaw sign",
         "`twist.angular.z` turns the wrist about the flange axis, which points down: a positive value "
         "lowers the gripper yaw by angular.z x 1/3 s (clockwise seen from above), the opposite of a turn "
         "about world +z.",
         f"answer rejected (`gripper_pose:R17`) when a commanded turn of at least {YAW_SIGN_MIN_TURN_RAD} rad "
         f"went the other way by more than {YAW_SIGN_WRONG_FRACTION:g} of it"),
    Rule("R18", MUST, "stale and duplicate commands",
         "Refuse, without motion or answer, a command whose stamp is not later than the last accepted one "
         "(stale, duplicate) or that arrives while no episode runs.",
         "never sends one: its stamps strictly increase"),
    Rule("R19", SHOULD, "commands before the reset",
         "Refuse, without motion or answer, a command stamped before the episode's reset stamp (a late "
         "command of the last episode), as sim_node does.",
         "never sends one: it stamps commands after the reset stamp"),
    Rule("R20", MUST, "malformed commands",
         "Refuse, without motion or answer, a command in a frame other than `world` or with a NaN/inf field.",
         "never sends one"),
    Rule("R21", SHOULD, "future commands",
         "Refuse, without motion or answer, a command stamped more than 2 s (`sim_node.future_tolerance_s`) "
         "ahead of the driver's clock: accepting it would make every honest command after it stale.",
         "never sends one"),
    Rule("R22", SHOULD, "status counters",
         "`episode_status` also carries " + ", ".join(f"`{k}`" for k in STATUS_COUNTER_KEYS)
         + ": counts since the driver started.",
         "warned once when keys are missing; not read"),
    Rule("R23", SHOULD, "status text",
         "Integers in decimal, `reward` a decimal float (`1.0`), booleans `true`/`false`.",
         "also reads `True`/`False`/`1`/`0` (warned once)"),
    Rule("R24", SHOULD, "status level",
         "The status level is OK (0) while the driver works normally; `message` is free text (sim_node "
         "leaves it empty).",
         "logs a non-OK level with its message once; otherwise ignores level and message"),
    Rule("R25", SHOULD, "hardware_id",
         "`hardware_id` is the driver's namespace, e.g. `/arm0`.",
         "warned once; not read"),
    Rule("R26", SHOULD, "episode number",
         "`episode` counts successful resets from 1 (the first episode is 1), the same number in the response "
         "and in every `episode_status` of the episode.",
         "warned once; not read"),
    Rule("R27", SHOULD, "joint_states",
         f"If published (it is optional): one per answer with its stamp, the names of all the arm's joints "
         f"(at least {MIN_ARM_JOINTS}) and positions in rad; `header.frame_id` is not read.",
         "validates them (one name per position, finite: else `joint_states:length`/`non_finite`), warns once "
         f"for fewer than {MIN_ARM_JOINTS} names, never uses them to act"),
)
RULE: dict[str, Rule] = {rule.id: rule for rule in RULES}


def describe(rule_id: str) -> str:
    """'R8 (MUST, start yaw)': how messages and reports name a rule."""
    rule = RULE[rule_id]
    return f"{rule.id} ({rule.level}, {rule.title})"


def markdown_table() -> str:
    """The rules as the docs/real-robot.md table."""
    rows = ["| id | level | rule | actor_node, when a driver breaks it |", "|---|---|---|---|"]
    rows += [f"| {r.id} | {r.level} | **{r.title}**: {r.text} | {r.actor} |" for r in RULES]
    return "\n".join(rows)


# ----------------------------------------------------------------------------------------- geometry


def tilt_deg(orientation: Sequence[float]) -> float:
    """Angle between the gripper's z axis and world -z (0 = pointing straight down)."""
    x, y, _, _ = orientation
    down = -(1.0 - 2.0 * (x * x + y * y))  # minus the z component of the body z axis
    return math.degrees(math.acos(max(-1.0, min(1.0, down))))


# ------------------------------------------------------------------------- checks (None = the rule holds)


def check_object_id(object_id: int, object_ids: Collection[int], expected: int | None = None) -> str | None:
    """R3."""
    if object_id not in object_ids:
        return f"object_id {object_id} is not in the run's object set ({_ids_text(object_ids)})"
    if expected is not None and object_id != expected:
        return f"object_id {object_id} differs from the reset response's {expected}"
    return None


def check_reset_status(status: Any) -> str | None:
    """R4: the first answer of an episode."""
    if (status.step, status.done, status.reward, status.grasp_success) != (0, False, 0.0, False):
        return (f"after a reset the status says step {status.step}, done {status.done}, reward {status.reward}, "
                f"grasp_success {status.grasp_success}; expected 0, false, 0.0, false")
    return None


def check_reset_stamp_later(stamp_ns: int, last_ns: int | None) -> str | None:
    """R5; ``last_ns``: the latest stamp answered (the probe) or sent (the actor) before this reset."""
    if last_ns is not None and last_ns >= 0 and stamp_ns <= last_ns:
        return (f"reset stamp {_stamp_text(stamp_ns)} is not later than {_stamp_text(last_ns)}, a stamp already "
                f"used (answers are matched by stamp)")
    return None


def check_reset_stamp_ahead(stamp_ns: int, now_ns: int, tolerance_s: float = CLOCK_TOLERANCE_S) -> str | None:
    """R6; ``now_ns``: the receiver's clock when the response arrived."""
    ahead = (stamp_ns - now_ns) / 1e9
    if ahead > tolerance_s:
        return f"reset stamped {ahead:.3g} s ahead of the receiver's clock (at most {tolerance_s:g})"
    return None


def check_reset_stamp_clock(stamp_ns: int, now_ns: int, tolerance_s: float = CLOCK_TOLERANCE_S) -> str | None:
    """R7; ``now_ns``: the receiver's clock when the reset was requested (the probe) or answered (the actor)."""
    behind = (now_ns - stamp_ns) / 1e9
    if behind > tolerance_s:
        return (f"reset stamped {behind:.3g} s behind the receiver's clock (at most {tolerance_s:g}): not the ROS "
                f"clock at the observation, or clocks not synchronised")
    return None


def check_start_yaw(yaw: float) -> str | None:
    """R8; ``yaw`` = ``yaw_from_quaternion`` of the gripper orientation (the observation's gripper_yaw)."""
    if abs(wrap_angle(yaw - START_YAW)) > START_YAW_TOLERANCE_RAD:
        return (f"gripper yaw {yaw:.3f} rad after the reset, expected pi +- {START_YAW_TOLERANCE_RAD}: the start "
                f"orientation is {START_ORIENTATION} (pi about y); pi about x would give yaw 0")
    return None


def check_start_position(position: Sequence[float]) -> str | None:
    """R9."""
    distance = math.dist(position, START_POSITION)
    if distance > START_POSITION_TOLERANCE_M:
        return (f"flange at ({', '.join(f'{v:.3f}' for v in position)}) m after the reset, {distance:.3f} m from "
                f"the simulated start {START_POSITION}")
    return None


def check_pointing_down(orientation: Sequence[float]) -> str | None:
    """R10."""
    tilt = tilt_deg(orientation)
    if tilt > POINTING_DOWN_TOLERANCE_DEG:
        return (f"gripper z axis {tilt:.1f} deg from world -z (orientation {_quat_text(orientation)}), "
                f"at most {POINTING_DOWN_TOLERANCE_DEG:g}")
    return None


def check_step(previous_step: int, status: Any) -> str | None:
    """R14: the answer to one more command."""
    if status.step != previous_step + 1:
        return f"step {status.step} in the answer to the command after step {previous_step}"
    if status.step >= MAX_STEPS and not status.done:
        return f"step {status.step} is not done (episodes end at step {MAX_STEPS})"
    return None


def check_reward(status: Any) -> str | None:
    """R15."""
    if status.reward not in (0.0, 1.0):
        return f"reward {status.reward}, expected 0.0 or 1.0"
    if (status.reward == 1.0) != status.grasp_success or (status.reward == 1.0 and not status.done):
        return (f"reward {status.reward} with grasp_success {status.grasp_success} and done {status.done}: "
                f"1.0 goes with a successful grasp, in the final answer only")
    return None


def check_yaw_sign(yaw_before: float, yaw_after: float, yaw_action: float) -> str | None:
    """R17; ``yaw_action`` is the command's yaw in action units (angular.z / 0.75 rad/s)."""
    commanded = max(-1.0, min(1.0, float(yaw_action))) * DA
    turned = wrap_angle(yaw_after - yaw_before)
    expected = -commanded
    if abs(commanded) >= YAW_SIGN_MIN_TURN_RAD and turned * expected < 0 \
            and abs(turned) > YAW_SIGN_WRONG_FRACTION * abs(commanded):
        return (f"angular.z of {commanded / contract.ACTION_PERIOD_S:+.3f} rad/s turned the gripper yaw by "
                f"{turned:+.3f} rad; expected {expected:+.3f} (a positive angular.z lowers the yaw)")
    return None


def check_status_counters(values: Mapping[str, str]) -> str | None:
    """R22."""
    missing = [k for k in STATUS_COUNTER_KEYS if k not in values]
    return f"episode_status lacks {', '.join(missing)}" if missing else None


def check_status_text(values: Mapping[str, str]) -> str | None:
    """R23."""
    odd = {k: values[k] for k in ("done", "grasp_success") if k in values and values[k] not in CANONICAL_BOOLEANS}
    return f"booleans written {odd}, expected 'true'/'false'" if odd else None


def check_status_level(level: int, message: str) -> str | None:
    """R24."""
    if level != 0:
        return f"level {DIAGNOSTIC_LEVELS.get(level, level)} with message {message[:120]!r}"
    return None


def check_hardware_id(hardware_id: str, namespace: str) -> str | None:
    """R25."""
    if hardware_id != namespace:
        return f"hardware_id {hardware_id[:64]!r}, expected the namespace {namespace!r}"
    return None


def check_episode_number(status_episode: int, response_episode: int, previous_episode: int | None = None) -> str | None:
    """R26."""
    if status_episode != response_episode:
        return f"episode {status_episode} in episode_status, {response_episode} in the reset response"
    if response_episode < 1:
        return f"episode {response_episode}: episodes count from 1"
    if previous_episode is not None and response_episode != previous_episode + 1:
        return f"episode {response_episode} after episode {previous_episode}"
    return None


def check_joint_names(names: Sequence[str]) -> str | None:
    """R27."""
    if len(names) < MIN_ARM_JOINTS:
        return f"joint_states names {len(names)} joints {list(names)[:4]}, expected all the arm's (>= {MIN_ARM_JOINTS})"
    return None


def status_fields(msg: Any) -> tuple[dict[str, str], int, str, str] | None:
    """(values, level, message, hardware_id) of the 'episode' DiagnosticStatus of a DiagnosticArray."""
    for status in msg.status:
        if status.name == contract.EPISODE_STATUS_NAME:
            level = status.level if isinstance(status.level, int) else int.from_bytes(status.level, "little")
            return {kv.key: kv.value for kv in status.values}, level, status.message, status.hardware_id
    return None


def _ids_text(ids: Collection[int]) -> str:
    ordered = sorted(ids)
    return ", ".join(map(str, ordered)) if len(ordered) <= 12 else f"{len(ordered)} ids, {ordered[0]}..{ordered[-1]}"


def _stamp_text(ns: int) -> str:
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d} s"


def _quat_text(q: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in q) + ")"


# ---------------------------------------------------------------------------------- the actor's side


class DriverRuleViolation(RuntimeError):
    """An answer or reset broke a MUST of the driver contract; the message names the rule."""

    def __init__(self, rule_id: str, topic: str, detail: str) -> None:
        super().__init__(f"driver rule {describe(rule_id)} broken on {topic}: {detail}")
        self.rule_id, self.topic, self.detail = rule_id, topic, detail


class DriverMonitor:
    """The checks an actor can make on the answers it matches (RemoteArm calls it).

    ``on_reject(topic, rule_id, detail)`` counts a broken MUST before ``DriverRuleViolation`` is raised;
    a broken SHOULD is logged once per rule (``warn(text)``) and counted in ``warnings``.
    """

    def __init__(self, namespace: str, on_reject: Callable[[str, str, str], None], warn: Callable[[str], None],
                 object_ids: Collection[int] | None = None) -> None:
        from kuka_rl.envs.objects import NUM_RANDOM_URDFS  # no pybullet: the catalogue's numbers only

        self.namespace = namespace or "/"
        self.on_reject, self.warn = on_reject, warn
        self.object_ids = frozenset(range(NUM_RANDOM_URDFS) if object_ids is None else object_ids)
        self.warnings: dict[str, int] = {}
        self.response: dict[str, Any] = {}
        self.step = 0
        self.yaw = 0.0

    # ---- call sites in RemoteArm ----

    def check_reset_response(self, info: Mapping[str, Any], stamp_ns: int, last_used_ns: int) -> None:
        """The parsed ``reset_episode`` response (R3, R5); ``last_used_ns``: the stamp of the last answer used
        (RemoteArm drops answers not later than it). Not R7: a slow response looks like a late clock."""
        self.response = dict(info)
        self._must("R3", contract.RESET_EPISODE, check_object_id(int(info["object_id"]), self.object_ids))
        self._must("R5", contract.RESET_EPISODE, check_reset_stamp_later(stamp_ns, last_used_ns))

    def check_answer(self, answer: Mapping[str, Any]) -> None:
        """The three matched answers of a reset or a command (R3, R10, R15, R26)."""
        from kuka_rl.ros.messages import pose_from_msg

        status = answer["status"]
        _, orientation = pose_from_msg(answer["gripper"])
        self._must("R10", contract.GRIPPER_POSE, check_pointing_down(orientation))
        self._must("R15", contract.EPISODE_STATUS, check_reward(status))
        self._must("R3", contract.EPISODE_STATUS, check_object_id(status.object_id, self.object_ids,
                                                                   int(self.response.get("object_id", -1))))
        self._should("R26", contract.EPISODE_STATUS,
                     check_episode_number(status.episode, int(self.response.get("episode", status.episode))))

    def check_reset(self, status: Any, features: Sequence[float]) -> None:
        """The first answer of an episode (R4, R8, R9); ``features``: its observation."""
        self._must("R4", contract.EPISODE_STATUS, check_reset_status(status))
        self._must("R8", contract.GRIPPER_POSE, check_start_yaw(float(features[GRIPPER_YAW])))
        self._should("R9", contract.GRIPPER_POSE, check_start_position([float(features[i]) for i in GRIPPER_XYZ]))
        self.step, self.yaw = status.step, float(features[GRIPPER_YAW])

    def check_step(self, action: Sequence[float], status: Any, features: Sequence[float]) -> None:
        """The answer to one command (R14, R17); ``action`` is the continuous action sent."""
        self._must("R14", contract.EPISODE_STATUS, check_step(self.step, status))
        yaw = float(features[GRIPPER_YAW])
        self._must("R17", contract.GRIPPER_POSE, check_yaw_sign(self.yaw, yaw, float(action[-1])))
        self.step, self.yaw = status.step, yaw

    def check_message(self, kind: str, msg: Any) -> None:
        """Every well-formed answer message as it arrives: the SHOULDs of the status text (R22-R25)."""
        if kind != "status":
            return
        fields = status_fields(msg)
        if fields is None:
            return
        values, level, message, hardware_id = fields
        self._should("R22", contract.EPISODE_STATUS, check_status_counters(values))
        self._should("R23", contract.EPISODE_STATUS, check_status_text(values))
        self._should("R24", contract.EPISODE_STATUS, check_status_level(level, message))
        self._should("R25", contract.EPISODE_STATUS, check_hardware_id(hardware_id, self.namespace))

    def check_joints(self, names: Sequence[str]) -> None:
        """A well-formed ``joint_states`` (R27)."""
        self._should("R27", contract.JOINT_STATES, check_joint_names(names))

    # ---- outcomes ----

    def _must(self, rule_id: str, topic: str, detail: str | None) -> None:
        if detail is not None:
            self.on_reject(topic, rule_id, detail)
            raise DriverRuleViolation(rule_id, topic, detail)

    def _should(self, rule_id: str, topic: str, detail: str | None) -> None:
        if detail is None:
            return
        self.warnings[rule_id] = self.warnings.get(rule_id, 0) + 1
        if self.warnings[rule_id] == 1:
            self.warn(f"driver rule {describe(rule_id)} not kept on {topic}: {detail} (docs/real-robot.md; "
                      f"warned once, accepted)")
