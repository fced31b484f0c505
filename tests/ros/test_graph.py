"""The node graph as real processes on real DDS: sim + actor + learner account for every episode,
weights reach the actor and change its actions; the actor survives a silent sim and bad input; `kuka_rl
launch` collects a scripted burn-in before the graph starts."""

import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point32, PolygonStamped, PoseStamped
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Float32MultiArray, Header, UInt8MultiArray

from kuka_rl.checkpoint import load_checkpoint
from kuka_rl.config import load_config
from kuka_rl.envs import KukaGraspEnv
from kuka_rl.envs.objects import resolve_object_ids
from kuka_rl.ros import contract, qos
from kuka_rl.ros.messages import (
    EpisodeLayout,
    cloud_to_msg,
    episode_from_msg,
    ns_to_stamp,
    pose_msg,
    stamp_to_ns,
    status_from_msg,
    status_msg,
    weights_msg,
)
from kuka_rl.task import feature_names
from kuka_rl.training.common import episode_seed
from tests.ros.graph import REPO, Graph, new_domain_id, ros_env


def write_config(directory: Path, episodes: int, hidden=(400, 300), sim_timeout_s: float = 5.0,
                 sim: dict | None = None, **learner) -> Path:
    """A tiny DDPG + PER run (the policy keeps the report's [400, 300]: a ~0.5 MB weights message);
    ``sim``: more sim_node keys."""
    params = {"method": "ddpg_per", "agent": "ddpg", "agent_params": {"hidden_sizes": list(hidden)},
              "episodes": episodes, "batch_size": 16, "buffer_capacity": 2000, "warmup_steps": 16,
              "updates_per_step": 1.0, "replay": "per", "checkpoint_every": 1000, "tensorboard": False, **learner}
    data = {"sim_node": {"ros__parameters": {"objects": "default", **(sim or {})}},
            "actor_node": {"ros__parameters": {"explore": True, "sim_timeout_s": sim_timeout_s}},
            "learner_node": {"ros__parameters": params}}
    path = directory / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _values(msgs: list) -> list[dict]:
    return [status_from_msg(m, "actor") for m in msgs]


