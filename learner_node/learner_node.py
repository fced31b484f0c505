"""learner_node: owns the replay buffer, the GER fit and training; broadcasts policy weights.

- subscribes ``/episodes`` (std_msgs/Float32MultiArray, kuka_rl.ros.messages): every episode is
  validated (layout, field count for this config, length, finite values, done flags, actions, known
  object id, duplicate actor/seq) and rejected ones are counted by reason (logged, throttled, and in
  the metrics); accepted ones go through the same code as the in-process trainer
  (kuka_rl.training.learning: HER relabelling, GER fit and extrinsic term, PER insertion);
- trains on its own thread at ``updates_per_step`` gradient steps per received transition
  (kuka_rl.training.learning.gradient_step, the trainer's update);
- publishes ``/policy_weights`` (std_msgs/UInt8MultiArray, safetensors bytes of
  ``Agent.policy_state_dict()``, latched) every ``weights_every`` updates, and ``/learner/metrics``
  (diagnostic_msgs/DiagnosticArray) every ``metrics_period_s``;
- writes checkpoints (kuka_rl.checkpoint, atomic) every ``checkpoint_every`` episodes, on ``~/save``
  (std_srvs/Trigger) and at the end; ``resume:=true`` continues from ``<out>/checkpoint``;
- after ``episodes`` accepted episodes (the budget, counted over resumes too) logs a summary, writes
  ``<out>/summary.json`` and shuts down cleanly.

Parameters: ``config`` (the run's params YAML), the learner_node section (every key of
kuka_rl.config.LearnerConfig except agent_params, which comes from the file), ``out``, ``resume``,
``weights_every``, ``metrics_period_s`` (``torch_threads`` is a learner_node key of the config).
"""

from __future__ import annotations

import csv
import json
import math
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
import torch
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import Float32MultiArray, UInt8MultiArray
from std_srvs.srv import Trigger

from kuka_rl.agents import make_agent
from kuka_rl.checkpoint import (
    load_checkpoint,
    numpy_rng_state,
    restore_agent,
    save_checkpoint,
    set_numpy_rng_state,
    set_torch_rng_state,
    torch_rng_state,
)
from kuka_rl.config import agent_kwargs
from kuka_rl.envs import resolve_object_ids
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
from kuka_rl.ros.params import ParameterError, declare, declare_config
from kuka_rl.training.learning import (
    agent_gamma,
    exploration_value,
    gradient_step,
    layout_from_config,
    learning_started,
    load_burn_in_buffer,
    make_buffer,
    make_ger,
    maybe_fit_ger,
    scratch_burn_in_missing,
    store_episode,
    write_scalars,
)
from kuka_rl.training.trainer import CSV_COLUMNS, RUNNING_WINDOW

PROGRESS_PERIOD_S = 10.0  # seconds between progress lines in the log


