"""The defences of issue 11 piece by piece, without processes: run keys and HMAC tags, the upper bound
on stamps, clipped log text, finite weights, the learner's bounded stream state, the actor's choice of
learner session, the launcher's private network and pair restarts. tests/ros/test_hostile_inputs.py
runs the attacks against real graphs."""

from __future__ import annotations

import io
import re
import stat
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from kuka_rl.devtools import launch
from kuka_rl.devtools.supervise import Launcher, ProcessSpec
from kuka_rl.envs import DEFAULT_OBJECT_IDS
from kuka_rl.ros import auth
from kuka_rl.ros.contract import EXIT_STALLED
from kuka_rl.ros.messages import (
    EPISODES_TAG_DOMAIN,
    EpisodeLayout,
    MessageRejected,
    Weights,
    check_policy,
    check_stamp,
    clip,
    episode_from_msg,
    episode_msg,
    parse_weights,
    sign,
    weights_msg,
)
from kuka_rl.ros.streams import MAX_SEQ_RANGES, EpisodeStreams, SeqRanges
from kuka_rl.ros.weights import WeightsFollower
from tests.ros.test_learner_node import _episode

REPO = Path(__file__).resolve().parents[2]
PROC = [sys.executable, str(Path(__file__).resolve().parent / "fixtures" / "proc.py")]
LAYOUT = EpisodeLayout(8, 3)
KEY = b"k" * 64


def decode(msg, key=None):
    return episode_from_msg(msg, LAYOUT, frozenset(DEFAULT_OBJECT_IDS), run_key=key)


# ------------------------------------------------------------------------------------------ run keys, tags


def test_the_launcher_makes_a_private_key_and_refuses_one_others_can_read(tmp_path):
    path = auth.make_run_key(tmp_path / "keys" / "run.key")
    assert stat.S_IMODE(path.stat().st_mode) == 0o600 and len(auth.read_run_key(path)) == 64
    with pytest.raises(FileExistsError):
        auth.make_run_key(path)  # never overwrites
    readable = tmp_path / "shared.key"
    readable.write_text("x" * 64)
    readable.chmod(0o644)
    with pytest.raises(auth.RunKeyError, match="mode 0644: others can read it"):
        auth.read_run_key(readable)
    short = tmp_path / "short.key"
    short.write_text("abc")
    short.chmod(0o600)
    with pytest.raises(auth.RunKeyError, match="at least 32"):
        auth.read_run_key(short)
    with pytest.raises(auth.RunKeyError, match="cannot be read"):
        auth.read_run_key(tmp_path / "missing.key")
    assert launch.prepare_run_key(path)[0] == path
    made, line = launch.prepare_run_key(tmp_path / "new.key")
    assert made.exists() and "made (mode 0600)" in line


def test_tags_are_checked_before_anything_else_and_bind_every_byte():
    episode = _episode(3)
    assert decode(episode_msg(episode, KEY), KEY).seq == 3
    reasons = {}
    untagged = episode_msg(episode)
    tampered = episode_msg(episode, KEY)
    tampered.data[0] += 0.001
    relabelled = episode_msg(episode, KEY)
    relabelled.layout.dim[0].label = relabelled.layout.dim[0].label.replace("seq=3", "seq=4")
    other_key = episode_msg(episode, b"o" * 64)
    garbage = sign(episode_msg(episode), KEY, EPISODES_TAG_DOMAIN)
    garbage.layout.dim[0].label = "not even the layout"  # the tag fails first, not the label
    for name, msg, key in [("untagged", untagged, KEY), ("tampered", tampered, KEY), ("relabelled", relabelled, KEY),
                           ("other_key", other_key, KEY), ("garbage", garbage, KEY),
                           ("keyless", episode_msg(episode, KEY), None)]:
        with pytest.raises(MessageRejected) as error:
            decode(msg, key)
        reasons[name] = error.value.reason
        assert error.value.episode_key is None  # a message that fails its tag settles no seq of anyone's
    assert reasons == {"untagged": "untagged", "tampered": "bad_tag", "relabelled": "bad_tag",
                       "other_key": "bad_tag", "garbage": "bad_tag", "keyless": "unexpected_tag"}
    wrong_object = _episode(5)
    wrong_object.object_id = 10**6
    with pytest.raises(MessageRejected) as error:  # tagged and labelled, refused for what it holds
        decode(episode_msg(wrong_object, KEY), KEY)
    assert (error.value.reason, error.value.episode_key) == ("unknown_object", (wrong_object.stream, 5))

    payload = b"\x00" * 100
    weights = parse_weights(weights_msg(payload, 7, "ab12", 99, KEY), KEY)
    assert weights == Weights(7, "ab12", 99, payload)
    as_weights = episode_msg(episode, KEY)  # an episode's tag never passes as weights' (domain separation)
    with pytest.raises(MessageRejected, match="untagged"):
        parse_weights(weights_msg(payload, 7, "ab12", 99), KEY)
    forged = weights_msg(payload, 7, "ab12", 99)
    forged.layout.dim = [*forged.layout.dim, as_weights.layout.dim[-1]]
    with pytest.raises(MessageRejected, match="bad_tag"):
        parse_weights(forged, KEY)
    with pytest.raises(MessageRejected, match="layout"):  # the label without session and stamp
        old = weights_msg(payload, 7)
        old.layout.dim[0].label = "version=999999999999"
        parse_weights(old)