def test_every_episode_sent_is_received_once_and_weights_change_the_actions(tmp_path):
    episodes, arms = 12, ("arm0", "arm1")
    config = write_config(tmp_path, episodes)
    out = tmp_path / "run"
    with Graph() as g, g.client() as c:  # the client listens before the nodes start: it hears every status
        status = {arm: c.collect(DiagnosticArray, f"/{arm}/actor_status", qos.STATUS) for arm in arms}
        learner = g.start("learner_node.learner_node", params_file=config,
                          params={"config": str(config), "out": str(out), "weights_every": 5})
        actors = {}
        for i, arm in enumerate(arms):  # two sim/actor pairs, each in its own namespace (Ape-X shape)
            g.start("sim_node.sim_node", namespace=f"/{arm}", params_file=config,
                    params={"config": str(config), "seed": i, "publish_clock": i == 0})
            actors[arm] = g.start("actor_node.actor_node", namespace=f"/{arm}", params_file=config,
                                  params={"config": str(config), "status_period_s": 0.2})
        assert c.spin_until(lambda: not learner.alive() and all(  # and each actor's last status
            any(v["state"] == "finished" for v in _values(status[arm])) for arm in arms), 90), (
            {arm: [v["state"] for v in _values(status[arm])][-4:] for arm in arms},
            [a.log()[-1500:] for a in actors.values()])
        assert learner.wait(timeout=5) == 0
        for actor in actors.values():  # the learner's done acks ended them
            assert actor.wait(timeout=30) == 0, actor.log()[-2000:]
        # weights can reach an actor after its "finished" status (it loads them then): its last status, sent
        # as it exits, shows them; the client reads what is queued for it
        c.spin_until(lambda: all(any(int(v["weights_version"]) >= 1 for v in _values(status[arm]))
                                 for arm in arms), 30)

        summary = json.loads((out / "summary.json").read_text())
        assert summary["episodes_received"] == episodes and summary["episodes_rejected"] == 0
        assert summary["updates"] > 0 and summary["weights_version"] >= 1
        assert (out / "checkpoint" / "checkpoint.json").exists() and (out / "progress.csv").exists()
        assert len(summary["actors"]) == len(arms)  # one episode stream per actor process
        for arm in arms:
            log = actors[arm].log()
            sent = [int(s) for s in re.findall(r"episode sent: seq=(\d+)", log)]
            assert sent == list(range(len(sent)))  # each episode sent once, in order: nothing needed a resend
            finished, not_needed = map(int, re.search(
                r"stopping after (\d+) episodes \((\d+) unacknowledged", log).groups())
            session = re.search(r"session ([0-9a-f]+)", log).group(1)
            stored = summary["actors"][f"{arm}/{session}"]
            assert stored["seqs"] == list(range(stored["received"])) and stored["missing"] == 0
            assert stored["received"] + not_needed == finished  # stored once, or not needed by the budget

            # weights arrived (a ~0.5 MB message, default Fast DDS transports) and changed the policy
            sizes = [int(s) for s in re.findall(r"weights version \d+ received \((\d+) bytes\)", actors[arm].log())]
            assert sizes and min(sizes) > 450_000
            values = _values(status[arm])  # probe: the greedy action at a fixed observation
            before = {v["initial_probe_action"] for v in values} | {
                v["probe_action"] for v in values if v["weights_version"] == "0"}
            after = {v["probe_action"] for v in values if int(v["weights_version"]) >= 1}
            assert len(before) == 1 and after and not after & before
            assert all(v["weights_rejected"] == "0" for v in values)


def test_actor_rejects_bad_input_times_out_on_a_silent_sim_and_resumes(tmp_path):
    config = write_config(tmp_path, episodes=100, hidden=(16, 16), sim_timeout_s=1.0)
    ns = "/arm1"
    with Graph() as g:
        actor = g.start("actor_node.actor_node", namespace=ns, params_file=config,
                        params={"config": str(config), "status_period_s": 0.2})
        with g.client() as c:
            status = c.collect(DiagnosticArray, f"{ns}/actor_status", qos.STATUS)
            assert c.spin_until(lambda: status, 30), actor.log()
            stamp = c.node.get_clock().now().to_msg()
            pubs = {
                "gripper": c.node.create_publisher(PoseStamped, f"{ns}/gripper_pose", qos.STATE),
                "object": c.node.create_publisher(PoseStamped, f"{ns}/object_pose", qos.STATE),
                "status": c.node.create_publisher(DiagnosticArray, f"{ns}/episode_status", qos.STATE),
                "joints": c.node.create_publisher(JointState, f"{ns}/joint_states", qos.STATE),
                "weights": c.node.create_publisher(UInt8MultiArray, "/policy_weights", qos.LATCHED),
            }
            assert c.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 10)
            pubs["gripper"].publish(pose_msg((float("nan"), 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), stamp))
            pubs["object"].publish(pose_msg((0.5, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), stamp))
            bad_frame = pose_msg((0.5, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), stamp)
            bad_frame.header.frame_id = "camera"
            pubs["object"].publish(bad_frame)
            pubs["status"].publish(status_msg("episode", {"step": 1}, stamp))
            joints = JointState(name=["a", "b"], position=[0.0])
            pubs["joints"].publish(joints)
            pubs["weights"].publish(weights_msg(b"not safetensors", 1))

            want = {"gripper_pose:non_finite": 1, "object_pose:frame": 1, "episode_status:layout": 1,
                    "joint_states:length": 1, "/policy_weights:safetensors": 1}

            def last():
                return _values(status)[-1]

            assert c.spin_until(lambda: json.loads(last()["messages_rejected"]) == want, 10), last()
            assert c.spin_until(lambda: int(last()["sim_timeouts"]) >= 1, 10), last()  # no sim yet
            assert actor.alive() and last()["weights_version"] == "0"

            sim = g.start("sim_node.sim_node", namespace=ns, params_file=config, params={"config": str(config)})
            assert c.spin_until(lambda: int(last()["next_seq"]) >= 1, 40), actor.log()[-2000:]
            timeouts = int(last()["sim_timeouts"])
            sim.kill()  # the sim dies mid-run: the actor times out, keeps retrying
            assert c.spin_until(lambda: int(last()["sim_timeouts"]) > timeouts, 10), last()
            done = int(last()["next_seq"])
            g.start("sim_node.sim_node", namespace=ns, params_file=config, params={"config": str(config)})
            assert c.spin_until(lambda: int(last()["next_seq"]) > done, 40), actor.log()[-2000:]
            assert actor.alive()
        assert "retrying the reset" in actor.log()


