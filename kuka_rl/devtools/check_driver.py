"""`kuka_rl check-driver --ns /arm0`: the driver contract's conformance probe, run against a live driver.

It plays the actor's part with a hidden node of its own, then some parts no actor plays: two episodes
(reset, a +x command, a yaw command, commands until done), and in between a duplicate, a stale, a NaN,
a wrongly framed, a post-episode, a pre-reset and a future-stamped command, each followed by an honest
one (its answers arriving prove the bad one was refused: a driver answers in order). Every rule of
``kuka_rl.ros.driver_rules.RULES`` is printed as PASS, FAIL (a MUST), WARN (a SHOULD) or SKIP (not
exercised), with how it was broken. Exit code 0 when every MUST passed, 1 otherwise.

Run it with no actor_node on the namespace (it refuses to start beside another ``ee_cmd`` publisher).
The future-stamped command comes last: a driver that accepts it refuses honest commands for
``FUTURE_OFFSET_S`` afterwards (restart it). rclpy is imported only when the probe runs.
"""

from __future__ import annotations

import json
import math
import re
import time
from collections.abc import Collection
from dataclasses import dataclass, field
from typing import Any, TextIO

from kuka_rl.devtools.topic_tools import GraphClient, ToolError
from kuka_rl.ros import contract
from kuka_rl.ros import driver_rules as rules
from kuka_rl.task import DV, MAX_STEPS, yaw_from_quaternion

_NAMESPACE_RE = re.compile(r"^/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*/?$")
FUTURE_OFFSET_S = 60.0  # the future-stamped command's lead over this probe's clock
JOINT_STATES_GRACE_S = 1.0  # after the other answers, how long an answer's joint_states may lag
#: R16: an accepted command's displacement, as a fraction of the commanded one.
MOTION_RANGE = (0.5, 1.5)
ANSWER_TOPICS = {"gripper": contract.GRIPPER_POSE, "object": contract.OBJECT_POSE, "status": contract.EPISODE_STATUS}
TYPES = {contract.GRIPPER_POSE: "geometry_msgs/msg/PoseStamped", contract.OBJECT_POSE: "geometry_msgs/msg/PoseStamped",
         contract.EPISODE_STATUS: "diagnostic_msgs/msg/DiagnosticArray",
         contract.JOINT_STATES: "sensor_msgs/msg/JointState", contract.EE_CMD: "geometry_msgs/msg/TwistStamped",
         contract.RESET_EPISODE: "std_srvs/srv/Trigger"}


class ProbeAborted(Exception):
    """The driver stopped answering: the rules not reached yet stay unchecked."""


@dataclass
class Report:
    """What each rule came to: PASS once checked and never broken, else the first way it was broken."""

    passed: set[str] = field(default_factory=set)
    broken: dict[str, str] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    stopped: str = ""  # why the probe stopped early

    def check(self, rule_id: str, detail: str | None) -> bool:
        if detail is None:
            self.passed.add(rule_id)
            return True
        self.broken.setdefault(rule_id, detail)
        return False

    def skip(self, rule_id: str, why: str) -> None:
        self.skipped.setdefault(rule_id, why)

    def outcome(self, rule: rules.Rule) -> tuple[str, str]:
        if rule.id in self.broken:
            return ("FAIL" if rule.level == rules.MUST else "WARN"), self.broken[rule.id]
        if rule.id in self.passed:
            return "PASS", ""
        return "SKIP", self.skipped.get(rule.id, f"not reached ({self.stopped or 'not exercised'})")

    def musts_pass(self) -> bool:
        return all(self.outcome(r)[0] == "PASS" for r in rules.RULES if r.level == rules.MUST)

    def lines(self) -> list[str]:
        out = []
        for rule in rules.RULES:
            label, detail = self.outcome(rule)
            out.append(f"{label:<5} {rule.id:<4} {rule.level:<6} {rule.title}" + (f": {detail}" if detail else ""))
        return out