class LearnerNode(Node):
    def __init__(self) -> None:
        super().__init__("learner_node")
        self.config = config = declare_config(self, "learner_node")
        lc = config.learner
        self.out = Path(declare(self, "out", "runs/learner", "run directory: checkpoint/, progress.csv, summary.json"))
        resume = declare(self, "resume", False, "continue from <out>/checkpoint")
        self.weights_every = declare(self, "weights_every", 50, "publish policy weights every K gradient updates")
        metrics_period = declare(self, "metrics_period_s", 1.0, "period of /learner/metrics (s)")
        checks = (("resume", isinstance(resume, bool)),
                  ("weights_every", _int(self.weights_every) and self.weights_every >= 1),
                  ("metrics_period_s", isinstance(metrics_period, int | float) and not isinstance(metrics_period, bool)
                   and metrics_period > 0))
        for name, ok in checks:
            if not ok:
                raise ParameterError(f"parameter {name!r} has an invalid value {self.get_parameter(name).value!r}")
        torch.set_num_threads(lc.torch_threads)

        # ---- the same pieces as kuka_rl.training.trainer.Trainer ----
        self.layout = layout = layout_from_config(config)
        self.episode_layout = EpisodeLayout(len(layout.feature_names), 1 if config.discrete else layout.action_dim)
        self.known_objects = frozenset(resolve_object_ids(config.sim.objects))
        self.agent = make_agent(lc.agent, layout.obs_dim, layout.action_dim, seed=lc.seed, **agent_kwargs(config))
        self.gamma = agent_gamma(self.agent)
        self.buffer = make_buffer(config, layout.obs_dim, layout.action_shape, layout.action_dtype)
        self.ger = make_ger(config)
        self.success_log: list[tuple[int, list[float]]] = []
        self.scratch_burn_in = bool(self.ger is not None and lc.ger_mode == "from_scratch" and not lc.burn_in_file)
        self.rng = np.random.default_rng(lc.seed)
        self.episode = 0
        self.env_steps = 0
        self.updates = 0
        self.update_budget = 0.0
        self.recent: deque[float] = deque(maxlen=RUNNING_WINDOW)
        self.actors: dict[str, dict[str, Any]] = {}  # stream (actor_id/session) -> received, next_seq, missing, seqs
        self.rejected: dict[str, int] = {}
        self.weights_version = 0
        self.losses: dict[str, list[float]] = {"critic_loss": [], "actor_loss": []}
        self.last_losses: dict[str, float] = {}
        self.lock = threading.Lock()
        self.wake = threading.Event()
        self.stop = threading.Event()
        self.finished = False
        self.out.mkdir(parents=True, exist_ok=True)
        if resume:
            self._restore()
        elif lc.burn_in_file:
            load_burn_in_buffer(config, lc.burn_in_file, self.buffer, self.ger, layout.feature_names,
                                layout.goal_cols, self.gamma)
        self.csv_path = self.out / "progress.csv"
        if not (resume and self.csv_path.exists()):
            with self.csv_path.open("w", newline="") as f:
                csv.DictWriter(f, fieldnames=CSV_COLUMNS).writeheader()
        config.save(self.out / "config.yaml")
        self.writer = None
        if lc.tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(self.out / "tb"), purge_step=self.episode + 1 if resume else None)

        self.pub_weights = self.create_publisher(UInt8MultiArray, contract.POLICY_WEIGHTS, qos.LATCHED)
        self.pub_metrics = self.create_publisher(DiagnosticArray, contract.LEARNER_METRICS, qos.STATUS)
        self.create_subscription(Float32MultiArray, contract.EPISODES, self._on_episode, qos.EPISODES)
        self.create_service(Trigger, contract.LEARNER_SAVE, self._on_save)
        self.create_timer(float(metrics_period), self._publish_metrics)
        self._rate_mark = (time.monotonic(), self.updates)
        self.updates_per_s = 0.0
        self._progress_mark, self._progress_episodes = time.monotonic(), -1
        if self.weights_version > 0:  # resumed: actors get the policy at once
            self._publish_weights(self._weights_payload())
        self.thread = threading.Thread(target=self._train_loop, name="learner-train", daemon=True)
        self.thread.start()
        self.get_logger().info(
            f"learner: {lc.method} ({lc.agent}, replay {lc.replay}, GER {lc.ger_mode}, HER {lc.her}); budget "
            f"{lc.episodes} episodes, {lc.updates_per_step} updates/step, weights every {self.weights_every} updates; "
            f"out {self.out}" + (f"; resumed at episode {self.episode}" if resume else ""))

    # ------------------------------------------------------------------------------ episodes in

    def _reject(self, reason: str, detail: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        self.get_logger().warning(f"episode rejected ({reason}: {detail}); {sum(self.rejected.values())} rejected "
                                  "so far", throttle_duration_sec=2.0)

    def _on_episode(self, msg: Float32MultiArray) -> None:
        if self.finished:
            return
        lc = self.config.learner
        try:
            ep = episode_from_msg(msg, self.episode_layout, self.known_objects,
                                  discrete_actions=self.layout.action_dim if self.config.discrete else 0)
        except MessageRejected as error:
            self._reject(error.reason, error.detail)
            return
        actor = self.actors.setdefault(ep.stream, {"received": 0, "next_seq": 0, "missing": 0, "seqs": set()})
        if ep.seq in actor["seqs"]:
            self._reject("duplicate", f"episode {ep.stream} seq {ep.seq} was already received")
            return
        t = len(ep)
        arrays = {
            "obs": ep.obs, "next_obs": ep.next_obs, "reward": ep.reward, "done": ep.done,
            "action": ep.action[:, 0].astype(np.int64) if self.config.discrete else ep.action,
            "object_id": np.full(t, ep.object_id, dtype=np.int64),
        }
        with self.lock:
            if ep.success:
                self.success_log.append((ep.object_id, ep.final_rel[: lc.ger_dim].tolist()))
            self.episode += 1
            self._maybe_fit_ger()
            extrinsic = store_episode(self.config, self.buffer, self.ger, arrays, self.layout.goal_cols, self.gamma,
                                      self.rng)
            self.env_steps += t
            self.update_budget += lc.updates_per_step * t
            self.recent.append(float(ep.success))
            losses = {k: (float(np.mean(v)) if v else "") for k, v in self.losses.items()}
            self.losses = {"critic_loss": [], "actor_loss": []}
            row = {
                "episode": self.episode, "reward": float(ep.reward.sum()), "success": int(ep.success),
                "object_id": ep.object_id, "final_rel_x": ep.final_rel[0], "final_rel_y": ep.final_rel[1],
                "final_rel_z": ep.final_rel[2], "intrinsic_reward": float(ep.reward.sum()),
                "extrinsic_reward": extrinsic, **losses, "exploration": exploration_value(self.agent), "steps": t,
                "env_steps": self.env_steps, "updates": self.updates,
            }
        actor["received"] += 1
        actor["seqs"].add(ep.seq)
        if ep.seq >= actor["next_seq"]:
            actor["missing"] += ep.seq - actor["next_seq"]
            actor["next_seq"] = ep.seq + 1
        else:
            actor["missing"] -= 1  # a late arrival fills a gap
        with self.csv_path.open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=CSV_COLUMNS).writerow(row)
        if self.writer is not None:
            write_scalars(self.writer, row, float(np.mean(self.recent)))
        self.wake.set()
        if self.episode % lc.checkpoint_every == 0:
            self.save()
        if self.episode >= lc.episodes:
            self._finish()

    def _maybe_fit_ger(self) -> None:
        """As Trainer._maybe_fit_ger: GER from scratch burns in until every object has a success."""
        force = False
        if self.ger is not None and self.ger.mode == "from_scratch" and self.scratch_burn_in:
            missing = scratch_burn_in_missing(self.success_log, self.known_objects, self.episode,
                                              self.config.learner.ger_burn_in_max_episodes)
            if missing is None:
                return
            if missing:
                self.get_logger().info(f"GER from scratch: burn-in stopped after {self.episode} episodes; "
                                       f"{len(missing)} objects without a success use the pooled fit")
            self.scratch_burn_in = False
            force = True
        maybe_fit_ger(self.config, self.ger, self.buffer, self.success_log, self.episode, self.layout.goal_cols,
                      self.gamma, force=force)

    # ---------------------------------------------------------------------------------- training

    def _train_loop(self) -> None:
        lc = self.config.learner
        while not self.stop.is_set():
            payload = None
            with self.lock:
                owed = self.update_budget >= 1.0
                if owed:
                    self.update_budget -= 1.0
                    if learning_started(self.config, self.env_steps, len(self.buffer), self.scratch_burn_in):
                        info = gradient_step(self.agent, self.buffer, lc.batch_size)
                        self.updates += 1
                        for key, value in info.items():
                            self.losses[key].append(value)
                        self.last_losses = info
                        if self.updates % self.weights_every == 0:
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

    def _weights_payload(self) -> bytes:
        return encode_policy(self.agent.policy_state_dict(), self.weights_version, self.config.learner.agent)

    def _publish_weights(self, payload: bytes) -> None:
        self.pub_weights.publish(weights_msg(payload, self.weights_version))

    # ------------------------------------------------------------------------- metrics, checkpoints

    def metrics(self) -> dict[str, Any]:
        return {
            "episodes_received": self.episode, "episodes_rejected": sum(self.rejected.values()),
            "rejected_by_reason": dict(self.rejected),
            "episodes_missing": sum(a["missing"] for a in self.actors.values()),
            "success_rate": float(np.mean(self.recent)) if self.recent else 0.0,
            "buffer_size": len(self.buffer), "env_steps": self.env_steps, "updates": self.updates,
            "updates_per_s": round(self.updates_per_s, 2),
            "critic_loss": self.last_losses.get("critic_loss", math.nan),
            "actor_loss": self.last_losses.get("actor_loss", math.nan),
            "weights_version": self.weights_version,
            "actors": {k: {"received": a["received"], "next_seq": a["next_seq"], "missing": a["missing"]}
                       for k, a in self.actors.items()},
        }

    def _publish_metrics(self) -> None:
        now = time.monotonic()
        t0, u0 = self._rate_mark
        if now > t0:
            self.updates_per_s = (self.updates - u0) / (now - t0)
        self._rate_mark = (now, self.updates)
        stamp = self.get_clock().now().to_msg()
        metrics = self.metrics()
        self.pub_metrics.publish(status_msg(contract.LEARNER_STATUS_NAME, metrics, stamp,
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
        lc = self.config.learner
        with self.lock:
            return save_checkpoint(
                self.out / "checkpoint", self.agent.state_dict(), config=self.config.to_dict(),
                counters={"episode": self.episode, "env_steps": self.env_steps, "updates": self.updates},
                agent_hparams=self.agent.hparams(), ger=None if self.ger is None else self.ger.state_dict(),
                rng={"trainer": numpy_rng_state(self.rng), "torch": torch_rng_state()},
                buffer_state=self.buffer.state_dict(), buffer_meta={"kind": lc.replay, "size": len(self.buffer)},
                extra={
                    "update_budget": self.update_budget, "recent": list(self.recent),
                    "success_log": [[o, p] for o, p in self.success_log],
                    "feature_names": list(self.layout.feature_names), "her_goal_dim": self.layout.goal_dim if lc.her
                    else 0, "scratch_burn_in": self.scratch_burn_in, "weights_version": self.weights_version,
                    "rejected": dict(self.rejected),
                    "actors": {k: {**{f: a[f] for f in ("received", "next_seq", "missing")},
                                   "seqs": sorted(a["seqs"])} for k, a in self.actors.items()},
                },
            )

    def _restore(self) -> None:
        try:
            checkpoint = load_checkpoint(self.out / "checkpoint")
            agent = restore_agent(checkpoint)
        except (ValueError, KeyError, OSError) as error:
            raise ParameterError(f"parameter 'resume': cannot resume from {self.out / 'checkpoint'}: {error}") from None
        if agent.hparams()["obs_dim"] != self.layout.obs_dim or type(agent) is not type(self.agent):
            raise ParameterError("parameter 'resume': the checkpoint's agent does not fit this config")
        if checkpoint.buffer_state is None:
            raise ParameterError("parameter 'resume': the checkpoint has no replay buffer")
        self.agent = agent
        self.buffer.load_state_dict(checkpoint.buffer_state)
        if self.ger is not None and checkpoint.meta.get("ger") is not None:
            self.ger.load_state_dict(checkpoint.meta["ger"])
        set_numpy_rng_state(self.rng, checkpoint.meta["rng"]["trainer"])
        set_torch_rng_state(checkpoint.meta["rng"]["torch"])
        c, extra = checkpoint.counters, checkpoint.meta.get("extra", {})
        self.episode, self.env_steps, self.updates = c["episode"], c["env_steps"], c["updates"]
        self.update_budget = float(extra.get("update_budget", 0.0))
        self.recent.extend(extra.get("recent", []))
        self.success_log = [(int(o), list(p)) for o, p in extra.get("success_log", [])]
        self.scratch_burn_in = bool(extra.get("scratch_burn_in", self.scratch_burn_in))
        self.weights_version = int(extra.get("weights_version", 0)) or (1 if self.updates else 0)
        self.rejected = dict(extra.get("rejected", {}))
        for k, a in extra.get("actors", {}).items():
            self.actors[k] = {"received": a["received"], "next_seq": a["next_seq"], "missing": a["missing"],
                              "seqs": set(a["seqs"])}

    def _finish(self) -> None:
        """The episode budget is reached: stop training, checkpoint, summary, then the node exits."""
        self.finished = True
        self.stop.set()
        self.thread.join(timeout=30.0)
        path = self.save()
        summary = self.metrics()
        summary["checkpoint"] = str(path)
        summary["actors"] = {k: {**v, "seqs": sorted(self.actors[k]["seqs"])} for k, v in summary["actors"].items()}
        (self.out / "summary.json").write_text(json.dumps(summary, indent=1))
        self.get_logger().info(
            f"budget of {self.config.learner.episodes} episodes reached: received {summary['episodes_received']} "
            f"(from {len(self.actors)} actor streams), rejected {summary['episodes_rejected']}, success rate "
            f"{summary['success_rate']:.2f}, {self.updates} updates, weights version {self.weights_version}; "
            f"checkpoint {path}")

    def destroy_node(self) -> None:
        self.stop.set()
        if self.thread.is_alive():
            self.thread.join(timeout=30.0)
        if self.writer is not None:
            self.writer.close()
        super().destroy_node()


def _int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def main(args: list[str] | None = None) -> int:
    return run_node(LearnerNode, "learner_node", args, done=lambda node: node.finished)


if __name__ == "__main__":
    raise SystemExit(main())
