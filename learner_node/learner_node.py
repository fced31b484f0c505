"""learner_node: a ROS shell around ``kuka_rl.training.learner.Learner`` (buffer, GER, training, checkpoints).

- subscribes ``/episodes`` (std_msgs/Float32MultiArray, kuka_rl.ros.messages): every episode is
  validated (layout, field count for this config, length, finite values, done flags, actions, known
  object id, duplicate actor/seq) and rejected ones are counted by reason (logged, throttled, and in
  the metrics); accepted ones go to ``Learner.add_episode``, the in-process trainer's code;
- trains on its own thread at ``updates_per_step`` gradient steps per received transition
  (``Learner.train``);
- publishes ``/policy_weights`` (std_msgs/UInt8MultiArray, safetensors bytes of
  ``Agent.policy_state_dict()``, latched) every ``weights_every`` updates, and ``/learner/metrics``
  (diagnostic_msgs/DiagnosticArray) every ``metrics_period_s``;
- checkpoints every ``checkpoint_every`` episodes, on ``~/save`` (std_srvs/Trigger) and at the end;
  ``resume:=true`` continues from ``<out>/checkpoint``;
- after ``episodes`` accepted episodes (the budget, counted over resumes too) logs a summary, writes
  ``<out>/summary.json`` and shuts down cleanly.

Parameters: ``config`` (the run's params YAML), the learner_node section of the config schema, ``out``,
``resume``, ``weights_every``, ``metrics_period_s``.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import Float32MultiArray, UInt8MultiArray
from std_srvs.srv import Trigger

from kuka_rl.checkpoint import atomic_write_bytes
from kuka_rl.ros import contract, qos
from kuka_rl.ros.messages import (
    EpisodeLayout,
    MessageRejected,
    encode_policy,
    episode_from_msg,
    status_msg,
    weights_msg,
)
from kuka_rl.ros.node_main import run_node
from kuka_rl.ros.params import ParameterError, declare_node
from kuka_rl.training.episode import Episode
from kuka_rl.training.learner import Learner, ResumeError

PROGRESS_PERIOD_S = 10.0  # seconds between progress lines in the log
MAX_TRAINING_ERRORS = 100  # failed gradient steps in a row before the node gives up


class EpisodeStreams:
    """Per actor stream (``actor_id/session``): received, next expected seq, missing seqs, seqs seen."""

    def __init__(self, saved: dict[str, Any] | None = None) -> None:
        self.streams: dict[str, dict[str, Any]] = {}
        for key, s in (saved or {}).items():
            self.streams[key] = {"received": s["received"], "next_seq": s["next_seq"], "missing": s["missing"],
                                 "seqs": set(s["seqs"])}

    def is_duplicate(self, episode: Episode) -> bool:
        stream = self.streams.get(episode.stream)
        return stream is not None and episode.seq in stream["seqs"]

    def accept(self, episode: Episode) -> None:
        s = self.streams.setdefault(episode.stream, {"received": 0, "next_seq": 0, "missing": 0, "seqs": set()})
        s["received"] += 1
        s["seqs"].add(episode.seq)
        if episode.seq >= s["next_seq"]:
            s["missing"] += episode.seq - s["next_seq"]
            s["next_seq"] = episode.seq + 1
        else:
            s["missing"] -= 1  # a late arrival fills a gap

    @property
    def missing(self) -> int:
        return sum(s["missing"] for s in self.streams.values())

    def summary(self, with_seqs: bool = False) -> dict[str, dict[str, Any]]:
        keys = ("received", "next_seq", "missing")
        return {k: {**{f: s[f] for f in keys}, **({"seqs": sorted(s["seqs"])} if with_seqs else {})}
                for k, s in self.streams.items()}


class LearnerNode(Node):
    def __init__(self) -> None:
        super().__init__("learner_node")
        self.config, own = declare_node(self, "learner_node")
        config = self.config
        self.out, resume = Path(own.out), own.resume
        self.weights_every, metrics_period = own.weights_every, own.metrics_period_s
        try:
            self.learner = Learner(config, self.out, resume=resume, log=self.get_logger().info)
        except ResumeError as error:
            raise ParameterError(f"parameter 'resume': {error}") from None
        layout = self.learner.layout
        self.episode_layout = EpisodeLayout(len(layout.feature_names), 1 if config.discrete else layout.action_dim)
        self.known_objects = frozenset(self.learner.object_ids)
        extra = self.learner.extra
        self.streams = EpisodeStreams(extra.get("actors"))
        self.rejected: dict[str, int] = dict(extra.get("rejected", {}))
        self.weights_version = int(extra.get("weights_version", 0)) or (1 if self.learner.updates else 0)
        self.training_errors = self.consecutive_errors = self.exit_code = 0
        self.lock = threading.Lock()
        self.wake = threading.Event()
        self.stop = threading.Event()
        self.finished = False

        self.pub_weights = self.create_publisher(UInt8MultiArray, contract.POLICY_WEIGHTS, qos.LATCHED)
        self.pub_metrics = self.create_publisher(DiagnosticArray, contract.LEARNER_METRICS, qos.STATUS)
        self.create_subscription(Float32MultiArray, contract.EPISODES, self._on_episode, qos.EPISODES)
        self.create_service(Trigger, contract.LEARNER_SAVE, self._on_save)
        self.create_timer(float(metrics_period), self._publish_metrics)
        self._rate_mark = (time.monotonic(), self.learner.updates)
        self.updates_per_s = 0.0
        self._progress_mark, self._progress_episodes = time.monotonic(), -1
        if self.weights_version > 0:  # resumed: actors get the policy at once
            self._publish_weights(self._weights_payload())
        self.thread = threading.Thread(target=self._train_loop, name="learner-train", daemon=True)
        self.thread.start()
        lc = config.learner
        self.get_logger().info(
            f"learner: {lc.method} ({lc.agent}, replay {lc.replay}, GER {lc.ger_mode}, HER {lc.her}); budget "
            f"{lc.episodes} episodes, {lc.updates_per_step} updates/step, weights every {self.weights_every} updates; "
            f"out {self.out}" + (f"; resumed at episode {self.learner.episode}" if resume else ""))

    # ------------------------------------------------------------------------------ episodes in

    def _reject(self, reason: str, detail: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        self.get_logger().warning(f"episode rejected ({reason}: {detail}); {sum(self.rejected.values())} rejected "
                                  "so far", throttle_duration_sec=2.0)

    def _on_episode(self, msg: Float32MultiArray) -> None:
        if self.finished:
            return
        try:
            episode = episode_from_msg(msg, self.episode_layout, self.known_objects,
                                       discrete_actions=self.learner.layout.action_dim if self.config.discrete else 0,
                                       feature_names=self.learner.layout.feature_names)
        except MessageRejected as error:
            self._reject(error.reason, error.detail)
            return
        if self.streams.is_duplicate(episode):
            self._reject("duplicate", f"episode {episode.stream} seq {episode.seq} was already received")
            return
        with self.lock:
            self.streams.accept(episode)
            self.learner.extra = self._checkpoint_extra()
            self.learner.record_steps(len(episode))
            self.learner.add_episode(episode)
        self.wake.set()
        if self.learner.episode >= self.config.learner.episodes:
            self._finish()

    def _checkpoint_extra(self) -> dict[str, Any]:
        return {"weights_version": self.weights_version, "rejected": dict(self.rejected),
                "actors": self.streams.summary(with_seqs=True)}

    # ---------------------------------------------------------------------------------- training

    def _train_loop(self) -> None:
        while not self.stop.is_set():
            payload = None
            with self.lock:
                owed = self.learner.updates_owed() > 0
                if owed and self._train_step() and self.learner.updates % self.weights_every == 0:
                    self.weights_version += 1
                    payload = self._weights_payload()
            if payload is not None:
                try:
                    self._publish_weights(payload)
                except Exception as error:  # the context is going down
                    if rclpy.ok():
                        self.get_logger().error(f"publishing weights failed: {error}")
                    return
            if not owed:
                self.wake.wait(0.05)
                self.wake.clear()

    def _train_step(self) -> bool:
        """One owed gradient step. A failing batch is dropped and counted; after MAX_TRAINING_ERRORS in a row
        the node stops with exit code 1 (the launcher then stops or restarts it): never a silent dead thread."""
        try:
            made = self.learner.train(1) > 0
        except Exception as error:
            self.training_errors += 1
            self.consecutive_errors += 1
            self.get_logger().error(f"gradient step failed ({type(error).__name__}: {error}); batch dropped, "
                                    f"{self.training_errors} training errors", throttle_duration_sec=2.0)
            if self.consecutive_errors >= MAX_TRAINING_ERRORS:
                self.get_logger().fatal(f"{self.consecutive_errors} gradient steps in a row failed: stopping")
                self.exit_code, self.finished = 1, True
                self.stop.set()
            return False
        self.consecutive_errors = 0
        return made

    def _weights_payload(self) -> bytes:
        return encode_policy(self.learner.agent.policy_state_dict(), self.weights_version, self.config.learner.agent)

    def _publish_weights(self, payload: bytes) -> None:
        self.pub_weights.publish(weights_msg(payload, self.weights_version))

    # ------------------------------------------------------------------------- metrics, checkpoints

    def metrics(self) -> dict[str, Any]:
        m = self.learner.metrics()
        return {
            "episodes_received": m["episodes_received"], "episodes_rejected": sum(self.rejected.values()),
            "rejected_by_reason": dict(self.rejected), "episodes_missing": self.streams.missing,
            "success_rate": m["success_rate"], "buffer_size": m["buffer_size"], "env_steps": m["env_steps"],
            "updates": m["updates"], "updates_per_s": round(self.updates_per_s, 2),
            "critic_loss": m["critic_loss"], "actor_loss": m["actor_loss"], "weights_version": self.weights_version,
            "actors": self.streams.summary(), "training_errors": self.training_errors,
        }

    def _publish_metrics(self) -> None:
        now = time.monotonic()
        t0, u0 = self._rate_mark
        if now > t0:
            self.updates_per_s = (self.learner.updates - u0) / (now - t0)
        self._rate_mark = (now, self.learner.updates)
        metrics = self.metrics()
        self.pub_metrics.publish(status_msg(contract.LEARNER_STATUS_NAME, metrics, self.get_clock().now().to_msg(),
                                            hardware_id=self.get_fully_qualified_name()))
        self._log_progress(metrics, now)

    def _log_progress(self, metrics: dict, now: float) -> None:
        """A progress line every PROGRESS_PERIOD_S while episodes come in: what `make run` shows."""
        if now - self._progress_mark < PROGRESS_PERIOD_S or metrics["episodes_received"] == self._progress_episodes:
            return
        self._progress_mark, self._progress_episodes = now, metrics["episodes_received"]
        self.get_logger().info(
            f"progress: {metrics['episodes_received']}/{self.config.learner.episodes} episodes, success rate "
            f"{metrics['success_rate']:.2f}, {metrics['updates']} updates ({metrics['updates_per_s']:.1f}/s), "
            f"buffer {metrics['buffer_size']}, rejected {metrics['episodes_rejected']}")

    def _on_save(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            response.message = str(self.save())
            response.success = True
        except Exception as error:  # a full disk must not take the learner down
            response.success, response.message = False, f"checkpoint failed: {error}"
            self.get_logger().error(response.message)
        return response

    def save(self) -> Path:
        with self.lock:
            self.learner.extra = self._checkpoint_extra()
            return self.learner.save()

    def _finish(self) -> None:
        """The episode budget is reached: stop training, checkpoint, summary, then the node exits."""
        self.finished = True
        self.stop.set()
        self.thread.join(timeout=30.0)
        path = self.save()
        summary = self.metrics()
        summary["checkpoint"] = str(path)
        summary["actors"] = self.streams.summary(with_seqs=True)
        atomic_write_bytes(self.out / "summary.json", json.dumps(summary, indent=1).encode())
        self.get_logger().info(
            f"budget of {self.config.learner.episodes} episodes reached: received {summary['episodes_received']} "
            f"(from {len(self.streams.streams)} actor streams), rejected {summary['episodes_rejected']}, success "
            f"rate {summary['success_rate']:.2f}, {summary['updates']} updates, weights version "
            f"{self.weights_version}; checkpoint {path}")

    def destroy_node(self) -> None:
        self.stop.set()
        if self.thread.is_alive():
            self.thread.join(timeout=30.0)
        self.learner.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(LearnerNode, "learner_node", args, done=lambda node: node.finished,
                    exit_code=lambda node: node.exit_code)


if __name__ == "__main__":
    raise SystemExit(main())
