"""actor_node: runs a policy with exploration noise against one sim (or real) arm; sends whole episodes.

An episode loop thread runs ``kuka_rl.training.episode.rollout`` (the trainer's) on a
``kuka_rl.ros.remote_arm.RemoteArm`` (reset = ``reset_episode`` + matched answers, step = ``ee_cmd`` +
matched answers) and puts each finished episode on ``/episodes`` (seq 0, 1, ... per session) once the
learner listens, keeping it until ``/episode_acks`` say the learner stored it (kuka_rl.ros.delivery:
resent after ``resend_after_s`` and after a cut or a learner restart, at most ``max_unacked`` kept); when
the learner says its budget is done the node stops and exits 0. It acts at random until the first
weights arrive, then with ``Agent.act(obs, explore=actor_node.explore)``; weights are validated on arrival
(size, run-key tag, label, stamp, names, shapes, finite values), taken from one learner session at a time
(``kuka_rl.ros.weights.WeightsFollower``) and loaded between episodes.

It never hangs: an unanswered reset or command times out after ``sim_timeout_s`` (``sim_timeouts``),
the unfinished episode is dropped and the reset retried; with no finished episode for
``stall_timeout_s`` ``actor_status`` says ``stalled`` and, with ``exit_on_stall`` (the launcher's), the
node exits with ``contract.EXIT_STALLED`` so its pair is restarted. Malformed messages are rejected and
counted, never fatal. Parameters: the schema's actor_node section and node parameters (kuka_rl.config).
"""

from __future__ import annotations

import re
import secrets
import threading
import time
import zlib
from collections import deque
from typing import Any

import numpy as np
import rclpy
import torch
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Float32MultiArray, UInt8MultiArray

from kuka_rl.agents import make_agent
from kuka_rl.config import agent_kwargs
from kuka_rl.ros import contract, messages, qos
from kuka_rl.ros.auth import node_run_key
from kuka_rl.ros.delivery import Outbox
from kuka_rl.ros.messages import MessageRejected, bounded_subscription
from kuka_rl.ros.node_main import run_node
from kuka_rl.ros.params import ParameterError, declare_node
from kuka_rl.ros.remote_arm import ArmResetFailed, ArmStopped, ArmTimeout, RemoteArm
from kuka_rl.ros.weights import WeightsFollower, probe_action
from kuka_rl.training.common import agent_obs
from kuka_rl.training.episode import Episode, rollout
from kuka_rl.training.learning import layout_from_config

SENDS_PER_FLUSH = 20  # episodes (re)sent per flush at most: after a cut the outbox drains at 1,000/s
FLUSH_PERIOD_S = 0.02
_ID_RE = re.compile(r"^[A-Za-z0-9_./-]{1,64}$")


