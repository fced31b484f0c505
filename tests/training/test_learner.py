"""The Learner: one run state for the in-process trainer and learner_node.

The cross-path test feeds the episodes a Trainer produced to a real LearnerNode (as /episodes
messages through its subscription callback) and compares what the two shells stored and logged.
"""

import csv

import numpy as np
import pytest
import torch

from kuka_rl.config import load_config, method_config_path
from kuka_rl.envs.scripted import scripted_action
from kuka_rl.training import Trainer
from kuka_rl.training.episode import Episode, make_episode
from kuka_rl.training.learner import Learner, ResumeError

torch.set_num_threads(1)

SETTINGS = {
    "learner_node.batch_size": 4, "learner_node.warmup_steps": 0, "learner_node.buffer_capacity": 500,
    "learner_node.checkpoint_every": 3, "learner_node.ger_min_successes": 2, "learner_node.tensorboard": False,
    "learner_node.agent_params.hidden_sizes": [8], "learner_node.episodes": 1000,
}


def _config(path, **extra):
    return load_config(method_config_path("ddpg_per_ger"), {**SETTINGS, **extra})


def _rows(run):
    with (run / "progress.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _fake_episode(rng, object_id=1, success=False, t=3) -> Episode:
    steps = []
    for i in range(t):
        obs, next_obs = rng.normal(size=8).astype(np.float32), rng.normal(size=8).astype(np.float32)
        steps.append((obs, rng.uniform(-1, 1, 3).astype(np.float32), float(success and i == t - 1), next_obs,
                      i == t - 1))
    return make_episode(steps, object_id, ("gripper_x", "gripper_y", "gripper_z", "gripper_yaw", "object_dx",
                                           "object_dy", "object_dz", "steps_left"))


def test_add_episode_counts_logs_and_fits_the_ger(tmp_path):
    learner = Learner(_config(tmp_path), tmp_path)
    rng = np.random.default_rng(0)
    rows = [learner.add_episode(_fake_episode(rng, success=s)) for s in (False, True, True)]
    assert [r["episode"] for r in rows] == [1, 2, 3] and [r["success"] for r in rows] == [0, 1, 1]
    assert learner.ger.pooled is not None  # ger_min_successes = 2 reached at episode 3
    assert rows[2]["extrinsic_reward"] != 0.0 and len(learner.buffer) == 9
    assert [int(r["episode"]) for r in _rows(tmp_path)] == [1, 2, 3]
    assert (tmp_path / "checkpoint" / "checkpoint.json").exists() and (tmp_path / "ger.json").exists()  # every 3
    learner.close()


def test_updates_are_owed_per_step_and_paid_once_learning_starts(tmp_path):
    learner = Learner(_config(tmp_path, **{"learner_node.updates_per_step": 0.5}), tmp_path)
    learner.record_steps(3)
    assert learner.updates_owed() == 1 and learner.train() == 0  # buffer below batch_size: budget spent, no step
    rng = np.random.default_rng(1)
    learner.add_episode(_fake_episode(rng, t=5))
    learner.record_steps(4)
    assert learner.updates_owed() == 2 and learner.train(max_updates=1) == 1 and learner.updates_owed() == 1
    assert learner.train() == 1 and learner.updates == 2 and learner.updates_owed() == 0
    row = learner.add_episode(_fake_episode(rng))
    assert row["critic_loss"] != "" and row["updates"] == 2  # the losses since the last episode
    learner.close()


def test_resume_restores_state_and_trims_the_progress_log(tmp_path):
    learner = Learner(_config(tmp_path), tmp_path)
    rng = np.random.default_rng(2)
    for _ in range(4):  # checkpoint at episode 3; episode 4 is after it
        learner.add_episode(_fake_episode(rng))
    learner.close()
    resumed = Learner(_config(tmp_path), tmp_path, resume=True)
    assert resumed.episode == 3 and len(resumed.buffer) == 9
    assert [int(r["episode"]) for r in _rows(tmp_path)] == [1, 2, 3]  # never duplicated
    resumed.add_episode(_fake_episode(rng))
    rows = _rows(tmp_path)
    assert [int(r["episode"]) for r in rows] == [1, 2, 3, 4]
    assert float(rows[3]["wall_s"]) >= float(rows[2]["wall_s"]) > 0  # the clock goes on across the resume
    resumed.close()
    with pytest.raises(ResumeError, match="does not fit"):
        Learner(_config(tmp_path, **{"sim_node.include_object_yaw": True}), tmp_path, resume=True)
    with pytest.raises(ResumeError, match="cannot resume"):
        Learner(_config(tmp_path), tmp_path / "empty", resume=True)
    with pytest.raises(ResumeError, match="input_shift differs"):  # the actors would build another input transform
        Learner(_config(tmp_path, **{"learner_node.normalize_features": True}), tmp_path, resume=True)
    before = (tmp_path / "progress.csv").read_bytes()
    with pytest.raises(ResumeError, match=r"already holds a run \(checkpoint, progress.csv\)"):  # learner_node's
        Learner(_config(tmp_path), tmp_path, only_new_runs=True)
    assert (tmp_path / "progress.csv").read_bytes() == before  # untouched


def test_trainer_and_learner_node_store_and_log_the_same_episodes(tmp_path, monkeypatch):
    """Same episodes in, same buffer, GER fit, counters and progress rows out (no updates: they run on a
    thread in the node, so their timing differs by design)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from kuka_rl.ros.messages import episode_msg
    from learner_node.learner_node import LearnerNode
    from tests.ros.graph import new_domain_id

    overrides = {"learner_node.updates_per_step": 0.0}
    trainer = Trainer(_config(tmp_path, **overrides), tmp_path / "trainer", progress=False)
    episodes: list[Episode] = []
    add = trainer.learner.add_episode
    monkeypatch.setattr(trainer.learner, "add_episode", lambda ep: (episodes.append(ep), add(ep))[1])
    monkeypatch.setattr(trainer.learner, "act", lambda obs: scripted_action(obs, True))  # successes for the GER
    trainer.train(8)
    trainer.close()
    assert sum(ep.success for ep in episodes) >= 2, "the scripted policy should grasp at least twice in 8 episodes"

    config_file = tmp_path / "run.yaml"
    _config(tmp_path, **overrides).save(config_file)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init(domain_id=new_domain_id(), signal_handler_options=SignalHandlerOptions.NO,
               args=["x", "--ros-args", "-p", f"config:={config_file}", "-p", f"out:={tmp_path / 'node'}"])
    try:
        node = LearnerNode()
        for seq, ep in enumerate(episodes):
            ep.actor_id, ep.seq, ep.session = "arm0", seq, "ab"
            node._on_episode(episode_msg(ep))  # the subscription callback: decode, validate, store
        node_learner = node.learner
        trained = Trainer(_config(tmp_path, **overrides), tmp_path / "trainer", resume=True, progress=False).learner
        assert node_learner.episode == trained.episode == len(episodes)
        assert node_learner.env_steps == trained.env_steps == sum(len(ep) for ep in episodes)
        assert node_learner.updates == trained.updates == 0
        mine, theirs = trained.buffer.as_dict(), node_learner.buffer.as_dict()
        assert mine.keys() == theirs.keys()
        for key in mine:
            np.testing.assert_array_equal(mine[key], theirs[key], err_msg=key)
        np.testing.assert_array_equal(trained.buffer.priorities, node_learner.buffer.priorities)
        assert trained.ger.state_dict() == node_learner.ger.state_dict() and trained.ger.pooled is not None
        def timeless(run):  # wall_s is each run's own clock
            rows = _rows(run)
            assert all(float(r.pop("wall_s")) >= 0 for r in rows)
            return rows

        assert timeless(tmp_path / "trainer") == timeless(tmp_path / "node")
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_learner_node_counts_failing_gradient_steps_and_stops_after_too_many(tmp_path, monkeypatch):
    """The training thread never dies silently: a failing batch is dropped and counted in the metrics;
    MAX_TRAINING_ERRORS in a row stop the node with exit code 1."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    import learner_node.learner_node as node_module
    from tests.ros.graph import new_domain_id

    config_file = tmp_path / "run.yaml"
    _config(tmp_path).save(config_file)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setattr(node_module, "MAX_TRAINING_ERRORS", 3)
    rclpy.init(domain_id=new_domain_id(), signal_handler_options=SignalHandlerOptions.NO,
               args=["x", "--ros-args", "-p", f"config:={config_file}", "-p", f"out:={tmp_path / 'node'}"])
    try:
        node = node_module.LearnerNode()
        node.stop.set()  # drive the steps by hand
        node.thread.join(timeout=10)
        calls = []

        def failing(max_updates=None):
            calls.append(max_updates)
            if len(calls) in (1, 3, 4, 5):
                raise ValueError("TD errors contain NaN or inf")
            return 1

        monkeypatch.setattr(node.learner, "train", failing)
        assert node._train_step() is False and node.metrics()["training_errors"] == 1 and not node.finished
        assert node._train_step() is True and node.consecutive_errors == 0
        for _ in range(3):
            node._train_step()
        assert node.metrics()["training_errors"] == 4 and node.finished and node.exit_code == 1
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_n_step_learner_stores_n_step_returns(tmp_path):
    config = load_config(method_config_path("td3"), {**SETTINGS, "learner_node.n_step": 3})
    learner = Learner(config, tmp_path)
    assert learner.agent.config.gamma == pytest.approx(learner.gamma ** 3)
    learner.add_episode(_fake_episode(np.random.default_rng(3), success=True, t=4))
    stored = learner.buffer.as_dict()
    np.testing.assert_allclose(stored["reward"], [0.0, learner.gamma ** 2, learner.gamma, 1.0], rtol=1e-6)
    np.testing.assert_array_equal(stored["done"], [0, 1, 1, 1])
    learner.close()


def test_learner_node_pays_every_owed_update_before_it_finishes(tmp_path, monkeypatch):
    """The budget ends intake, not training: the node finishes once the accepted episodes' updates are paid,
    so a graph run makes as many gradient steps as the in-process trainer on the same episodes."""
    import threading
    import time

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from kuka_rl.ros.messages import episode_msg
    from learner_node.learner_node import LearnerNode
    from tests.ros.graph import new_domain_id

    config_file = tmp_path / "run.yaml"
    _config(tmp_path, **{"learner_node.episodes": 3, "learner_node.updates_per_step": 4.0}).save(config_file)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init(domain_id=new_domain_id(), signal_handler_options=SignalHandlerOptions.NO,
               args=["x", "--ros-args", "-p", f"config:={config_file}", "-p", f"out:={tmp_path / 'node'}"])
    try:
        node = LearnerNode()
        node.stop.set()  # no training while the budget comes in
        node.thread.join(timeout=10)
        rng = np.random.default_rng(4)
        for seq in range(4):  # the 4th arrives after the budget: not taken
            ep = _plausible_episode(rng)
            ep.actor_id, ep.seq, ep.session = "arm0", seq, "ab"
            node._on_episode(episode_msg(ep))
        assert node.budget_in and node.learner.episode == 3 and node.learner.updates_owed() == 36
        assert not node.done()  # owed updates: not finished
        node.stop.clear()
        node.thread = threading.Thread(target=node._train_loop, daemon=True)
        node.thread.start()
        deadline = time.monotonic() + 60
        while not node.done() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert node.finished and node.learner.updates == 36 and node.learner.updates_owed() == 0
        assert (tmp_path / "node" / "summary.json").exists()
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def _plausible_episode(rng, t=3) -> Episode:
    """Features inside the task's bounds (what learner_node's validation accepts)."""
    names = ("gripper_x", "gripper_y", "gripper_z", "gripper_yaw", "object_dx", "object_dy", "object_dz", "steps_left")
    steps = [(rng.uniform(0, 0.1, 8).astype(np.float32), rng.uniform(-1, 1, 3).astype(np.float32), 0.0,
              rng.uniform(0, 0.1, 8).astype(np.float32), i == t - 1) for i in range(t)]
    return make_episode(steps, 1, names)


def test_a_learner_alone_refuses_a_scripted_burn_in_it_cannot_collect(tmp_path):
    config = load_config(method_config_path("td3"), {"learner_node.burn_in_scripted": True})
    with pytest.raises(ValueError, match="kuka_rl burn-in --scripted"):
        Learner(config, tmp_path / "run")


def test_a_mirroring_learner_stores_each_transition_and_then_its_mirror_image(tmp_path):
    from kuka_rl.task import mirror_continuous_actions, mirror_features

    config = load_config(method_config_path("td3"), {**SETTINGS, "learner_node.n_step": 3,
                                                      "learner_node.mirror_transitions": True})
    learner = Learner(config, tmp_path)
    episode = _fake_episode(np.random.default_rng(3), success=True, t=4)
    learner.add_episode(episode)
    stored = learner.buffer.as_dict()
    names = learner.layout.feature_names
    assert len(learner.buffer) == 8
    np.testing.assert_array_equal(stored["obs"][:4], episode.obs)  # the episode's own n-step transitions first
    for key in ("obs", "next_obs"):
        np.testing.assert_array_equal(stored[key][4:], mirror_features(stored[key][:4], names))
    np.testing.assert_array_equal(stored["action"][4:], mirror_continuous_actions(stored["action"][:4]))
    for key in ("reward", "done", "object_id"):
        np.testing.assert_array_equal(stored[key][4:], stored[key][:4])
    learner.close()
    plain = Learner(load_config(method_config_path("td3"), {**SETTINGS, "learner_node.n_step": 3}), tmp_path / "plain")
    plain.add_episode(episode)
    assert len(plain.buffer) == 4
    plain.close()
