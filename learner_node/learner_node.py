"""learner_node: a ROS shell around ``kuka_rl.training.learner.Learner`` (buffer, GER, training, checkpoints).

``/episodes`` (kuka_rl.ros.messages) are validated - size first, the run-key tag when there is a key,
layout, fields, finite and plausible values, known object, duplicate seq, room for a new stream
(kuka_rl.ros.streams) - and rejects are counted by reason, never toward the budget; accepted ones go to
``Learner.add_episode``, the trainer's code, which first appends them to ``<out>/episodes.log`` (replayed
on resume: a crash loses nothing accepted); ``/episode_acks`` then tell the actors what is stored
(kuka_rl.ros.delivery: they resend the rest; duplicates are dropped and acknowledged again). A thread
pays ``updates_per_step`` gradient steps per received transition (``Learner.train``) and publishes
``/policy_weights`` (kuka_rl.ros.weights) every ``weights_every`` updates and once it has paid every
update owed when actors are paced (``episodes_per_weights``); ``/learner/metrics`` every
``metrics_period_s``. Checkpoints at the start (a crash can always resume), every ``checkpoint_every``
episodes, on ``~/save``, at the end and on Ctrl-C / SIGTERM; ``resume:=true`` continues from
``<out>/checkpoint``. Once ``episodes`` are accepted (over resumes too) and their updates paid, it writes
``<out>/summary.json``, tells every actor (``done`` acks) and exits. Parameters: the learner_node section.
"""

from __future__ import annotations

import json
import secrets
import threading
import time
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Float32MultiArray, UInt8MultiArray
from std_srvs.srv import Trigger

from kuka_rl.checkpoint import atomic_write_bytes
from kuka_rl.ros import contract, messages, qos
from kuka_rl.ros.auth import node_run_key
from kuka_rl.ros.delivery import AckSender
from kuka_rl.ros.messages import MessageRejected
from kuka_rl.ros.node_main import run_node
from kuka_rl.ros.params import ParameterError, declare_node
from kuka_rl.ros.streams import EpisodeStreams
from kuka_rl.ros.weights import WeightsPublisher
from kuka_rl.training.learner import Learner, ResumeError

PROGRESS_PERIOD_S = 10.0  # seconds between progress lines in the log
MAX_TRAINING_ERRORS = 100  # failed gradient steps in a row before the node gives up