HOSTILE_NS = 1_000_000_000  # stamp of the malformed polygons the test sends: no answer carries it


def _hostile_polygon(points, frame=contract.WORLD_FRAME, z: float = 0.0) -> PolygonStamped:
    """A polygon stamped ``HOSTILE_NS`` with ``points`` as they are (the builders would refuse or fix some)."""
    msg = PolygonStamped()
    msg.header.stamp, msg.header.frame_id = ns_to_stamp(HOSTILE_NS), frame
    msg.polygon.points = [Point32(x=float(x), y=float(y), z=z) for x, y in points]
    return msg


def _malformed_footprints() -> dict[str, PolygonStamped]:
    """One malformed ``object_footprint`` per reason actor_node must count it under."""
    square = np.array([[0.5, 0.0], [0.6, 0.0], [0.6, 0.1], [0.5, 0.1]], dtype=np.float32)
    return {"frame": _hostile_polygon(square, "camera"), "size": _hostile_polygon(square[:3]),
            "non_finite": _hostile_polygon(np.where(np.eye(4, 2, dtype=bool), np.nan, square)),
            "shape": _hostile_polygon(square[[0, 2, 1, 3]]), "range": _hostile_polygon(square * 20.0),
            "oversize": _hostile_polygon(np.tile(square, (100, 1))),
            "range_z": _hostile_polygon(square, z=10 * contract.MAX_TOP_Z_M)}  # counted as "range" too


def _malformed_silhouettes() -> dict[str, PolygonStamped]:
    """One malformed ``object_silhouette`` per reason actor_node must count it under."""
    triangle = np.array([[0.5, 0.0], [0.6, 0.0], [0.55, 0.1]], dtype=np.float32)
    return {"frame": _hostile_polygon(triangle, "camera"), "size": _hostile_polygon(triangle[:0]),
            "non_finite": _hostile_polygon(np.where(np.eye(3, 2, dtype=bool), np.nan, triangle)),
            "range": _hostile_polygon(triangle * 20.0), "oversize": _hostile_polygon(np.tile(triangle, (200, 1)))}


def _malformed_clouds() -> dict[str, PointCloud2]:
    """One malformed ``object_cloud`` per reason actor_node must count it under."""
    def cloud(points, **fields) -> PointCloud2:
        msg = cloud_to_msg(np.asarray(points, dtype=np.float32), ns_to_stamp(HOSTILE_NS))
        for name, value in fields.items():
            setattr(msg, name, value)
        return msg

    points = [[0.5, 0.0, -0.15], [0.55, 0.02, -0.16]]
    return {"frame": cloud(points, header=Header(stamp=ns_to_stamp(HOSTILE_NS), frame_id="camera")),
            "layout": cloud(points, is_bigendian=True), "size": cloud(points, width=3),
            "non_finite": cloud([[0.5, 0.0, np.nan]]), "range": cloud([[0.5, 0.0, 0.0], [0.5, 0.0, 5.0]]),
            "oversize": cloud(np.zeros((6000, 3)))}


