"""The learner's write-ahead episode log: records, torn tails, and a crash that loses nothing accepted."""

import csv
import os

import numpy as np
import torch

from kuka_rl.config import load_config, method_config_path
from kuka_rl.training.episode import make_episode
from kuka_rl.training.episode_log import EpisodeLog
from kuka_rl.training.learner import EPISODE_LOG, Learner

torch.set_num_threads(1)
NAMES = ("gripper_x", "gripper_y", "gripper_z", "gripper_yaw", "object_dx", "object_dy", "object_dz", "steps_left")
SETTINGS = {
    "learner_node.batch_size": 4, "learner_node.warmup_steps": 0, "learner_node.buffer_capacity": 500,
    "learner_node.checkpoint_every": 4, "learner_node.tensorboard": False,
    "learner_node.agent_params.hidden_sizes": [8], "learner_node.episodes": 1000,
}


def _episode(rng, seq, success=False, t=3):
    steps = [(rng.normal(size=8).astype(np.float32), rng.uniform(-1, 1, 3).astype(np.float32),
              float(success and i == t - 1), rng.normal(size=8).astype(np.float32), i == t - 1) for i in range(t)]
    return make_episode(steps, 1 + seq % 3, NAMES, actor_id="arm0", session="ab", seq=seq)


def _same(a, b):
    return (a.stream, a.seq, a.object_id) == (b.stream, b.seq, b.object_id) and all(
        np.array_equal(getattr(a, f), getattr(b, f)) for f in ("obs", "action", "reward", "next_obs", "done",
                                                               "final_rel"))


def test_records_round_trip_and_a_torn_tail_is_cut_off(tmp_path):
    rng, path = np.random.default_rng(0), tmp_path / "episodes.log"
    episodes = [_episode(rng, seq, success=seq == 1, t=2 + seq) for seq in range(3)]
    log = EpisodeLog(path)
    for i, e in enumerate(episodes):
        log.append(e, index=10 + i)
    log.close()
    records = EpisodeLog(path).records()
    assert [i for i, _ in records] == [10, 11, 12]
    assert all(_same(a, b) for (_, a), b in zip(records, episodes, strict=True))
    with path.open("ab") as f:  # a process killed in the middle of its write
        f.write(path.read_bytes()[:40])
    reopened = EpisodeLog(path)
    assert reopened.torn_bytes == 40 and len(reopened) == 3 and len(reopened.records()) == 3
    reopened.append(episodes[0], index=13)  # appends after the cut: the log stays readable
    assert [i for i, _ in reopened.records()] == [10, 11, 12, 13]
    reopened.clear()
    assert reopened.records() == [] and path.stat().st_size == 0


def _config():
    return load_config(method_config_path("ddpg_per"), SETTINGS)


def _rows(run):
    with (run / "progress.csv").open(newline="") as f:
        return [int(r["episode"]) for r in csv.DictReader(f)]


def test_after_a_crash_resume_replays_every_accepted_episode_once(tmp_path):
    rng = np.random.default_rng(1)
    episodes = [_episode(rng, seq, success=seq % 4 == 0) for seq in range(10)]
    crashed, whole = tmp_path / "crashed", tmp_path / "whole"
    learner = Learner(_config(), crashed, episode_log=True)
    for e in episodes[:7]:  # checkpoint at 4; 5, 6, 7 only in the log
        learner.write_ahead(e)
        learner.accept(e)
    assert len(learner.episode_log) == 3
    del learner  # kill -9: no save, no close
    resumed = Learner(_config(), crashed, resume=True, episode_log=True)
    replayed = resumed.take_replayed()
    assert resumed.episode == 7 and [e.seq for e in replayed] == [4, 5, 6] and resumed.take_replayed() == []
    assert len(EpisodeLog(crashed / EPISODE_LOG).records()) == 3  # still in the log until the next checkpoint
    for e in episodes[7:]:
        resumed.write_ahead(e)
        resumed.accept(e)
    reference = Learner(_config(), whole, episode_log=True)
    for e in episodes:
        reference.write_ahead(e)
        reference.accept(e)
    assert len(resumed.buffer) == len(reference.buffer) == 30 and resumed.env_steps == reference.env_steps
    for key in ("obs", "action", "reward", "next_obs", "done"):
        assert np.array_equal(resumed.buffer.state_dict()[key][:30], reference.buffer.state_dict()[key][:30]), key
    assert _rows(crashed) == _rows(whole) == list(range(1, 11))  # progress.csv: never duplicated nor truncated
    assert len(resumed.episode_log) == 2  # 8 was checkpointed: only 9 and 10 left in the log
    resumed.close()
    reference.close()


def test_a_fresh_learner_empties_an_old_log_and_the_trainer_keeps_none(tmp_path):
    rng = np.random.default_rng(2)
    old = EpisodeLog(tmp_path / EPISODE_LOG)
    old.append(_episode(rng, 0), index=1)
    old.close()
    Learner(_config(), tmp_path, episode_log=True).close()
    assert os.path.getsize(tmp_path / EPISODE_LOG) == 0
    local = Learner(_config(), tmp_path / "local")
    local.write_ahead(_episode(rng, 0))
    local.accept(_episode(rng, 0))
    assert not (tmp_path / "local" / EPISODE_LOG).exists()
    local.close()
