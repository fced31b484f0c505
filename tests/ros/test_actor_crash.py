"""Killing an actor mid-episode (SIGKILL) leaves the learner and the other sim/actor pair working: the
partial episode is never sent, so the learner rejects nothing, misses nothing and counts nothing twice."""

import contextlib
import json
import os
import re
import signal
import time
from pathlib import Path

import yaml
from diagnostic_msgs.msg import DiagnosticArray

from kuka_rl.ros import contract, qos
from kuka_rl.ros.messages import episode_status_from_msg, status_from_msg
from tests.ros.graph import Graph


def write_config(directory: Path) -> Path:
    params = {"method": "ddpg", "agent": "ddpg", "agent_params": {"hidden_sizes": [16, 16]}, "episodes": 10_000,
              "batch_size": 16, "buffer_capacity": 5000, "warmup_steps": 16, "updates_per_step": 1.0,
              "replay": "uniform", "checkpoint_every": 100_000, "tensorboard": False}
    data = {"sim_node": {"ros__parameters": {"objects": "default"}},
            "actor_node": {"ros__parameters": {"explore": True, "sim_timeout_s": 10.0}},
            "learner_node": {"ros__parameters": params}}
    path = directory / "crash.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_killing_an_actor_mid_episode_leaves_the_learner_and_the_other_actor_working(tmp_path):
    config = write_config(tmp_path)
    arms = ("arm0", "arm1")
    with Graph() as g:
        learner = g.start("learner_node.learner_node", params_file=config,
                          params={"config": str(config), "out": str(tmp_path / "run"), "weights_every": 10,
                                  "metrics_period_s": 0.2})
        actors = {}
        for i, arm in enumerate(arms):
            g.start("sim_node.sim_node", namespace=f"/{arm}", params_file=config,
                    params={"config": str(config), "seed": i, "publish_clock": i == 0})
            actors[arm] = g.start("actor_node.actor_node", namespace=f"/{arm}", params_file=config,
                                  params={"config": str(config), "status_period_s": 0.2})
        victim = actors["arm1"]
        with g.client() as c:
            metrics = c.collect(DiagnosticArray, contract.LEARNER_METRICS, qos.STATUS)
            answers = c.collect(DiagnosticArray, "/arm1/episode_status", qos.STATE)

            def last_metrics() -> dict:
                values = status_from_msg(metrics[-1], contract.LEARNER_STATUS_NAME)
                return {**values, "actors": json.loads(values["actors"])}

            def received(arm: str) -> int:
                return sum(v["received"] for k, v in last_metrics()["actors"].items() if k.startswith(arm + "/"))

            # both pairs deliver episodes
            assert c.spin_until(lambda: metrics and all(received(a) >= 1 for a in arms), 30), (
                learner.log()[-1500:], actors["arm0"].log()[-1500:], victim.log()[-1500:])

            # catch arm1 mid-episode: freeze it (SIGSTOP) right after an answer to a command, let in-flight
            # messages land, and check its sim's last answer: an episode started, >= 1 step, not done
            killed_in = None
            deadline = time.monotonic() + 15
            while killed_in is None and time.monotonic() < deadline:
                seen = len(answers)
                c.spin_until(lambda seen=seen: len(answers) > seen and not episode_status_from_msg(answers[-1]).done
                             and episode_status_from_msg(answers[-1]).step >= 1, 5)
                os.killpg(victim.proc.pid, signal.SIGSTOP)
                c.spin_for(0.3)
                status = episode_status_from_msg(answers[-1])
                if not status.done and status.step >= 1:
                    killed_in = status
                    victim.kill()  # SIGKILL to the stopped process group
                else:
                    os.killpg(victim.proc.pid, signal.SIGCONT)
            if killed_in is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(victim.proc.pid, signal.SIGCONT)
            assert killed_in is not None, "could not catch arm1 in the middle of an episode"
            assert not victim.alive()

            # everything arm1 finished was sent (seq 0 .. E-2); episode E (the partial one) never was
            sent = [int(s) for s in re.findall(r"episode sent: seq=(\d+)", victim.log())]
            assert sent == list(range(killed_in.episode - 1)), (sent, killed_in)
            session = re.search(r"session ([0-9a-f]+)", victim.log()).group(1)
            stream = f"arm1/{session}"
            assert c.spin_until(lambda: last_metrics()["actors"].get(stream, {}).get("received") == len(sent), 30)
            at_kill = last_metrics()
            arm0_at_kill = received("arm0")

            # the learner keeps running, training and receiving from arm0
            assert c.spin_until(lambda: received("arm0") >= arm0_at_kill + 2, 20), actors["arm0"].log()[-2000:]
            after = last_metrics()
            assert learner.alive() and actors["arm0"].alive()
            assert int(after["updates"]) > int(at_kill["updates"])
            assert after["actors"][stream] == {"received": len(sent), "next_seq": len(sent), "missing": 0}
            assert int(after["episodes_received"]) == sum(v["received"] for v in after["actors"].values())
            assert after["episodes_rejected"] == "0" and after["episodes_missing"] == "0"
        assert "Traceback" not in learner.log() + actors["arm0"].log()