class ActorNode(Node):
    def __init__(self) -> None:
        super().__init__("actor_node")
        self.config, own = declare_node(self, "actor_node", require_file=True)
        config, lc = self.config, self.config.learner
        self.actor_id = own.actor_id or self.get_namespace().strip("/").replace("/", ".") or "actor"
        if not _ID_RE.match(self.actor_id):
            raise ParameterError(f"the namespace gives actor id {self.actor_id!r}, which does not match "
                                 f"{_ID_RE.pattern}: set parameter 'actor_id'")
        seed, self.max_episodes, status_period = own.seed, own.episodes, own.status_period_s
        if seed == -1:
            seed = (lc.seed * 1_000_003 + zlib.crc32(self.actor_id.encode())) % 2**31
        torch.set_num_threads(1)
        self.layout = layout_from_config(config)
        self.agent = make_agent(lc.agent, self.layout.obs_dim, self.layout.action_dim, seed=seed,
                                **agent_kwargs(config))
        self.rng = np.random.default_rng(seed)
        self.session = secrets.token_hex(4)  # a respawned actor starts a new episode stream
        self.rejected: dict[str, int] = {}
        self.run_key = node_run_key(own.run_key_file)
        self.exit_on_stall, self.exit_code, self.episode_subscribers = own.exit_on_stall, 0, own.episode_subscribers
        self.arm = RemoteArm.from_config(self, config, on_reject=self._reject)
        self.follower = WeightsFollower(config.actor.weights_session_timeout_s)
        own_payload = messages.encode_policy(self.agent.policy_state_dict(), 0, lc.agent)
        self.want_shapes = {k: tuple(v.shape) for k, v in self.agent.policy_state_dict().items()}
        bounded_subscription(self, UInt8MultiArray, contract.POLICY_WEIGHTS, self._on_weights, qos.LATCHED_READER,
                             len(own_payload) + messages.WEIGHTS_SIZE_SLACK, self._reject_error)
        bounded_subscription(self, UInt8MultiArray, contract.EPISODE_ACKS, self._on_acks, qos.ACKS,
                             messages.max_acks_bytes(), lambda e: self._reject_error(e, contract.EPISODE_ACKS))
        self.pub_episodes = self.create_publisher(Float32MultiArray, contract.EPISODES, qos.EPISODES)
        self.pub_status = self.create_publisher(DiagnosticArray, contract.ACTOR_STATUS, qos.STATUS)

        self.state = "idle"  # idle (no sim yet / between episodes) -> running [-> waiting] -> ... -> finished
        self.outbox, self.outbox_lock = Outbox(own.max_unacked, own.resend_after_s), threading.Lock()
        self.matched = False  # the learner's subscription, at the last flush
        self.next_seq = self.episodes_dropped = self.steps = 0  # next_seq: also the episodes finished
        self.recent: deque[float] = deque(maxlen=100)
        self.weights_version = self.sim_timeouts = self.episode_errors = self.on_version = 0
        self.pending_weights: tuple[int, dict] | None = None  # (version, state): loaded between episodes
        self.probe = self.initial_probe = probe_action(self.agent, self.layout.obs_dim)
        self.last_progress: float | None = None  # monotonic time of the last finished episode (or first reset)
        self.stalled, self.stop = False, threading.Event()

        self.create_timer(FLUSH_PERIOD_S, self._flush)
        self.create_timer(float(status_period), self._publish_status)
        self.thread = threading.Thread(target=self._episode_loop, name="actor-episodes", daemon=True)
        self.thread.start()
        self.get_logger().info(f"actor {self.actor_id!r} session {self.session}: agent {lc.agent}, "
                               f"obs_dim {self.layout.obs_dim}, seed {seed}, sim_timeout_s {self.arm.timeout_s}"
                               + (", run key on" if self.run_key else ""))

    # --------------------------------------------------------------------------- the episode loop

    def _episode_loop(self) -> None:
        while not self.stop.is_set():
            if (self.max_episodes and self.next_seq >= self.max_episodes) or self.outbox.learner_done:
                self.state = "finished"
                self.get_logger().info(f"stopping after {self.next_seq} episodes")
                self._load_pending_weights()
                return
            if self._paced():
                continue
            self._load_pending_weights()
            try:
                episode, _ = rollout(self.arm, self._policy, reset_policy=self._on_episode_start)
            except ArmTimeout as error:
                self._timeout(str(error))
            except ArmResetFailed:
                self.state = "idle"
            except ArmStopped:
                return
            except Exception as error:  # never die silently: count, log, retry the reset
                if self.stop.is_set() or not rclpy.ok():
                    return  # the context is going down under a publish
                self.episode_errors += 1
                self.state = "idle"
                self.get_logger().error(f"episode failed ({type(error).__name__}: {error}); retrying the reset "
                                        f"({self.episode_errors} errors so far)", throttle_duration_sec=2.0)
                self.stop.wait(0.5)
            else:
                self._finish_episode(episode)

    def _paced(self) -> bool:
        """``episodes_per_weights`` episodes on one policy version (``on_version``), then wait for the next."""
        limit = self.config.actor.episodes_per_weights
        if not limit or not self.weights_version or self.on_version < limit or self.pending_weights is not None:
            return False
        self.state = "waiting"
        self.stop.wait(FLUSH_PERIOD_S)
        return True

    def _on_episode_start(self) -> None:
        self.state, self.last_progress = "running", self.last_progress or time.monotonic()  # the stall clock
        self.agent.reset()

    def _policy(self, obs: np.ndarray) -> Any:
        if self.weights_version == 0:  # no policy from the learner yet: its warm-up, random actions
            return self.layout.random_action(self.rng)
        return self.agent.act(agent_obs(self.config, obs, self.layout.goal_dim), explore=self.config.actor.explore)

    def _timeout(self, what: str) -> None:
        self.sim_timeouts += 1
        if self.state == "running":  # a reset had succeeded: the unfinished episode is dropped
            self.episodes_dropped += 1
        self.state = "idle"
        self.get_logger().warning(f"{what}; retrying the reset ({self.sim_timeouts} timeouts so far)")

    def _finish_episode(self, episode: Episode) -> None:
        episode.actor_id, episode.seq, episode.session = self.actor_id, self.next_seq, self.session
        self.next_seq += 1
        self.on_version += 1
        self.steps += len(episode)
        self.recent.append(float(episode.success))
        self.last_progress = time.monotonic()
        with self.outbox_lock:
            self.outbox.add(episode)
        self.state = "idle"

    def _flush(self) -> None:
        """Sends what is due; a learner matched anew (after a cut) gets every unacknowledged episode again."""
        with self.outbox_lock:
            matched = self.pub_episodes.get_subscription_count() >= self.episode_subscribers
            if matched and not self.matched:
                self.outbox.rematch()
            self.matched = matched
            for episode in self.outbox.due(SENDS_PER_FLUSH) if matched else []:
                self.pub_episodes.publish(messages.episode_msg(episode, self.run_key))
                self.outbox.sent(episode)
                self.get_logger().info(f"episode sent: seq={episode.seq} steps={len(episode)} success="
                                       f"{int(episode.success)} unacked={len(self.outbox)}")

    def _check_stamp(self, stamp_ns: int, what: str) -> None:
        messages.check_stamp(stamp_ns, self.get_clock().now().nanoseconds, self.config.actor.future_tolerance_s, what)

    def _on_acks(self, msg: UInt8MultiArray) -> None:
        try:
            acks = messages.parse_acks(msg, self.run_key)
            self._check_stamp(acks.stamp_ns, "acks")
        except MessageRejected as error:
            self._reject_error(error, contract.EPISODE_ACKS)
            return
        if acks.stream in (f"{self.actor_id}/{self.session}", messages.ALL_STREAMS) and not self.outbox.learner_done:
            with self.outbox_lock:
                self.outbox.acknowledge(acks)
            if self.outbox.learner_done:
                self.get_logger().info(f"the learner has its episodes: stopping after {self.next_seq} episodes "
                                       f"({self.outbox.lost.get('learner_done', 0)} unacknowledged ones not needed)")

    # ----------------------------------------------------------------------------------- weights

    def _on_weights(self, msg: UInt8MultiArray) -> None:
        try:
            weights = messages.parse_weights(msg, self.run_key)
            self._check_stamp(weights.stamp_ns, "weights")
            verdict, state = self.follower.receive(weights, self.want_shapes)  # refusals raise
        except MessageRejected as error:
            self._reject_error(error)
            return
        if verdict == "adopt" and self.follower.session is not None:
            self.get_logger().warning(f"learner session {self.follower.session} silent for "
                                      f"{self.follower.session_timeout_s:g} s: following session {weights.session}")
        if verdict != "duplicate":  # (the latched re-delivery)
            self.follower.take(weights)
        if state is None:
            return
        self.pending_weights = (weights.version, state)
        self.get_logger().info(f"weights version {weights.version} received ({len(weights.payload)} bytes) from "
                               f"learner session {weights.session}", throttle_duration_sec=5.0)
        if self.state == "finished":  # the episode loop has ended: nothing else loads them
            self._load_pending_weights()

    def _load_pending_weights(self) -> None:
        pending, self.pending_weights = self.pending_weights, None
        if pending is None:
            return
        self.agent.load_policy_state_dict(pending[1])
        self.weights_version, self.on_version = pending[0], 0
        self.probe = probe_action(self.agent, self.layout.obs_dim)

    def _reject_error(self, error: MessageRejected, topic: str = contract.POLICY_WEIGHTS) -> None:
        self._reject(topic, error.reason, str(error))

    def _reject(self, topic: str, reason: str, detail: str = "") -> None:
        key = f"{topic}:{reason}"
        self.rejected[key] = self.rejected.get(key, 0) + 1
        self.get_logger().warning(f"rejected message on {topic} ({detail or reason}); "
                                  f"{sum(self.rejected.values())} rejected so far", throttle_duration_sec=2.0)

    def _seconds_since_episode(self) -> float | None:
        return None if self.last_progress is None else time.monotonic() - self.last_progress

    def _check_stall(self) -> None:
        """Stalled: the arm was reachable once, and no episode has finished for stall_timeout_s."""
        since, limit = self._seconds_since_episode(), self.config.actor.stall_timeout_s
        stalled = bool(limit) and since is not None and since >= limit and self.state != "finished"
        if stalled and self.stalled and self.exit_on_stall:  # a status saying so has gone out: exit now
            self.exit_code = contract.EXIT_STALLED
            self.get_logger().error(f"exiting with code {self.exit_code}: the launcher restarts the sim/actor pair")
        elif stalled and not self.stalled:
            self.get_logger().error(f"stalled: no episode finished for {since:.1f} s (stall_timeout_s {limit:g})")
        self.stalled = stalled

    def _publish_status(self) -> None:
        self._check_stall()
        since, prefix = self._seconds_since_episode(), contract.POLICY_WEIGHTS + ":"
        weights_rejected = {k[len(prefix):]: n for k, n in self.rejected.items() if k.startswith(prefix)}
        values = {
            "actor_id": self.actor_id, "session": self.session, **self.outbox.counts(),
            "next_seq": self.next_seq, "episodes_dropped": self.episodes_dropped, "steps": self.steps,
            "success_rate": float(np.mean(self.recent)) if self.recent else 0.0,
            "weights_version": self.weights_version, "weights_session": self.follower.session or "",
            "weights_rejected": sum(weights_rejected.values()), "weights_rejected_by_reason": weights_rejected,
            "sim_timeouts": self.sim_timeouts, "messages_rejected": dict(self.rejected),
            "probe_action": self.probe, "initial_probe_action": self.initial_probe, "state": self.state,
            "stalled": self.stalled, "seconds_since_episode": "" if since is None else round(since, 1),
        }
        stamp, name = self.get_clock().now().to_msg(), contract.ACTOR_STATUS_NAME
        self.pub_status.publish(messages.status_msg(name, values, stamp, hardware_id=self.actor_id))

    def destroy_node(self) -> None:
        self.stop.set()
        self.arm.close()
        if self.thread.is_alive():
            self.thread.join(timeout=10.0)
        if rclpy.ok():  # done (not interrupted): the last status, delivered before the node goes
            self.state = "finished" if self.outbox.learner_done else self.state
            self._publish_status()
            self.pub_status.wait_for_all_acked(Duration(seconds=1.0))
        if len(self.outbox):
            self.get_logger().warning(f"stopping: {len(self.outbox)} episodes not acknowledged by the learner are lost")
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(ActorNode, "actor_node", args, done=lambda node: bool(node.exit_code or node.outbox.learner_done),
                    exit_code=lambda node: node.exit_code)


if __name__ == "__main__":
    raise SystemExit(main())