class LearnerNode(Node):
    def __init__(self) -> None:
        super().__init__("learner_node")
        self.config, own = declare_node(self, "learner_node")
        config = self.config
        self.out, resume = Path(own.out), own.resume
        self.weights_every, metrics_period = own.weights_every, own.metrics_period_s
        self.run_key = node_run_key(own.run_key_file)
        try:
            self.learner = Learner(config, self.out, resume=resume, log=self.get_logger().info, episode_log=True,
                                   only_new_runs=True)  # it checkpoints as it starts: a progress.csv is a run
        except ResumeError as error:
            raise ParameterError(f"parameter 'resume': {error}") from None
        layout = self.learner.layout
        action_fields = 1 if config.discrete else layout.action_dim
        self.episode_layout = messages.EpisodeLayout(len(layout.feature_names), action_fields)
        self.known_objects = frozenset(self.learner.object_ids)
        extra = self.learner.extra
        self.streams = EpisodeStreams(extra.get("actors"), extra.get("stream_ranges"), extra.get("retired_streams"),
                                      max_streams=own.max_streams, idle_s=own.stream_idle_s,
                                      replayed=self.learner.take_replayed())  # from the episode log
        self.rejected: dict[str, int] = dict(extra.get("rejected", {}))
        self.weights_version = int(extra.get("weights_version", 0)) or (1 if self.learner.updates else 0)
        self.learner.extra_state = self._checkpoint_extra
        if not resume:
            self.learner.save()  # so that a respawn with resume:=true always finds a checkpoint
        self.session = secrets.token_hex(8)  # versions count within it; a resumed learner is a new session
        self.training_errors = self.consecutive_errors = self.exit_code = self.versioned_updates = 0
        self.lock = threading.Lock()
        self.wake, self.stop = threading.Event(), threading.Event()
        self.drained = threading.Event()  # the budget is in and every update it owes is paid
        self.finished, self.budget_in, self.paced = False, False, config.actor.episodes_per_weights > 0

        self.weights = WeightsPublisher(self, self.session, own.weights_refresh_s, self.run_key)
        self.pub_acks = self.create_publisher(UInt8MultiArray, contract.EPISODE_ACKS, qos.ACKS)
        self.acks = AckSender(self.session, lambda a: self.pub_acks.publish(messages.acks_msg(a, self.run_key)),
                              lambda: self.get_clock().now().nanoseconds)
        self.create_timer(own.ack_period_s, self._send_acks)
        if self.learner.episode >= config.learner.episodes:  # resumed with its budget in (a crash while draining)
            self.budget_in = True
            self.acks.finish(self.streams.ranges())
        self.pub_metrics = self.create_publisher(DiagnosticArray, contract.LEARNER_METRICS, qos.STATUS)
        messages.bounded_subscription(self, Float32MultiArray, contract.EPISODES, self._on_episode, qos.EPISODES,
                                      messages.max_episode_bytes(self.episode_layout), self._refuse)
        self.create_service(Trigger, contract.LEARNER_SAVE, self._on_save)
        self.create_timer(float(metrics_period), self._publish_metrics)
        self._rate_mark = (time.monotonic(), self.learner.updates)
        self.updates_per_s = 0.0
        self._progress_mark, self._progress_episodes = time.monotonic(), -1
        if self.weights_version > 0:  # resumed: actors get the policy at once
            self.weights.publish(self.weights_version, self._weights_payload())
        self.thread = threading.Thread(target=self._train_loop, name="learner-train", daemon=True)
        self.thread.start()
        self.get_logger().info(
            f"learner: {self.learner.describe()}, weights every {self.weights_every} updates; out {self.out}; "
            f"session {self.session}" + (", run key on" if self.run_key else "")
            + (f"; resumed at episode {self.learner.episode}" if resume else ""))

    # ------------------------------------------------------------------------------ episodes in

    def _reject(self, reason: str, detail: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        self.get_logger().warning(f"episode rejected ({reason}: {detail}); {sum(self.rejected.values())} rejected "
                                  "so far", throttle_duration_sec=2.0)

    def _on_episode(self, msg: Float32MultiArray) -> None:
        if self.budget_in:
            return
        try:
            episode = messages.episode_from_msg(
                msg, self.episode_layout, self.known_objects, feature_names=self.learner.layout.feature_names,
                discrete_actions=self.learner.layout.action_dim if self.config.discrete else 0, run_key=self.run_key)
        except MessageRejected as error:
            self._refuse(error)
            return
        with self.lock:
            refused = self.streams.admit(episode) or self._store(episode)
            if refused in (None, "duplicate"):
                self.acks.note(episode.stream)  # a duplicate is acknowledged again: its ack was lost
        if refused not in (None, "storage"):  # (a storage failure is counted already)
            self._reject(refused, self.streams.refusal_detail(refused, episode.stream, episode.seq))
        if refused is not None:
            return
        if self.learner.episode >= self.config.learner.episodes:
            self.budget_in = True  # train on every accepted episode, as the trainer does, then finish
            with self.lock:
                self.acks.finish(self.streams.ranges())  # the actors stop now: their episodes are not needed
        self.wake.set()

    def _refuse(self, error: MessageRejected) -> None:
        """A tagged episode refused for its content has its seq settled and acknowledged, so its actor drops it
        instead of resending it every few seconds: counted once (a resend meanwhile as a duplicate)."""
        if self.finished:
            return
        key, already = error.episode_key, None
        with self.lock:
            if key is not None and (already := self.streams.refuse(*key)) in (None, "duplicate"):
                self.acks.note(key[0])
        self._reject(already or error.reason,
                     self.streams.refusal_detail(already, *key) if already else error.detail)

    def _store(self, episode) -> str | None:
        """Into the episode log and the buffer (then it counts for its stream); "storage" if the disk refused."""
        try:
            self.learner.write_ahead(episode)
        except OSError as error:
            self._reject("storage", f"cannot append to the episode log: {error}; the actor will resend it")
            return "storage"
        self.streams.accept(episode)  # first: a checkpoint the episode triggers holds its stream's count too
        self.learner.accept(episode)
        return None

    def _send_acks(self) -> None:
        with self.lock:
            ranges = self.streams.ranges()
        self.acks.tick(ranges)

    def _checkpoint_extra(self) -> dict[str, Any]:
        return {"weights_version": self.weights_version, "rejected": dict(self.rejected),
                "actors": self.streams.summary(), "stream_ranges": self.streams.ranges(),
                "retired_streams": dict(self.streams.retired)}

    def _train_loop(self) -> None:
        while not self.stop.is_set():
            payload = None
            with self.lock:
                owed = self.learner.updates_owed() > 0
                made = owed and self._train_step()
                caught_up = self.paced and not owed and self.learner.updates > self.versioned_updates
                if (made and self.learner.updates % self.weights_every == 0) or caught_up:
                    self.weights_version, self.versioned_updates = self.weights_version + 1, self.learner.updates
                    version, payload = self.weights_version, self._weights_payload()
            if payload is not None:
                try:
                    self.weights.publish(version, payload)
                except Exception as error:  # the context is going down
                    if rclpy.ok():
                        self.get_logger().error(f"publishing weights failed: {error}")
                    return
            if not owed and self.budget_in:
                self.drained.set()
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
        state = self.learner.agent.policy_state_dict()
        return messages.encode_policy(state, self.weights_version, self.config.learner.agent)

    # ------------------------------------------------------------------------- metrics, checkpoints

    def metrics(self) -> dict[str, Any]:
        m = self.learner.metrics()
        return {
            "episodes_received": m["episodes_received"], "episodes_rejected": sum(self.rejected.values()),
            "rejected_by_reason": dict(self.rejected), "episodes_missing": self.streams.missing,
            "success_rate": m["success_rate"], "buffer_size": m["buffer_size"], "env_steps": m["env_steps"],
            "updates": m["updates"], "updates_per_s": round(self.updates_per_s, 2),
            "critic_loss": m["critic_loss"], "actor_loss": m["actor_loss"], "weights_version": self.weights_version,
            "actors": self.streams.summary(), "training_errors": self.training_errors, "session": self.session,
            "streams": self.streams.counts(),
        }

    def _publish_metrics(self) -> None:
        now = time.monotonic()
        t0, u0 = self._rate_mark
        if now > t0:
            self.updates_per_s = (self.learner.updates - u0) / (now - t0)
        self._rate_mark = (now, self.learner.updates)
        metrics = self.metrics()
        self.pub_metrics.publish(messages.status_msg(contract.LEARNER_STATUS_NAME, metrics,
                                                     self.get_clock().now().to_msg(),
                                                     hardware_id=self.get_fully_qualified_name()))
        self._log_progress(metrics, now)

    def _log_progress(self, metrics: dict, now: float) -> None:
        """A progress line every PROGRESS_PERIOD_S while episodes come in: what `make run` shows."""
        if now - self._progress_mark < PROGRESS_PERIOD_S or metrics["episodes_received"] == self._progress_episodes:
            return
        self._progress_mark, self._progress_episodes = now, metrics["episodes_received"]
        self.get_logger().info(contract.progress_line(metrics, self.config.learner.episodes))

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
            return self.learner.save()

    def done(self) -> bool:
        """Polled by the spin loop: finish once the budget is in and its updates are paid."""
        if self.drained.is_set() and not self.finished:
            self._finish()
        return self.finished

    def _finish(self) -> None:
        """The episode budget is reached: stop training, checkpoint, summary, then the node exits."""
        self.finished = True
        self.stop.set()
        self.thread.join(timeout=30.0)
        path = self.save()
        summary = {**self.metrics(), "checkpoint": str(path), "actors": self.streams.summary(with_seqs=True)}
        atomic_write_bytes(self.out / "summary.json", json.dumps(summary, indent=1).encode())
        self.pub_acks.wait_for_all_acked(Duration(seconds=2.0))  # the done acks delivered before this process goes
        self.get_logger().info(
            f"budget of {self.config.learner.episodes} episodes reached: received {summary['episodes_received']} "
            f"(from {len(self.streams.streams)} actor streams), rejected {summary['episodes_rejected']}, success "
            f"rate {summary['success_rate']:.2f}, {summary['updates']} updates, weights version "
            f"{self.weights_version}; checkpoint {path}")

    def destroy_node(self) -> None:
        self.stop.set()
        if self.thread.is_alive():
            self.thread.join(timeout=30.0)
        if not self.finished and self.learner.episode > 0:  # Ctrl-C / SIGTERM: keep what was accepted
            self.get_logger().info(f"stopped at episode {self.learner.episode}: checkpoint {self.save()}")
        self.learner.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(LearnerNode, "learner_node", args, done=lambda node: node.done(),
                    exit_code=lambda node: node.exit_code)


if __name__ == "__main__":
    raise SystemExit(main())