def test_stamps_have_an_upper_bound_and_sender_text_is_clipped():
    now = 1_000 * 10**9
    check_stamp(now + 1_900_000_000, now, 2.0, "ee_cmd")  # inside the tolerance
    with pytest.raises(MessageRejected, match="ee_cmd stamped 1e\\+06 s ahead"):
        check_stamp(now + 10**15, now, 2.0, "ee_cmd")
    text = "x" * 5_000_000
    assert len(clip(text)) < 200 and "5000000 characters" in clip(text)
    assert len(str(MessageRejected("frame", text))) < 500


def test_weights_must_fit_the_agent_and_be_finite():
    want = {"w": (2, 3)}
    check_policy({"w": torch.ones(2, 3)}, want)
    for state, reason in [({"w": torch.full((2, 3), float("nan"))}, "non_finite"),
                          ({"w": torch.full((2, 3), float("inf"))}, "non_finite"),
                          ({"w": torch.ones(2, 3, dtype=torch.int64)}, "non_finite"),
                          ({"w": torch.ones(3, 2)}, "mismatch"), ({"v": torch.ones(2, 3)}, "mismatch")]:
        with pytest.raises(MessageRejected) as error:
            check_policy(state, want)
        assert error.value.reason == reason


# ------------------------------------------------------------------------------------------ learner state


def test_seq_ranges_stay_bounded_and_a_forged_seq_costs_the_real_ones_nothing():
    seqs = SeqRanges()
    for seq in range(5000):
        seqs.add(seq)
    assert seqs.ranges == [[0, 5000]] and 4999 in seqs and 5000 not in seqs
    seqs.add(10**12)  # a forged seq far ahead
    assert 5000 not in seqs and seqs.ranges[-1] == [10**12, 10**12 + 1]
    rng = np.random.default_rng(0)
    scattered = SeqRanges()
    for seq in rng.choice(100_000, 3000, replace=False):
        scattered.add(int(seq))
    assert len(scattered.ranges) == MAX_SEQ_RANGES
    assert SeqRanges(scattered.ranges).ranges == scattered.ranges  # the checkpoint form round-trips
    assert seqs.recent(3) == [4998, 4999, 10**12]


def test_streams_are_capped_and_idle_ones_make_room():
    now = [0.0]
    streams = EpisodeStreams(max_streams=2, idle_s=10.0, clock=lambda: now[0])
    for session in ("a1", "b2"):
        streams.accept(_episode(0, session=session))
    assert streams.admit(_episode(0, session="c3")) == "too_many_streams"
    assert streams.admit(_episode(0, session="a1")) == "duplicate"
    assert streams.admit(_episode(1, session="a1")) is None
    now[0] = 5.0
    streams.accept(_episode(1, session="a1"))
    now[0] = 11.0  # b2 idle for 11 s, a1 for 6 s
    assert streams.admit(_episode(0, session="c3")) is None
    streams.accept(_episode(0, session="c3"))
    assert set(streams.streams) == {"fake0/a1", "fake0/c3"}
    assert streams.counts() == {"live": 2, "retired": 1, "max": 2}
    assert streams.retired == {"streams": 1, "received": 1, "missing": 0}

    # a checkpoint: the old format (every seq listed) and the new one (ranges) restore the same state
    streams.accept(_episode(5, session="c3"))
    restored = EpisodeStreams(streams.summary(), streams.ranges(), streams.retired, max_streams=2)
    old_format = EpisodeStreams(streams.summary(with_seqs=True), max_streams=2)
    for copy in (restored, old_format):
        assert copy.summary(with_seqs=True) == streams.summary(with_seqs=True)
        assert copy.admit(_episode(5, session="c3")) == "duplicate" and copy.missing == streams.missing == 4



