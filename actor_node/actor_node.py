"""actor_node: runs a policy with exploration noise against one sim (or real) arm; sends whole episodes.

Per episode (lock-step, all names relative to the node's namespace unless global):

1. call ``reset_episode``; wait for ``gripper_pose``, ``object_pose`` and ``episode_status`` stamped
   with the stamp the response names;
2. compose the feature vector with ``kuka_rl.envs.features.compose_features`` (the function the
   in-process env uses: both see identical observations), act, publish ``ee_cmd`` with a new stamp,
   wait for the three answers carrying that stamp; repeat until ``episode_status`` says done;
3. publish the episode on ``/episodes`` (std_msgs/Float32MultiArray, kuka_rl.ros.messages), numbered
   ``seq`` = 0, 1, 2, ... per actor, once the learner's subscription is matched (queued until then).

Acting: uniform random actions until the first policy weights arrive (the learner's warm-up), then
``Agent.act(obs, explore=actor_node.explore)``: the agent's own exploration (Gaussian/OU noise,
epsilon-greedy, SAC sampling). A discrete agent's index is sent as its exact continuous equivalent.
Weights (``/policy_weights``, latched) are validated on arrival and loaded between episodes.

It never hangs: an unanswered reset or command times out after ``sim_timeout_s``; the actor logs a
warning, counts it (``sim_timeouts`` in ``actor_status``), drops the unfinished episode and retries the
reset until the sim answers again. Malformed messages are rejected and counted, never fatal.

Parameters: ``config`` (the run's params YAML: the agent comes from its learner_node section, the
observation layout from its sim_node section), the actor_node section (``explore``, ``sim_timeout_s``),
``actor_id`` (default: the namespace), ``seed`` (-1: derived from the run seed and actor_id),
``episodes`` (stop after this many, 0 = no limit), ``status_period_s``.
"""

from __future__ import annotations

import json
import re
import secrets
import time
import zlib
from collections import deque
from typing import Any

import numpy as np
import torch
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray, UInt8MultiArray
from std_srvs.srv import Trigger

from kuka_rl.agents import make_agent
from kuka_rl.config import agent_kwargs
from kuka_rl.envs.features import compose_features
from kuka_rl.ros import contract, qos
from kuka_rl.ros.messages import (
    Episode,
    MessageRejected,
    action_to_twist,
    decode_policy,
    episode_msg,
    episode_status_from_msg,
    joint_state_from_msg,
    ns_to_stamp,
    pose_from_msg,
    stamp_to_ns,
    status_msg,
    weights_from_msg,
)
from kuka_rl.ros.node_main import run_node
from kuka_rl.ros.params import ParameterError, declare, declare_config
from kuka_rl.training.common import agent_obs
from kuka_rl.training.learning import layout_from_config

INBOX_SIZE = 16  # answers kept while waiting for the one that matches
OUTBOX_SIZE = 1000  # finished episodes kept while no learner listens
TICK_S = 0.02
_ID_RE = re.compile(r"^[A-Za-z0-9_./-]{1,64}$")


def features_from_messages(gripper: PoseStamped, obj: PoseStamped, step: int, include_object_yaw: bool) -> np.ndarray:
    """The observation of the in-process env, composed from sim_node's messages (same function)."""
    gp, go = pose_from_msg(gripper)
    op, oo = pose_from_msg(obj)
    return compose_features(gp, go, op, oo, step, contract.MAX_EPISODE_STEPS, include_object_yaw)


