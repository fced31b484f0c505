"""kill -9 of the learner under `kuka_rl launch`: it is respawned with resume:=true, replays its episode log,
the actors resend what it had not acknowledged, and the run ends with every episode stored exactly once."""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import sys
import time

from tests.ros.graph import REPO, new_domain_id
from tests.ros.test_graph import write_config
from tests.ros.test_hostile_inputs import _pid
from tests.ros.test_launch import Watched

BUDGET = 40
CHECKPOINT_EVERY = 7


def _episodes(progress) -> list[int]:
    try:
        with progress.open(newline="") as f:
            return [int(r["episode"]) for r in csv.DictReader(f)]
    except (FileNotFoundError, KeyError, ValueError):
        return []


def test_a_killed_learner_is_respawned_and_loses_nothing_it_had_accepted(tmp_path):
    config = write_config(tmp_path, BUDGET, hidden=(16, 16), checkpoint_every=CHECKPOINT_EVERY)
    out, progress = tmp_path / "run", tmp_path / "run" / "progress.csv"
    env = {**os.environ, "ROS_DOMAIN_ID": str(new_domain_id()), "PYTHONUNBUFFERED": "1",
           "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}
    launcher = Watched([sys.executable, "-m", "kuka_rl.cli", "launch", str(config), "--out", str(out), "--actors",
                        "2", "--sigint-timeout", "3"], env)
    try:
        launcher.wait_for(r"\[launch\] started learner_node", 30)
        deadline = time.monotonic() + 120
        while not (CHECKPOINT_EVERY + 2 <= len(_episodes(progress)) and len(_episodes(progress)) % CHECKPOINT_EVERY
                   in (2, 3, 4)):  # between two checkpoints: episodes only in the episode log
            assert time.monotonic() < deadline and launcher.proc.poll() is None, launcher.text[-4000:]
            time.sleep(0.02)
        os.kill(_pid(launcher.text, "learner_node"), signal.SIGKILL)
        launcher.wait_for(r"learner_node \(pid \d+\) killed by SIGKILL", 30)
        launcher.wait_for(r"respawning learner_node", 30)
        assert launcher.proc.wait(timeout=180) == 0, launcher.text[-4000:]
    finally:
        launcher.kill()
    text = launcher.text
    assert "episode log: replayed" in text, text[-4000:]  # what was only in the log came back
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes_received"] == BUDGET, summary
    assert set(summary["rejected_by_reason"]) <= {"duplicate"}  # resent after the restart: dropped, counted
    streams = summary["actors"]
    assert sum(s["received"] for s in streams.values()) == BUDGET and len(streams) == 2
    for arm in ("arm0", "arm1"):  # every episode an actor finished: stored once, or still held when the budget
        session = re.search(rf"\[{arm}/actor_node\] .*actor '{arm}' session ([0-9a-f]+)", text).group(1)
        finished, not_needed = map(int, re.search(  # filled and counted "not needed" by the actor
            rf"\[{arm}/actor_node\] .*stopping after (\d+) episodes \((\d+) unacknowledged", text).groups())
        stored = streams[f"{arm}/{session}"]
        assert stored["received"] + not_needed == finished, (stored, finished, not_needed)
        assert len(set(stored["seqs"])) == stored["received"] and max(stored["seqs"]) < finished
    assert _episodes(progress) == list(range(1, BUDGET + 1))  # progress.csv neither duplicated nor truncated