def test_a_refused_seq_is_settled_once_and_never_missing():
    streams = EpisodeStreams(max_streams=2)
    streams.accept(_episode(0, session="a1"))
    assert streams.refuse("fake0/a1", 1) is None  # refused for its content: seen, not received, not missing
    assert streams.refuse("fake0/a1", 1) == "duplicate" and streams.admit(_episode(1, session="a1")) == "duplicate"
    streams.accept(_episode(2, session="a1"))
    assert streams.summary()["fake0/a1"] == {"received": 2, "next_seq": 3, "missing": 0}
    assert streams.ranges()["fake0/a1"] == [[0, 3]]  # what the acks tell the actor: seq 1 is not resent
    assert streams.refuse("fake0/b2", 0) is None and streams.refuse("fake0/c3", 0) == "too_many_streams"
    assert set(streams.streams) == {"fake0/a1", "fake0/b2"}

# ------------------------------------------------------------------------------------------ actor's weights


def test_the_actor_follows_one_learner_session_and_a_restarted_learner_takes_over_once_it_is_quiet():
    now = [100.0]
    follower = WeightsFollower(session_timeout_s=30.0, clock=lambda: now[0])

    def w(version, session="aaaa", stamp=0):
        return Weights(version, session, stamp, b"")

    assert follower.verdict(w(3, stamp=10)) == "adopt"
    follower.take(w(3, stamp=10))
    assert follower.verdict(w(3, stamp=10)) == "duplicate"  # the latched re-delivery
    assert follower.verdict(w(999_999_999_999, "beef", stamp=11)) == "other_session"  # a forged session
    assert follower.verdict(w(4, stamp=9)) == "stale"
    assert follower.verdict(w(2, stamp=12)) == "version_regressed"
    assert follower.verdict(w(3, stamp=12)) == "alive"
    now[0] = 125.0
    follower.take(w(3, stamp=12))  # the learner's refresh keeps its session
    now[0] = 150.0
    assert follower.verdict(w(1, "cccc", stamp=20)) == "other_session"  # 25 s quiet: not yet
    assert follower.verdict(w(5, stamp=21)) == "load"
    now[0] = 156.0  # 31 s quiet: the old learner is gone, its successor (a new session) is followed
    assert follower.verdict(w(1, "cccc", stamp=22)) == "adopt"
    follower.take(w(1, "cccc", stamp=22))
    assert (follower.session, follower.version) == ("cccc", 1)


# ------------------------------------------------------------------------------------------ launcher


