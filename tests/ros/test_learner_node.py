"""learner_node as a real process: malformed episodes are rejected and counted while it keeps running;
a checkpoint written by ``~/save`` resumes with its counters and per-actor accounting."""

import json

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float32MultiArray
from std_srvs.srv import Trigger

from kuka_rl.envs import DEFAULT_OBJECT_IDS
from kuka_rl.ros import qos
from kuka_rl.ros.messages import Episode, episode_msg, status_from_msg
from tests.ros.graph import Graph
from tests.ros.test_graph import write_config


def _episode(seq: int, object_id: int = DEFAULT_OBJECT_IDS[0], obs_dim: int = 8, session: str = "a1") -> Episode:
    rng = np.random.default_rng(seq)
    t = 4
    done = np.zeros(t, dtype=np.float32)
    done[-1] = 1
    obs, next_obs = (rng.uniform(0.0, 0.1, (t, obs_dim)).astype(np.float32) for _ in range(2))  # plausible
    return Episode(obs=obs, action=rng.uniform(-1, 1, (t, 3)).astype(np.float32), reward=np.zeros(t, dtype=np.float32),
                   next_obs=next_obs, done=done, object_id=object_id, final_rel=next_obs[-1, 4:7].astype(np.float64),
                   actor_id="fake0", seq=seq, session=session)


class _Learner:
    """A publisher to /episodes and the latest /learner/metrics, for one client."""

    def __init__(self, client) -> None:
        self.client = client
        self.pub = client.node.create_publisher(Float32MultiArray, "/episodes", qos.EPISODES)
        self.metrics = client.collect(DiagnosticArray, "/learner/metrics", qos.STATUS)
        assert client.spin_until(lambda: self.pub.get_subscription_count() > 0 and self.metrics, 20)

    def counts(self) -> tuple[int, dict]:
        values = status_from_msg(self.metrics[-1], "learner")
        return int(values["episodes_received"]), json.loads(values["rejected_by_reason"])


def _learner_config(tmp_path, episodes: int) -> tuple:
    config = write_config(tmp_path, episodes=episodes, hidden=(16, 16))
    return config, {"config": str(config), "out": str(tmp_path / "run"), "metrics_period_s": 0.2}


def _start_learner(g: Graph, config, params: dict):
    learner = g.start("learner_node.learner_node", params_file=config, params=params)
    learner.wait_for_log("learner: ", timeout=30)
    return learner


def test_learner_rejects_malformed_episodes_keeps_running_and_resumes(tmp_path):
    config, params = _learner_config(tmp_path, episodes=50)
    with Graph() as g:
        learner = _start_learner(g, config, params)
        with g.client() as c:
            lrn = _Learner(c)
            short = episode_msg(_episode(0))
            short.data = short.data[:-3]
            nan = episode_msg(_episode(1))
            nan.data[2] = float("nan")
            bad_layout = episode_msg(_episode(2))
            bad_layout.layout.dim = bad_layout.layout.dim[:1]
            for msg in (short, nan, bad_layout, episode_msg(_episode(3, object_id=999)),
                        episode_msg(_episode(4, obs_dim=9)), episode_msg(_episode(5)),
                        episode_msg(_episode(5))):  # the last one is a duplicate
                lrn.pub.publish(msg)
            want = {"length": 1, "non_finite": 1, "layout": 1, "unknown_object": 1, "fields": 1, "duplicate": 1}
            assert c.spin_until(lambda: lrn.counts() == (1, want), 60), lrn.counts()
            assert learner.alive()
            save = c.node.create_client(Trigger, "/learner_node/save")
            response = c.call(save, Trigger.Request(), timeout=60)
            assert response.success and response.message.endswith("checkpoint.json")
        assert "episode rejected" in learner.log()
        learner.stop()
        assert learner.proc.returncode == 0

        # resume: counters and per-actor accounting come back, so seq 5 is still a duplicate
        resumed = g.start("learner_node.learner_node", params_file=config, params={**params, "resume": True})
        resumed.wait_for_log("resumed at episode 1", timeout=30)
        with g.client() as c:
            lrn = _Learner(c)
            lrn.pub.publish(episode_msg(_episode(5)))
            lrn.pub.publish(episode_msg(_episode(6)))
            lrn.pub.publish(episode_msg(_episode(0, session="b2")))  # a respawned actor: a new stream
            want["duplicate"] = 2
            assert c.spin_until(lambda: lrn.counts() == (3, want), 60), lrn.counts()


def test_a_learner_resumed_with_its_budget_in_says_done_and_finishes(tmp_path):
    """A learner that crashed after its last episode (while paying its owed updates) and is respawned must
    not wait for episodes the actors, told "done", will never send."""
    config, params = _learner_config(tmp_path, episodes=2)
    with Graph() as g:
        learner = _start_learner(g, config, params)
        with g.client() as c:
            lrn = _Learner(c)
            for seq in range(2):
                lrn.pub.publish(episode_msg(_episode(seq)))
            assert c.spin_until(lambda: not learner.alive(), 60), learner.log()[-2000:]
        assert learner.wait(timeout=5) == 0
        resumed = g.start("learner_node.learner_node", params_file=config, params={**params, "resume": True})
        assert resumed.wait(timeout=60) == 0, resumed.log()[-2000:]  # without an episode: its budget was in
        assert "budget of 2 episodes reached" in resumed.log()
