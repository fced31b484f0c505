"""Across hosts and through a network cut: every episode reaches the learner exactly once.

The learner runs in one network namespace, two sim/actor pairs in another (tests/ros/netns.py), joined
by a veth link and discovering each other over it (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, UDP only: no
shared memory behind the link's back). Mid-run the link is cut for 30 s, longer than Fast DDS's 20 s
participant lease, so DDS forgets the other side and its own retransmissions stop; the actors keep
playing episodes into their outboxes. After the link is back, the acks/resend protocol
(kuka_rl.ros.delivery) must deliver every episode once: none missing, none stored twice.
"""

from __future__ import annotations

import csv
import json
import re
import time
from pathlib import Path

from tests.ros.graph import Graph
from tests.ros.netns import TwoHosts
from tests.ros.test_graph import write_config

PER_ACTOR = 60
ARMS = ("arm0", "arm1")
CUT_S = 30.0


def _rows(path: Path) -> int:
    try:
        with path.open(newline="") as f:
            return sum(1 for _ in csv.DictReader(f))
    except FileNotFoundError:
        return 0


def _wait(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out after {timeout} s waiting for {what}"
        time.sleep(0.2)


def _sent_seqs(log: str) -> list[int]:
    return [int(s) for s in re.findall(r"episode sent: seq=(\d+)", log)]


def test_a_30_s_cut_between_learner_and_actors_loses_and_duplicates_nothing(tmp_path):
    episodes = PER_ACTOR * len(ARMS)
    config = write_config(tmp_path, episodes, hidden=(32, 32))
    out, progress = tmp_path / "run", tmp_path / "run" / "progress.csv"
    network = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
    with TwoHosts() as hosts, Graph(env=network) as g:
        learner = g.start("learner_node.learner_node", params_file=config, prefix=hosts.a.exec,
                          params={"config": str(config), "out": str(out), "weights_every": 20})
        actors = []
        for i, arm in enumerate(ARMS):
            g.start("sim_node.sim_node", namespace=f"/{arm}", params_file=config, prefix=hosts.b.exec,
                    params={"config": str(config), "seed": i, "publish_clock": i == 0})
            actors.append(g.start("actor_node.actor_node", namespace=f"/{arm}", params_file=config,
                                  prefix=hosts.b.exec, params={"config": str(config), "episodes": PER_ACTOR}))
        _wait(lambda: _rows(progress) >= 10, 120, "the learner's first 10 episodes over the link")

        hosts.cut()
        at_cut, sent_at_cut = _rows(progress), sum(len(_sent_seqs(a.log())) for a in actors)
        time.sleep(CUT_S)  # the partition itself: nothing to wait for but time
        during = _rows(progress) - at_cut
        played_during = sum(len(_sent_seqs(a.log())) for a in actors) - sent_at_cut
        hosts.restore()

        assert learner.wait(timeout=240) == 0, learner.log()[-3000:]
        for actor in actors:  # the learner's done acks stop them; nothing of theirs was left unacknowledged
            assert actor.wait(timeout=30) == 0, actor.log()[-3000:]
            assert "(0 unacknowledged ones not needed)" in actor.log(), actor.log()[-2000:]
        logs = [a.log() for a in actors]

    assert played_during >= 10 and during <= 5  # the cut was real: episodes were played but did not arrive
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes_received"] == episodes and summary["episodes_missing"] == 0, summary
    assert set(summary["rejected_by_reason"]) <= {"duplicate"}  # resent copies it had: dropped and counted
    streams = summary["actors"]
    assert len(streams) == len(ARMS)
    for stream in streams.values():  # each actor's seqs 0..N-1, each stored once
        assert stream["received"] == PER_ACTOR and stream["seqs"] == list(range(PER_ACTOR)), stream
    assert _rows(progress) == episodes  # one progress row per stored episode
    resent = [seq for log in logs for seq in set(_sent_seqs(log)) if _sent_seqs(log).count(seq) > 1]
    assert resent, "no episode was sent twice: the cut did not exercise the resend path"