def test_the_launch_network_is_private_by_default_on_a_non_zero_domain():
    env, lines = launch.graph_network("localhost", {}, pick=lambda: 57)
    assert env == {"ROS_DOMAIN_ID": "57", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": ""}
    assert "picked at random, ROS_DOMAIN_ID was unset" in lines[0]
    assert lines[-1].endswith("ROS_DOMAIN_ID=57 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST kuka_rl topic list")
    assert launch.graph_network("localhost", {"ROS_DOMAIN_ID": "0"}, pick=lambda: 9)[0]["ROS_DOMAIN_ID"] == "9"
    env, _ = launch.graph_network("localhost", {"ROS_DOMAIN_ID": "23", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert env["ROS_DOMAIN_ID"] == "23" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    picked = {int(launch.graph_network("localhost", {})[0]["ROS_DOMAIN_ID"]) for _ in range(50)}
    assert picked <= set(launch.PICKED_DOMAINS) and len(picked) > 1
    env, lines = launch.graph_network("subnet", {"ROS_DOMAIN_ID": "23", "ROS_STATIC_PEERS": "10.0.0.2"})
    assert env == {"ROS_DOMAIN_ID": "23", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}  # the user's peers stay
    assert "any host that joins domain 23 can command the arms" in lines[0]
    for bad, message in [({"ROS_DOMAIN_ID": "x"}, "integer"), ({"ROS_DOMAIN_ID": "300"}, "integer 0..232")]:
        with pytest.raises(ValueError, match=message):
            launch.graph_network("localhost", bad)
    with pytest.raises(ValueError, match="--discovery must be one of localhost, subnet"):
        launch.graph_network("wan", {})

    assert "joins ROS_DOMAIN_ID 0 with discovery over the whole subnet" in launch.exposure_warning({})
    exposed = {"ROS_DOMAIN_ID": "0", "ROS_AUTOMATIC_DISCOVERY_RANGE": "subnet"}
    assert "command the arm" in launch.exposure_warning(exposed)
    assert launch.exposure_warning({"ROS_DOMAIN_ID": "5"}) is None
    assert launch.exposure_warning({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}) is None


def test_every_launched_process_gets_the_network_and_the_pairs_restart_together(tmp_path):
    env = {"ROS_DOMAIN_ID": "57", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    specs = launch.graph_specs("/tmp/p.yaml", actors=2, env=env, run_key_file=tmp_path / "k")
    assert all(s.env == env for s in specs)
    with_key = [s.name for s in specs if f"run_key_file:={tmp_path / 'k'}" in s.argv]
    assert with_key == ["learner_node", "arm0/actor_node", "arm1/actor_node"]
    actor, sim = specs[2], specs[1]
    assert (actor.group, actor.restart_group_on, sim.group, sim.restart_group_on) == ("arm0", (EXIT_STALLED,),
                                                                                    "arm0", ())
    assert "exit_on_stall:=true" in actor.argv


def test_launch_prints_the_private_network_and_refuses_a_readable_key(tmp_path, monkeypatch, capsys):
    from kuka_rl.cli import main as cli_main

    monkeypatch.chdir(REPO)
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    assert cli_main(["launch", "config/ddpg.yaml", "--dry-run", "--out", str(tmp_path / "run"),
                     "--run-key", str(tmp_path / "run.key")]) == 0
    err = capsys.readouterr().err
    domain = int(re.search(r"private graph: ROS_DOMAIN_ID=(\d+) \(picked at random", err).group(1))
    assert domain in launch.PICKED_DOMAINS
    assert f"ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST kuka_rl topic list" in err
    assert "would be made" in err and not (tmp_path / "run.key").exists()  # a dry run writes nothing
    readable = tmp_path / "readable.key"
    readable.write_text("x" * 64)
    readable.chmod(0o644)
    with pytest.raises(SystemExit) as excinfo:
        cli_main(["launch", "config/ddpg.yaml", "--dry-run", "--run-key", str(readable)])
    assert excinfo.value.code == 2 and "chmod 600" in capsys.readouterr().err


def test_kuka_rl_run_warns_on_domain_0_over_the_subnet(monkeypatch, capsys):
    import types

    fake = types.ModuleType("fake_node")
    fake.main = lambda: 0
    monkeypatch.setitem(sys.modules, "fake_node", fake)
    monkeypatch.setitem(launch.NODES, "sim_node", "fake_node")
    monkeypatch.setattr(sys, "argv", ["kuka_rl"])
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    assert launch.run_node("sim_node", []) == 0
    assert "kuka_rl run: warning: this node joins ROS_DOMAIN_ID 0" in capsys.readouterr().err
    monkeypatch.setenv("ROS_DOMAIN_ID", "12")
    assert launch.run_node("sim_node", []) == 0
    assert capsys.readouterr().err == ""


def test_an_actor_exiting_stalled_takes_its_sim_down_and_both_respawn(tmp_path):
    starts = {name: tmp_path / f"{name}.txt" for name in ("sim0", "actor0", "sim1")}
    specs = [
        # ends the run once the actor has stalled twice and the sim has been restarted for each, however slow
        ProcessSpec("learner_node", PROC + ["--after-starts", str(starts["actor0"]), "2",
                                            "--after-listed", str(starts["sim0"]), "3"], required=True),
        # ignores SIGINT, as a SIGSTOPped sim would: the launcher must escalate to SIGKILL
        ProcessSpec("arm0/sim_node", PROC + ["--sleep", "-1", "--ignore-sigint", "--starts", str(starts["sim0"])],
                    respawn=True, respawn_delay=0.05, group="arm0"),
        # each actor start waits for its sim's start to be on record: a stall that kills a sim still starting
        # (slow under load) would leave that start unlisted and the count short
        ProcessSpec("arm0/actor_node", PROC + ["--sleep", "0.5", "--exit", str(EXIT_STALLED), "--starts",
                                               str(starts["actor0"]), "--after-as-many", str(starts["sim0"])],
                    respawn=True, respawn_delay=0.05, max_restarts=1, group="arm0",
                    restart_group_on=(EXIT_STALLED,)),
        ProcessSpec("arm1/sim_node", PROC + ["--sleep", "-1", "--starts", str(starts["sim1"])], respawn=True,
                    group="arm1"),
    ]
    out = io.StringIO()
    assert Launcher(specs, out=out, sigint_timeout=0.3, sigterm_timeout=1.0).run() == 0
    text = out.getvalue()
    assert "arm0/actor_node exited with code 75: restarting arm0/sim_node too (group arm0)" in text
    count = {name: len(path.read_text().split()) for name, path in starts.items()}
    assert count["actor0"] == 2 and count["sim0"] == 3, (count, text)  # each stalled exit restarts the sim
    assert count["sim1"] == 1  # the other pair is left alone