@dataclass
class Answer:
    stamp: int
    arrival: int  # of its episode_status, in the order this probe received messages
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    status: Any  # kuka_rl.ros.messages.EpisodeStatus
    values: dict[str, str]

    @property
    def yaw(self) -> float:
        return yaw_from_quaternion(self.orientation)


class DriverProbe:
    """The probe's node, its records of everything the driver published, and the test sequence."""

    def __init__(self, client: GraphClient, namespace: str, timeout_s: float, object_ids: Collection[int]) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger

        from kuka_rl.ros import qos

        self.client, self.node = client, client.node
        self.ns = "/" + namespace.strip("/")
        self.timeout_s = timeout_s
        self.object_ids = frozenset(object_ids)
        self.report = Report()
        self.arrivals = 0
        self.received: dict[str, list[tuple[int, int, Any]]] = {}  # topic -> (arrival, stamp ns, message)
        for topic, msg_type in ((contract.GRIPPER_POSE, PoseStamped), (contract.OBJECT_POSE, PoseStamped),
                                (contract.EPISODE_STATUS, DiagnosticArray), (contract.JOINT_STATES, JointState)):
            self.received[topic] = []
            self.node.create_subscription(msg_type, self.name(topic), lambda m, t=topic: self._record(t, m),
                                          qos.STATE)
        self.pub = self.node.create_publisher(TwistStamped, self.name(contract.EE_CMD), qos.COMMAND)
        self.reset_client = self.node.create_client(Trigger, self.name(contract.RESET_EPISODE))
        self.trigger = Trigger
        self.last_stamp = 0  # every stamp this probe sends is later than every stamp seen so far
        self.asked: set[int] = set()  # the reset and command stamps answers may carry
        self.answered: list[int] = []
        self.responses: list[dict[str, Any]] = []

    def name(self, relative: str) -> str:
        return f"{self.ns.rstrip('/')}/{relative}"

    # ------------------------------------------------------------------------------------ the sequence

    def run(self) -> Report:
        try:
            self.check_graph()
            first = self.reset()
            self.check_commands(first)
            after_episode = self.command((0.0, 0.0, 0.0, 0.0))
            second = self.reset(previous_episode=int(self.responses[-1]["episode"]))
            self.check_post_episode(after_episode, second)
            self.check_before_reset(second)
            self.check_future()
        except ProbeAborted as error:
            self.report.stopped = f"the probe stopped: {error}"
        finally:
            self.check_answers_only()
            self.check_joint_states()
        return self.report

    def check_graph(self) -> None:
        """R1: the endpoints, their types and QoS, and no other ee_cmd publisher (an actor would interfere)."""
        def ready() -> bool:
            return (self.reset_client.service_is_ready() and self.pub.get_subscription_count() > 0
                    and all(self.node.count_publishers(self.name(t)) > 0 for t in ANSWER_TOPICS.values()))

        self.client.wait_until(ready, self.timeout_s)
        topics = dict(self.node.get_topic_names_and_types())
        services = dict(self.node.get_service_names_and_types())
        problems = []
        for relative, want in TYPES.items():
            found = (services if relative == contract.RESET_EPISODE else topics).get(self.name(relative))
            if found is None:
                if relative != contract.JOINT_STATES:
                    problems.append(f"{self.name(relative)} missing")
            elif want not in found:
                problems.append(f"{self.name(relative)} has type {found}, expected {want}")
        problems += self._qos_problems()
        others = self.node.count_publishers(self.name(contract.EE_CMD)) - 1
        if others > 0:
            raise ToolError(f"{others} other node(s) publish {self.name(contract.EE_CMD)} (an actor_node?): "
                            "stop them before probing the driver")
        self.report.check("R1", "; ".join(problems) or None)
        if not ready():
            raise ProbeAborted(f"the driver is not on the graph in {self.ns} after {self.timeout_s:g} s")

    def _qos_problems(self) -> list[str]:
        from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

        problems = []
        for relative in ANSWER_TOPICS.values():
            for info in self.node.get_publishers_info_by_topic(self.name(relative)):
                if info.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                    problems.append(f"{self.name(relative)} published best effort (reliable required)")
        for info in self.node.get_subscriptions_info_by_topic(self.name(contract.EE_CMD)):
            if info.node_name != self.node.get_name():
                if info.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                    problems.append(f"{self.name(contract.EE_CMD)} subscribed best effort (reliable required)")
                if info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL:
                    problems.append(f"{self.name(contract.EE_CMD)} subscribed transient_local (volatile required)")
        return problems

    def reset(self, previous_episode: int | None = None) -> Answer:
        """R2-R9 (+ the per-answer rules) on one reset."""
        mark = self.arrivals
        last_answered = max(self.answered, default=None)
        requested = self._now()
        future = self.reset_client.call_async(self.trigger.Request())
        if not self.client.wait_until(future.done, self.timeout_s):
            self.reset_client.remove_pending_request(future)
            self.report.check("R2", f"reset_episode did not answer within {self.timeout_s:g} s")
            raise ProbeAborted("reset_episode did not answer")
        now = self._now()
        info = self._parse_response(future.result())
        stamp = info["stamp_ns"]
        self.responses.append(info)
        self.asked.add(stamp)
        self.report.check("R3", rules.check_object_id(info["object_id"], self.object_ids))
        self.report.check("R5", rules.check_reset_stamp_later(stamp, last_answered))
        self.report.check("R6", rules.check_reset_stamp_ahead(stamp, now))
        self.report.check("R7", rules.check_reset_stamp_clock(stamp, requested))  # a late response is no fault
        answer = self.wait_answer(stamp, mark, "R4", "the reset")
        self.report.check("R4", rules.check_reset_status(answer.status))
        self.report.check("R8", rules.check_start_yaw(answer.yaw))
        self.report.check("R9", rules.check_start_position(answer.position))
        self.report.check("R26", rules.check_episode_number(answer.status.episode, info["episode"], previous_episode))
        return answer

    def _parse_response(self, response: Any) -> dict[str, Any]:
        """R2: the response's JSON, with ``stamp_ns``."""
        try:
            info = json.loads(response.message)
            if not response.success:
                raise ValueError(f"success false: {str(info.get('error', info))[:120]}")
            stamp = info["stamp"]
            if not all(isinstance(v, int) and not isinstance(v, bool) for v in (
                    info["object_id"], info["episode"], stamp["sec"], stamp["nanosec"])):
                raise ValueError("object_id, episode, stamp.sec and stamp.nanosec must be integers")
            if not 0 <= stamp["nanosec"] < 1_000_000_000:
                raise ValueError(f"stamp.nanosec {stamp['nanosec']} outside 0..999999999")
        except (ValueError, KeyError, TypeError, AttributeError) as error:
            self.report.check("R2", f"{error} (message {response.message[:160]!r})")
            raise ProbeAborted("the reset failed") from None
        self.report.check("R2", None)
        info["stamp_ns"] = stamp["sec"] * 1_000_000_000 + stamp["nanosec"]
        self.last_stamp = max(self.last_stamp, info["stamp_ns"])
        return info

    def check_commands(self, start: Answer) -> None:
        """The first episode: R16/R17 on two commands, R18/R20 on bad ones, R14/R15 to the end."""
        moved = self.step(start, (0.5, 0.0, 0.0, 0.0), more=3)
        self.report.check("R16", _motion("x", moved.position[0] - start.position[0], 0.5 * DV))
        turned = self.step(moved, (0.0, 0.0, -1.0, 1.0), more=2)  # down (as the height hack goes) and turn
        self.report.check("R16", _motion("z", moved.position[2] - turned.position[2], DV))

        before = self._counters(turned)
        duplicate, stale = turned.stamp, turned.stamp - 1
        self.command((0.0, 0.0, 0.0, 0.0), stamp=duplicate)
        self.command((0.0, 0.0, 0.0, 0.0), stamp=stale)
        self.step(None, (0.0, 0.0, 0.0, 0.0), more=1)
        answers_to_duplicate = sum(s == duplicate for _, s, _ in self.received[contract.EPISODE_STATUS])
        self.report.check("R18", f"the duplicate of a command was answered ({answers_to_duplicate} answers)"
                          if answers_to_duplicate > 1 else None)
        self.report.check("R18", "a stale command (1 ns older than the last accepted one) was answered"
                          if self._answered(stale) else None)

        nan = self.command((math.nan, 0.0, 0.0, 0.0))
        framed = self.command((0.0, 0.0, 0.0, 0.0), frame="tool0")
        last = self.step(None, (0.0, 0.0, 0.0, 0.0))
        self.report.check("R20", "a command with linear.x = NaN was answered" if self._answered(nan) else None)
        self.report.check("R20", "a command in frame 'tool0' was answered" if self._answered(framed) else None)
        after = self._counters(last)
        if before is not None and after is not None:
            refused = after["commands_refused"] - before["commands_refused"]
            malformed = after["commands_malformed"] - before["commands_malformed"]
            self.report.check("R22", None if refused >= 2 and malformed >= 2 else
                              f"after 2 refused and 2 malformed commands the counters rose by {refused} and "
                              f"{malformed}")
        while not last.status.done and last.status.step < MAX_STEPS:
            last = self.step(last, (0.0, 0.0, -1.0, 0.0))

    def check_post_episode(self, command_stamp: int, second: Answer) -> None:
        """R18: a command sent after ``done`` is refused (answered only if the driver took it after the reset)."""
        reset_arrival = max(a for a, s, _ in self.received[contract.EPISODE_STATUS] if s == second.stamp)
        early = [a for a, s, _ in self.received[contract.EPISODE_STATUS] if s == command_stamp and a < reset_arrival]
        self.report.check("R18", "a command sent after the episode ended was answered before the next reset"
                          if early else None)

    def check_before_reset(self, start: Answer) -> None:
        """R19: a command stamped after the last accepted one but before the episode's reset stamp is refused."""
        reset_stamps = {r["stamp_ns"] for r in self.responses}
        last_command = max((s for s in self.answered if s not in reset_stamps), default=-1)
        early = start.stamp - 1
        if early <= last_command:
            self.report.skip("R19", "no stamp lies between the last accepted command and the reset stamp")
            return
        self.command((0.0, 0.0, 0.0, 0.0), stamp=early)
        self.step(None, (0.0, 0.0, 0.0, 0.0))
        self.report.check("R19", "a command stamped 1 ns before the reset stamp was answered"
                          if self._answered(early) else None)

    def check_future(self) -> None:
        """R21 (last: a driver that accepts the future command refuses honest ones for a while)."""
        future = self.command((0.0, 0.0, 0.0, 0.0), stamp=self._now() + int(FUTURE_OFFSET_S * 1e9),
                              keep_order=False)
        honest = self.command((0.0, 0.0, 0.0, 0.0))
        self.client.wait_until(lambda: self._answered(future) or self._answered(honest), self.timeout_s)
        if self._answered(future):
            detail = (f"a command stamped {FUTURE_OFFSET_S:g} s ahead was answered: the driver now refuses honest "
                      f"commands until its clock passes that stamp (restart it)")
        elif not self._answered(honest):
            detail = f"neither it nor the honest command after it was answered within {self.timeout_s:g} s"
        else:
            detail = None
        self.report.check("R21", detail)

    # ------------------------------------------------------------------------------------- messaging

    def command(self, action: tuple[float, float, float, float], *, stamp: int | None = None, frame: str = "world",
                keep_order: bool = True) -> int:
        """Publishes one ee_cmd (dx, dy, dz, da in action units); returns its stamp. ``keep_order``: later
        honest commands are stamped after it (not after the future-stamped one)."""
        from kuka_rl.ros.messages import action_to_twist, ns_to_stamp

        if stamp is None:
            stamp = max(self._now(), self.last_stamp + 1)
        msg = action_to_twist([0.0 if math.isnan(a) else a for a in action], False, ns_to_stamp(stamp))
        if math.isnan(action[0]):
            msg.twist.linear.x = math.nan
        msg.header.frame_id = frame
        if keep_order:
            self.last_stamp = max(self.last_stamp, stamp)
        self.asked.add(stamp)
        self.pub.publish(msg)
        return stamp

    def step(self, previous: Answer | None, action: tuple[float, float, float, float], more: int = 0) -> Answer:
        """One honest command and its answers, with the per-answer and per-step rules (R12, R14, R17 ...);
        ``more``: honest commands the probe still needs in this episode."""
        mark = self.arrivals
        stamp = self.command(action)
        answer = self.wait_answer(stamp, mark, "R12", "a command")
        self.report.check("R12", None)
        self.report.check("R14", rules.check_step(self._step_before(answer.arrival), answer.status))
        if previous is not None and action[3] != 0.0:
            self.report.check("R17", rules.check_yaw_sign(previous.yaw, answer.yaw, action[3]))
        if more and answer.status.done:
            raise ProbeAborted(f"the episode ended at step {answer.status.step}, {more} command(s) before the probe "
                               "was done with it")
        return answer

    def wait_answer(self, stamp: int, mark: int, rule_id: str, what: str) -> Answer:
        """The three answers stamped ``stamp`` that arrived after ``mark``, decoded and checked."""
        from kuka_rl.ros.messages import MessageRejected, episode_status_from_msg, pose_from_msg

        def found() -> dict[str, tuple[int, Any]]:
            return {kind: (a, m) for kind, topic in ANSWER_TOPICS.items() for a, s, m in self.received[topic]
                    if s == stamp and a > mark}

        if not self.client.wait_until(lambda: len(found()) == len(ANSWER_TOPICS), self.timeout_s):
            missing = sorted(set(ANSWER_TOPICS.values()) - {ANSWER_TOPICS[k] for k in found()})
            self.report.check(rule_id, f"no {', '.join(missing)} stamped with {what}'s stamp within "
                              f"{self.timeout_s:g} s")
            raise ProbeAborted(f"the driver did not answer {what}")
        self.answered.append(stamp)
        arrival = found()["status"][0]
        msgs = {kind: m for kind, (_, m) in found().items()}
        try:
            position, orientation = pose_from_msg(msgs["gripper"])
            pose_from_msg(msgs["object"])
            status = episode_status_from_msg(msgs["status"])
        except MessageRejected as error:
            self.report.check("R11", str(error))
            raise ProbeAborted(f"the answer to {what} is malformed") from None
        self.report.check("R11", None)
        values, level, message, hardware_id = rules.status_fields(msgs["status"])
        self.report.check("R10", rules.check_pointing_down(orientation))
        self.report.check("R15", rules.check_reward(status))
        response = self.responses[-1]
        self.report.check("R3", rules.check_object_id(status.object_id, self.object_ids, response["object_id"]))
        self.report.check("R26", rules.check_episode_number(status.episode, response["episode"]))
        self.report.check("R22", rules.check_status_counters(values))
        self.report.check("R23", rules.check_status_text(values))
        self.report.check("R24", rules.check_status_level(level, message))
        self.report.check("R25", rules.check_hardware_id(hardware_id, self.ns))
        return Answer(stamp, arrival, tuple(position), tuple(orientation), status, values)

    def check_answers_only(self) -> None:
        """R13: every answer message carries a stamp this probe asked for."""
        if not self.answered:
            return
        unasked = sum(s not in self.asked for topic in ANSWER_TOPICS.values() for _, s, _ in self.received[topic])
        self.report.check("R13", f"{unasked} answer messages carry stamps of no reset or command" if unasked else None)

    def check_joint_states(self) -> None:
        """R27: optional; if published, one per answer with its stamp, well formed, all the arm's joints."""
        from kuka_rl.ros.messages import MessageRejected, joint_state_from_msg

        published = self.node.count_publishers(self.name(contract.JOINT_STATES)) > 0
        if not (self.received[contract.JOINT_STATES] or published):
            self.report.skip("R27", "joint_states is not published (optional)")
            return
        if not self.answered:
            return
        self.client.wait_until(lambda: self.answered[-1] in self._stamps(contract.JOINT_STATES),
                               JOINT_STATES_GRACE_S)
        missing = [s for s in self.answered if s not in self._stamps(contract.JOINT_STATES)]
        self.report.check("R27", f"{len(missing)} of {len(self.answered)} answers came without a joint_states "
                          "stamped alike" if missing else None)
        for _, _, msg in self.received[contract.JOINT_STATES]:
            try:
                joint_state_from_msg(msg)
            except MessageRejected as error:
                self.report.check("R27", str(error))
            self.report.check("R27", rules.check_joint_names(list(msg.name)))

    # ------------------------------------------------------------------------------------- records

    def _record(self, topic: str, msg: Any) -> None:
        from kuka_rl.ros.messages import stamp_to_ns

        self.arrivals += 1
        self.received[topic].append((self.arrivals, stamp_to_ns(msg.header.stamp), msg))

    def _now(self) -> int:
        """The stamp clock: this node's ROS clock, as the actor stamps its commands."""
        return self.node.get_clock().now().nanoseconds

    def _stamps(self, topic: str) -> set[int]:
        return {s for _, s, _ in self.received[topic]}

    def _answered(self, stamp: int) -> bool:
        return any(stamp in self._stamps(t) for t in ANSWER_TOPICS.values())

    def _step_before(self, arrival: int) -> int:
        """The step of the last status before ``arrival``: with the answers to any bad command the driver took
        (they come first, a driver answers in order), so a broken R18 does not break R14 too."""
        from kuka_rl.ros.messages import MessageRejected, episode_status_from_msg

        for a, _, msg in reversed(self.received[contract.EPISODE_STATUS]):
            if a < arrival:
                try:
                    return episode_status_from_msg(msg).step
                except MessageRejected:
                    continue
        return 0

    @staticmethod
    def _counters(answer: Answer) -> dict[str, int] | None:
        try:
            return {k: int(answer.values[k]) for k in ("commands_refused", "commands_malformed")}
        except (KeyError, ValueError):
            return None