def test_the_footprint_crosses_the_graph_bit_for_bit_and_malformed_ones_are_counted(tmp_path):
    """With sim_node.include_object_footprint (and include_object_silhouette, include_object_height,
    include_object_heightmap) the sim answers every reset and command with a footprint (at the object's height), a
    silhouette and a cloud stamped like the other answers, and the episodes the actor composes from the messages are
    the in-process env's, bit for bit (replayed here with the same seeds and actions); malformed footprints,
    silhouettes and clouds are rejected by reason and the actor goes on."""
    episodes, ns, seed = 3, "/arm3", 5
    config = write_config(tmp_path, episodes=100, hidden=(16, 16), sim_timeout_s=30.0,
                          sim={"include_object_footprint": True, "include_object_silhouette": True,
                               "include_object_height": True, "include_object_heightmap": True})
    names = feature_names(False, True, True, True, True)
    with Graph() as g, g.client() as c:
        status = c.collect(DiagnosticArray, f"{ns}/actor_status", qos.STATUS)
        # deep histories (reliable, volatile, keep_last 1000): a test process descheduled on a loaded machine
        # must not lose answers from a 10-deep queue
        answers = c.collect(DiagnosticArray, f"{ns}/episode_status", qos.EPISODES)
        footprints = c.collect(PolygonStamped, f"{ns}/{contract.OBJECT_FOOTPRINT}", qos.EPISODES)
        silhouettes = c.collect(PolygonStamped, f"{ns}/{contract.OBJECT_SILHOUETTE}", qos.EPISODES)
        clouds = c.collect(PointCloud2, f"{ns}/{contract.OBJECT_CLOUD}", qos.EPISODES)
        sent = c.collect(Float32MultiArray, contract.EPISODES, qos.EPISODES)
        sim = g.start("sim_node.sim_node", namespace=ns, params_file=config,
                      params={"config": str(config), "seed": seed})
        # hear the sim before the actor starts: every answer of the run reaches this client
        assert c.spin_until(lambda: c.node.count_publishers(f"{ns}/{contract.OBJECT_FOOTPRINT}") > 0
                            and c.node.count_publishers(f"{ns}/{contract.OBJECT_SILHOUETTE}") > 0
                            and c.node.count_publishers(f"{ns}/{contract.OBJECT_CLOUD}") > 0
                            and c.node.count_publishers(f"{ns}/episode_status") > 0, 60), sim.log()
        hostile = c.node.create_publisher(PolygonStamped, f"{ns}/{contract.OBJECT_FOOTPRINT}", qos.STATE)
        hostile_silhouette = c.node.create_publisher(PolygonStamped, f"{ns}/{contract.OBJECT_SILHOUETTE}", qos.STATE)
        hostile_cloud = c.node.create_publisher(PointCloud2, f"{ns}/{contract.OBJECT_CLOUD}", qos.STATE)
        actor = g.start("actor_node.actor_node", namespace=ns, params_file=config,
                        params={"config": str(config), "episodes": episodes, "status_period_s": 0.2})
        # matched by this client's collector and the actor's subscription
        assert c.spin_until(lambda: hostile.get_subscription_count() >= 2
                            and hostile_silhouette.get_subscription_count() >= 2
                            and hostile_cloud.get_subscription_count() >= 2, 60), actor.log()
        for msg in _malformed_footprints().values():
            hostile.publish(msg)
        for msg in _malformed_silhouettes().values():
            hostile_silhouette.publish(msg)
        for msg in _malformed_clouds().values():
            hostile_cloud.publish(msg)

        def last() -> dict:
            return _values(status)[-1] if status else {}

        assert c.spin_until(lambda: last().get("state") == "finished", 120), (last(), actor.log()[-2000:])
        want = {f"{contract.OBJECT_FOOTPRINT}:{reason}": 1 for reason in _malformed_footprints() if reason != "range_z"}
        want[f"{contract.OBJECT_FOOTPRINT}:range"] = 2  # the rectangle too large, the height out of range
        want |= {f"{contract.OBJECT_SILHOUETTE}:{reason}": 1 for reason in _malformed_silhouettes()}
        want |= {f"{contract.OBJECT_CLOUD}:{reason}": 1 for reason in _malformed_clouds()}
        assert c.spin_until(lambda: json.loads(last()["messages_rejected"]) == want, 10), last()
        assert last()["sim_timeouts"] == "0" and last()["episodes_dropped"] == "0"  # seq k = the sim's reset k
        assert c.spin_until(lambda: len({m.layout.dim[0].label for m in sent}) >= episodes, 10)
        assert sim.alive() and actor.alive()

    # one footprint, one silhouette and one cloud per answer, stamped like it
    values = status_from_msg(answers[-1], contract.EPISODE_STATUS_NAME)
    for shapes in (footprints, silhouettes, clouds):
        real = [stamp_to_ns(m.header.stamp) for m in shapes if stamp_to_ns(m.header.stamp) != HOSTILE_NS]
        assert sorted(real) == sorted(stamp_to_ns(m.header.stamp) for m in answers) and len(set(real)) == len(real)
        assert len(real) == int(values["resets"]) + int(values["commands_accepted"])

    # the actor's episodes are the in-process env's, bit for bit
    s = load_config(config).sim
    layout = EpisodeLayout(len(names), 3)
    received = {}
    for msg in sent:
        episode = episode_from_msg(msg, layout, set(resolve_object_ids(s.objects)), feature_names=names)
        received[episode.seq] = episode
    assert sorted(received) == list(range(episodes))
    env = KukaGraspEnv(height_hack=s.height_hack, action_type="continuous", objects=s.objects,
                       num_objects=s.num_objects, include_object_footprint=True, include_object_silhouette=True,
                       include_object_height=True, include_object_heightmap=True, physics=s.physics)
    try:
        for seq, episode in sorted(received.items()):
            obs, info = env.reset(seed=episode_seed(seed, seq))
            assert np.array_equal(obs, episode.obs[0]) and info["object_id"] == episode.object_id
            for t, action in enumerate(episode.action):
                obs, reward, terminated, truncated, _ = env.step(action.astype(np.float32))
                assert np.array_equal(obs, episode.next_obs[t]), (seq, t)
                assert reward == episode.reward[t] and float(terminated) == episode.done[t]
            assert terminated or truncated
    finally:
        env.close()