class ActorNode(Node):
    def __init__(self) -> None:
        super().__init__("actor_node")
        self.config = config = declare_config(self, "actor_node", require_file=True)
        lc = config.learner
        default_id = self.get_namespace().strip("/").replace("/", ".") or "actor"
        self.actor_id = declare(self, "actor_id", default_id, "id in episode messages (default: the namespace)")
        if not isinstance(self.actor_id, str) or not _ID_RE.match(self.actor_id):
            raise ParameterError(f"parameter 'actor_id' must match {_ID_RE.pattern}, got {self.actor_id!r}")
        seed = declare(self, "seed", -1, "exploration seed; -1 = derived from learner_node.seed and actor_id")
        self.max_episodes = declare(self, "episodes", 0, "stop acting after this many episodes (0 = no limit)")
        status_period = declare(self, "status_period_s", 1.0, "period of actor_status (s)")
        for name, value, ok in (("seed", seed, isinstance(seed, int) and seed >= -1),
                                ("episodes", self.max_episodes, isinstance(self.max_episodes, int)
                                 and self.max_episodes >= 0),
                                ("status_period_s", status_period, isinstance(status_period, int | float)
                                 and status_period > 0)):
            if isinstance(value, bool) or not ok:
                raise ParameterError(f"parameter {name!r} has an invalid value {value!r}")
        if seed == -1:
            seed = (lc.seed * 1_000_003 + zlib.crc32(self.actor_id.encode())) % 2**31
        torch.set_num_threads(1)
        self.layout = layout_from_config(config)
        self.agent = make_agent(lc.agent, self.layout.obs_dim, self.layout.action_dim, seed=seed,
                                **agent_kwargs(config))
        self.rng = np.random.default_rng(seed)
        self.session = secrets.token_hex(4)  # a respawned actor starts a new episode stream
        self.timeout_s = float(config.actor.sim_timeout_s)
        self.rel_cols = [self.layout.feature_names.index(n) for n in ("object_dx", "object_dy", "object_dz")]

        self.create_subscription(PoseStamped, contract.GRIPPER_POSE, lambda m: self._on_answer("gripper", m), qos.STATE)
        self.create_subscription(PoseStamped, contract.OBJECT_POSE, lambda m: self._on_answer("object", m), qos.STATE)
        self.create_subscription(DiagnosticArray, contract.EPISODE_STATUS, lambda m: self._on_answer("status", m),
                                 qos.STATE)
        self.create_subscription(JointState, contract.JOINT_STATES, self._on_joints, qos.STATE)
        self.create_subscription(UInt8MultiArray, contract.POLICY_WEIGHTS, self._on_weights, qos.LATCHED)
        self.pub_cmd = self.create_publisher(TwistStamped, contract.EE_CMD, qos.COMMAND)
        self.pub_episodes = self.create_publisher(Float32MultiArray, contract.EPISODES, qos.EPISODES)
        self.pub_status = self.create_publisher(DiagnosticArray, contract.ACTOR_STATUS, qos.STATUS)
        self.reset_client = self.create_client(Trigger, contract.RESET_EPISODE)

        # lock-step state: idle -> resetting -> wait_obs -> wait_step ... -> idle; finished at the budget
        self.state = "idle"
        self.deadline = 0.0
        self.waiting_since = time.monotonic()
        self.reset_future: Any = None
        self.expected_ns = -1
        self.last_cmd_ns = -1
        self.inbox: dict[int, dict[str, Any]] = {}
        self.obs: np.ndarray | None = None
        self.action: np.ndarray | None = None
        self.transitions: list[tuple] = []
        self.object_id = -1
        # episodes and weights
        self.outbox: deque[Episode] = deque(maxlen=OUTBOX_SIZE)
        self.next_seq = 0
        self.episodes_done = 0
        self.episodes_sent = 0
        self.episodes_dropped = 0
        self.steps = 0
        self.recent: deque[float] = deque(maxlen=100)
        self.weights_version = 0
        self.pending_weights: tuple[int, dict] | None = None
        self.weights_rejected = 0
        self.sim_timeouts = 0
        self.rejected: dict[str, int] = {}
        self.probe = self.initial_probe = self._probe_action()

        self.create_timer(TICK_S, self._tick)
        self.create_timer(float(status_period), self._publish_status)
        self.get_logger().info(f"actor {self.actor_id!r} session {self.session}: agent {lc.agent}, "
                               f"obs_dim {self.layout.obs_dim}, seed {seed}, sim_timeout_s {self.timeout_s}")

    # ------------------------------------------------------------------------------ the step loop

    def _tick(self) -> None:
        now = time.monotonic()
        self._flush()
        if self.state == "idle":
            if self.max_episodes and self.episodes_done >= self.max_episodes:
                self.state = "finished"
                self.get_logger().info(f"episode budget reached: {self.episodes_done} episodes")
                self._publish_status()
                return
            self._load_pending_weights()
            if not self._sim_connected():
                if now - self.waiting_since > self.timeout_s:
                    self._timeout("sim not available (reset_episode service, ee_cmd, answer topics)")
                    self.waiting_since = now
                return
            self.reset_future = self.reset_client.call_async(Trigger.Request())
            self.reset_future.add_done_callback(self._on_reset_done)
            self.state, self.deadline = "resetting", now + self.timeout_s
        elif self.state in ("resetting", "wait_obs", "wait_step") and now > self.deadline:
            self._timeout(f"sim did not answer ({self.state}) within {self.timeout_s} s")
            if self.reset_future is not None and not self.reset_future.done():
                self.reset_client.remove_pending_request(self.reset_future)
            self.reset_future = None
            if self.transitions:
                self.episodes_dropped += 1
            self.transitions = []
            self.state, self.waiting_since = "idle", now

    def _sim_connected(self) -> bool:
        """Reset service ready, ee_cmd matched and the answer topics published: nothing will be lost."""
        return (self.reset_client.service_is_ready() and self.pub_cmd.get_subscription_count() > 0
                and all(self.count_publishers(t) > 0
                        for t in (contract.GRIPPER_POSE, contract.OBJECT_POSE, contract.EPISODE_STATUS)))

    def _timeout(self, what: str) -> None:
        self.sim_timeouts += 1
        self.get_logger().warning(f"{what}; retrying the reset ({self.sim_timeouts} timeouts so far)")

    def _on_reset_done(self, future: Any) -> None:
        if future is not self.reset_future or self.state != "resetting":
            return  # a late answer to a request that already timed out
        self.reset_future = None
        try:
            response = future.result()
            info = json.loads(response.message)
            if not response.success:
                raise ValueError(info.get("error", "reset failed"))
            self.expected_ns = int(info["stamp"]["sec"]) * 1_000_000_000 + int(info["stamp"]["nanosec"])
            self.object_id = int(info["object_id"])
        except Exception as error:  # malformed or failed reset: count it and retry
            self._reject("reset_episode", "response")
            self.get_logger().warning(f"reset_episode failed: {error}", throttle_duration_sec=2.0)
            self.state = "idle"
            return
        self.transitions = []
        self.state, self.deadline = "wait_obs", time.monotonic() + self.timeout_s
        self._try_complete()

    def _on_answer(self, kind: str, msg: Any) -> None:
        try:
            if kind == "status":
                value = episode_status_from_msg(msg)
            else:
                pose_from_msg(msg)
                value = msg
        except MessageRejected as error:
            self._reject({"gripper": contract.GRIPPER_POSE, "object": contract.OBJECT_POSE,
                          "status": contract.EPISODE_STATUS}[kind], error.reason, str(error))
            return
        stamp = stamp_to_ns(msg.header.stamp)
        self.inbox.setdefault(stamp, {})[kind] = value
        while len(self.inbox) > INBOX_SIZE:
            del self.inbox[min(self.inbox)]
        self._try_complete()

    def _on_joints(self, msg: JointState) -> None:
        try:
            joint_state_from_msg(msg)
        except MessageRejected as error:
            self._reject(contract.JOINT_STATES, error.reason, str(error))

    def _try_complete(self) -> None:
        if self.state not in ("wait_obs", "wait_step"):
            return
        answer = self.inbox.get(self.expected_ns)
        if answer is None or len(answer) < 3:
            return
        del self.inbox[self.expected_ns]
        status = answer["status"]
        obs = features_from_messages(answer["gripper"], answer["object"], status.step,
                                     self.config.sim.include_object_yaw)
        if self.state == "wait_obs":
            self.agent.reset()
            self.obs = obs
            self._act()
            return
        self.transitions.append((self.obs, self.action, status.reward, obs, float(status.done)))
        self.steps += 1
        if status.done:
            self._finish_episode(status.grasp_success)
        else:
            self.obs = obs
            self._act()

    def _act(self) -> None:
        obs = self.obs
        if self.weights_version == 0:  # no policy from the learner yet: its warm-up, random actions
            if self.config.discrete:
                action = np.int64(self.rng.integers(self.layout.action_dim))
            else:
                action = self.rng.uniform(-1.0, 1.0, self.layout.action_shape).astype(np.float32)
        else:
            action = self.agent.act(agent_obs(self.config, obs, self.layout.goal_dim),
                                    explore=self.config.actor.explore)
        if self.config.discrete:
            self.action = np.asarray([float(action)], dtype=np.float32)
            continuous = contract.discrete_to_continuous(int(action), self.config.sim.height_hack)
        else:
            self.action = np.asarray(action, dtype=np.float32).reshape(-1)
            continuous = self.action
        stamp = max(self.get_clock().now().nanoseconds, self.last_cmd_ns + 1)
        self.last_cmd_ns = self.expected_ns = stamp
        self.pub_cmd.publish(action_to_twist(continuous, self.config.sim.height_hack, ns_to_stamp(stamp)))
        self.state, self.deadline = "wait_step", time.monotonic() + self.timeout_s

    def _finish_episode(self, success: bool) -> None:
        obs, action, reward, next_obs, done = (np.asarray(x) for x in zip(*self.transitions, strict=True))
        episode = Episode(self.actor_id, self.next_seq, obs.astype(np.float32), action.astype(np.float32),
                          reward.astype(np.float32), next_obs.astype(np.float32), done.astype(np.float32),
                          self.object_id, next_obs[-1, self.rel_cols].astype(np.float64), self.session)
        self.next_seq += 1
        self.episodes_done += 1
        self.recent.append(float(success))
        self.transitions = []
        self.outbox.append(episode)
        self._flush()
        self.state, self.waiting_since = "idle", time.monotonic()

    def _flush(self) -> None:
        if not self.outbox or self.pub_episodes.get_subscription_count() == 0:
            return
        while self.outbox:
            episode = self.outbox.popleft()
            self.pub_episodes.publish(episode_msg(episode))
            self.episodes_sent += 1
            self.get_logger().info(f"episode sent: seq={episode.seq} steps={len(episode)} "
                                   f"success={int(episode.success)} sent={self.episodes_sent}")

    # ----------------------------------------------------------------------------------- weights

    def _on_weights(self, msg: UInt8MultiArray) -> None:
        try:
            version, payload = weights_from_msg(msg)
            newest = max(self.weights_version, self.pending_weights[0] if self.pending_weights else 0)
            if version <= newest:
                return  # already have it (latched re-delivery)
            state = decode_policy(payload)
            want = {k: tuple(v.shape) for k, v in self.agent.policy_state_dict().items()}
            got = {k: tuple(v.shape) for k, v in state.items()}
            if want != got:
                raise MessageRejected("mismatch", "weights do not fit this actor's agent (keys or shapes differ)")
        except MessageRejected as error:
            self.weights_rejected += 1
            self._reject(contract.POLICY_WEIGHTS, error.reason, str(error))
            return
        self.pending_weights = (version, state)
        self.get_logger().info(f"weights version {version} received ({len(payload)} bytes)",
                               throttle_duration_sec=5.0)
        if self.state in ("idle", "finished"):
            self._load_pending_weights()

    def _load_pending_weights(self) -> None:
        if self.pending_weights is None:
            return
        version, state = self.pending_weights
        self.pending_weights = None
        self.agent.load_policy_state_dict(state)
        self.weights_version = version
        self.probe = self._probe_action()

    def _probe_action(self) -> list[float]:
        """The greedy action at a fixed observation: shows which policy is loaded."""
        action = self.agent.act(np.zeros(self.layout.obs_dim, dtype=np.float32), explore=False)
        return [round(float(v), 6) for v in np.asarray(action, dtype=np.float64).reshape(-1)]

    # ------------------------------------------------------------------------------------ status

    def _reject(self, topic: str, reason: str, detail: str = "") -> None:
        key = f"{topic}:{reason}"
        self.rejected[key] = self.rejected.get(key, 0) + 1
        self.get_logger().warning(f"rejected message on {topic} ({detail or reason}); "
                                  f"{sum(self.rejected.values())} rejected so far", throttle_duration_sec=2.0)

    def _publish_status(self) -> None:
        values = {
            "actor_id": self.actor_id, "session": self.session, "episodes_sent": self.episodes_sent,
            "next_seq": self.next_seq,
            "episodes_dropped": self.episodes_dropped, "steps": self.steps,
            "success_rate": float(np.mean(self.recent)) if self.recent else 0.0,
            "weights_version": self.weights_version, "weights_rejected": self.weights_rejected,
            "sim_timeouts": self.sim_timeouts, "messages_rejected": dict(self.rejected),
            "probe_action": self.probe, "initial_probe_action": self.initial_probe, "state": self.state,
        }
        self.pub_status.publish(status_msg(contract.ACTOR_STATUS_NAME, values, self.get_clock().now().to_msg(),
                                           hardware_id=self.actor_id))


def main(args: list[str] | None = None) -> int:
    return run_node(ActorNode, "actor_node", args)


if __name__ == "__main__":
    raise SystemExit(main())