def _motion(axis: str, moved: float, commanded: float) -> str | None:
    low, high = (f * commanded for f in MOTION_RANGE)
    if not low <= moved <= high:
        return (f"a command of {commanded:.3f} m along {'+x' if axis == 'x' else '-z'} moved the flange {moved:+.4f} m "
                f"(expected {low:.3f} to {high:.3f})")
    return None


def check_driver(namespace: str, timeout_s: float = 10.0, objects: str = "default", out: TextIO | None = None) -> int:
    """Probes the driver in ``namespace``; prints one line per rule; 0 when every MUST passed, else 1.
    ``objects``: the run's object set (``sim_node.objects``)."""
    from kuka_rl.envs.objects import resolve_object_ids

    if not _NAMESPACE_RE.match(namespace):
        raise ValueError(f"--ns {namespace!r} is not a ROS namespace (e.g. /arm0)")
    object_ids = resolve_object_ids(objects)
    start = time.monotonic()
    with GraphClient() as client:
        report = DriverProbe(client, namespace, timeout_s, object_ids).run()
    musts_failed = sum(report.outcome(r)[0] != "PASS" for r in rules.RULES if r.level == rules.MUST)
    shoulds_failed = sum(report.outcome(r)[0] == "WARN" for r in rules.RULES)
    print(f"check-driver {'/' + namespace.strip('/')}: {len(rules.RULES)} rules (docs/real-robot.md), "
          f"{musts_failed} MUST not passed, {shoulds_failed} SHOULD warned, {time.monotonic() - start:.1f} s", file=out)
    for line in report.lines():
        print(line, file=out)
    return 0 if report.musts_pass() else 1