def _launch(config: Path, out: Path, *flags: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "kuka_rl.cli", "launch", str(config), "--out", str(out), *flags],
                          env=ros_env(new_domain_id()), cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True, timeout=300)


def test_launch_collects_the_scripted_burn_in_before_the_graph_and_the_learner_starts_from_it(tmp_path):
    config = write_config(tmp_path, episodes=2, hidden=(16, 16), burn_in_scripted=True, burn_in_transitions=20,
                          warmup_steps=0)
    out = tmp_path / "run"
    launch = _launch(config, out)
    assert launch.returncode == 0, launch.stdout[-4000:]
    assert "scripted burn-in: 20 transitions" in launch.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes_received"] == 2 and summary["buffer_size"] == 20 + summary["env_steps"]
    saved = yaml.safe_load((out / "config.yaml").read_text())["learner_node"]["ros__parameters"]
    assert saved["burn_in_file"] == str(out / "burn_in.safetensors") and saved["burn_in_scripted"] is False

    again = _launch(config, out)  # the same --out again: refused, nothing touched
    assert again.returncode == 2 and "already holds a run" in again.stdout
    resumed = _launch(config, out, "--resume", "--episodes", "4")
    assert resumed.returncode == 0, resumed.stdout[-4000:]
    assert "scripted burn-in" not in resumed.stdout and "resumed at episode 2" in resumed.stdout
    assert load_checkpoint(out / "checkpoint").counters["episode"] == 4
    rows = (out / "progress.csv").read_text().splitlines()[1:]
    assert [int(row.split(",")[0]) for row in rows] == [1, 2, 3, 4]  # continued, none twice, none dropped


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_a_stopped_learner_checkpoints_what_it_accepted(tmp_path, stop_signal):
    config = write_config(tmp_path, episodes=10_000, hidden=(16, 16), checkpoint_every=100_000)
    out = tmp_path / "run"
    with Graph() as g:
        learner = g.start("learner_node.learner_node", params_file=config,
                          params={"config": str(config), "out": str(out)})
        g.start("sim_node.sim_node", namespace="/arm0", params_file=config, params={"config": str(config)})
        actor = g.start("actor_node.actor_node", namespace="/arm0", params_file=config,
                        params={"config": str(config)})
        actor.wait_for_log(r"episode sent: seq=2\b", timeout=120)
        learner.proc.send_signal(stop_signal)
        assert learner.wait(timeout=60) == 0, learner.log()[-3000:]
        stopped = re.search(r"stopped at episode (\d+): checkpoint (\S+)", learner.log())
        assert stopped, learner.log()[-3000:]
    episodes = int(stopped.group(1))
    assert episodes >= 1 and load_checkpoint(out / "checkpoint").counters["episode"] == episodes
    rows = (out / "progress.csv").read_text().splitlines()[1:]
    assert len(rows) == episodes  # every accepted episode's row, and the checkpoint holds them all


def test_paced_actors_wait_for_each_new_policy_and_the_learner_sends_one_when_caught_up(tmp_path):
    """episodes_per_weights 1 with weights_every far beyond the run: only the learner's caught-up versions
    let the actor go on, so finishing the budget shows both halves; then the learner's done acks stop it."""
    config = write_config(tmp_path, episodes=6, hidden=(16, 16), updates_per_step=2.0)
    data = yaml.safe_load(config.read_text())
    data["actor_node"]["ros__parameters"]["episodes_per_weights"] = 1
    config.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    with Graph() as g, g.client() as c:  # listening before the nodes start
        status = c.collect(DiagnosticArray, "/arm0/actor_status", qos.STATUS)
        learner = g.start("learner_node.learner_node", params_file=config,
                          params={"config": str(config), "out": str(out), "weights_every": 100_000})
        g.start("sim_node.sim_node", namespace="/arm0", params_file=config, params={"config": str(config)})
        actor = g.start("actor_node.actor_node", namespace="/arm0", params_file=config,
                        params={"config": str(config), "status_period_s": 0.05})
        assert c.spin_until(lambda: not learner.alive() and any(
            v["state"] == "finished" for v in _values(status)), 120), learner.log()[-3000:]
        assert learner.wait(timeout=5) == 0
        assert actor.wait(timeout=30) == 0, actor.log()[-2000:]  # told by the learner's done acks
        assert "the learner has its episodes: stopping" in actor.log()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes_received"] == 6 and summary["episodes_rejected"] == 0
    assert summary["weights_version"] >= 3  # no version from weights_every: each one came when it caught up
    loaded = [(int(v["next_seq"]), int(v["weights_version"])) for v in _values(status) if v["weights_version"] != "0"]
    assert loaded, "the actor never loaded the learner's weights"
    # the actor followed the caught-up versions: each episode after the first weights needed a newer one (under
    # load the first weights can come late, after random warm-up episodes, so count from where they came)
    first_seq, first_version = loaded[0]
    assert loaded[-1][1] >= first_version + (6 - first_seq - 1)
    lead = loaded[0][0] - loaded[0][1]  # episodes ahead of the version count when the first weights came
    assert max(seq - version for seq, version in loaded) <= lead + 1  # at most one episode per version after
