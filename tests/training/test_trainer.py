"""The trainer end to end on tiny settings: every method trains, resumes, and writes its logs."""

import csv

import numpy as np
import pytest
import torch

from kuka_rl.checkpoint import load_checkpoint
from kuka_rl.config import METHODS, load_config, method_config_path
from kuka_rl.replay import PrioritizedReplayBuffer
from kuka_rl.training import CSV_COLUMNS, Trainer, train
from kuka_rl.training.common import save_burn_in, wilson_interval

torch.set_num_threads(1)

TINY = {
    "learner_node.batch_size": 4,
    "learner_node.warmup_steps": 3,
    "learner_node.buffer_capacity": 500,
    "learner_node.checkpoint_every": 1,
    "learner_node.ger_min_successes": 2,
    "learner_node.ger_refit_every": 1,
    "learner_node.tensorboard": False,
    "learner_node.agent_params.hidden_sizes": [8],
    "learner_node.burn_in_transitions": 20,  # the recipe collects a scripted burn-in first
}


def tiny(method, **extra):
    return load_config(method_config_path(method), {**TINY, **extra})


def _rows(run):
    """progress.csv without wall_s (each run's own clock; checked non-decreasing here)."""
    with (run / "progress.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    walls = [float(r.pop("wall_s")) for r in rows]
    assert walls == sorted(walls) and all(w >= 0 for w in walls)
    return rows


@pytest.mark.parametrize("method", list(METHODS))
def test_each_method_trains_one_episode(method, tmp_path):
    result = train(tiny(method), tmp_path, episodes=1, progress=False)
    assert result.episodes == 1 and result.env_steps >= 1
    rows = _rows(tmp_path)
    assert len(rows) == 1 and (*rows[0], "wall_s") == CSV_COLUMNS
    assert load_checkpoint(tmp_path / "checkpoint").counters["episode"] == 1
    assert (tmp_path / "config.yaml").is_file()


def test_learning_updates_and_per_priorities(tmp_path):
    config = tiny("ddpg_per", **{"learner_node.tensorboard": True, "learner_node.updates_per_step": 2.0})
    trainer = Trainer(config, tmp_path, progress=False)
    try:
        result = trainer.train(2)
        # episode 1 fills the buffer (transitions are stored at the episode's end); episode 2 learns at 2 per step
        assert result.updates == 2 * int(_rows(tmp_path)[1]["steps"]) and trainer.learner.updates == result.updates
        assert isinstance(trainer.learner.buffer, PrioritizedReplayBuffer)
        assert np.any(trainer.learner.buffer.priorities != 1.0)  # refreshed from TD errors
        assert _rows(tmp_path)[-1]["critic_loss"] != ""
        assert any((tmp_path / "tb").iterdir())
    finally:
        trainer.close()


def test_resume_continues_counters_and_buffer(tmp_path):
    first = train(tiny("ddpg_per_ger"), tmp_path, episodes=2, progress=False)
    size_before = load_checkpoint(tmp_path).meta["buffer_meta"]["size"]
    trainer = Trainer(tiny("ddpg_per_ger"), tmp_path, resume=True, progress=False)
    try:
        learner = trainer.learner
        assert learner.episode == 2 and learner.env_steps == first.env_steps and learner.updates == first.updates
        assert len(trainer.learner.buffer) == size_before
        second = trainer.train(1)
    finally:
        trainer.close()
    assert second.episodes == 3 and second.env_steps > first.env_steps
    assert [int(r["episode"]) for r in _rows(tmp_path)] == [1, 2, 3]
    assert load_checkpoint(tmp_path).counters["episode"] == 3
    # exact: 2 + resume + 1 episodes log the same as 3 episodes straight (RNGs, buffer, agent restored)
    train(tiny("ddpg_per_ger"), tmp_path / "straight", episodes=3, progress=False)
    assert _rows(tmp_path / "straight") == _rows(tmp_path)


def test_a_resume_may_lower_the_learning_rates_and_noise_and_nothing_else(tmp_path):
    train(tiny("td3"), tmp_path, episodes=2, progress=False)
    saved = load_checkpoint(tmp_path)
    lower = {"learner_node.agent_params.actor_lr": 1e-4, "learner_node.agent_params.critic_lr": 2e-4,
             "learner_node.agent_params.noise_sigma": 0.05, "learner_node.agent_params.actor_smoothing": 0.03,
             "learner_node.agent_params.hidden_sizes": [8]}
    trainer = Trainer(tiny("td3"), tmp_path, resume=True, progress=False, resume_overrides=lower)
    try:
        agent = trainer.learner.agent
        assert [g["lr"] for g in agent.actor_opt.param_groups] == [1e-4]
        assert [g["lr"] for g in agent.critic_opt.param_groups] == [2e-4] and agent.config.noise_sigma == 0.05
        assert agent.config.actor_smoothing == 0.03
        state = agent.state_dict()  # the checkpoint's networks, Adam moments, counters and RNGs, untouched
        assert state.keys() == saved.agent_state.keys()
        assert all(torch.equal(state[k], saved.agent_state[k]) for k in state)
        assert trainer.train(1).episodes == 3
    finally:
        trainer.close()
    after = load_checkpoint(tmp_path)  # the run records what it went on with
    assert (after.meta["agent_hparams"]["actor_lr"], after.meta["agent_hparams"]["noise_sigma"]) == (1e-4, 0.05)
    assert after.config["learner_node"]["ros__parameters"]["agent_params"]["critic_lr"] == 2e-4
    for key, value in (("learner_node.n_step", 2), ("learner_node.agent_params.hidden_sizes", [16]),
                       ("sim_node.objects", "mix")):
        with pytest.raises(ValueError, match=f"keeps '{key}'.*may change only"):
            Trainer(tiny("td3"), tmp_path, resume=True, progress=False, resume_overrides={key: value})
    with pytest.raises(ValueError, match="learner_node.no_such_key"):  # the schema names an unknown key
        Trainer(tiny("td3"), tmp_path, resume=True, progress=False, resume_overrides={"learner_node.no_such_key": 1})
    with pytest.raises(ValueError, match="noise_sigma"):  # and a bad value of a key a resume may change
        Trainer(tiny("td3"), tmp_path, resume=True, progress=False,
                resume_overrides={"learner_node.agent_params.noise_sigma": -1.0})


def test_a_resume_may_grow_the_replay_buffer_before_it_is_full_and_trains_as_if_it_had_been_that_large(tmp_path):
    train(tiny("td3"), tmp_path / "grown", episodes=2, progress=False)
    grow = {"learner_node.buffer_capacity": 1000}
    train(tiny("td3"), tmp_path / "grown", episodes=1, resume=True, progress=False, resume_overrides=grow)
    train(tiny("td3", **grow), tmp_path / "straight", episodes=3, progress=False)
    assert _rows(tmp_path / "grown") == _rows(tmp_path / "straight")
    assert load_checkpoint(tmp_path / "grown").config["learner_node"]["ros__parameters"]["buffer_capacity"] == 1000
    saved = (tmp_path / "grown" / "config.yaml").read_bytes()
    with pytest.raises(ValueError, match="saved capacity 1000 != buffer's 100"):  # never shrinks
        Trainer(tiny("td3"), tmp_path / "grown", resume=True, progress=False,
                resume_overrides={"learner_node.buffer_capacity": 100})
    assert (tmp_path / "grown" / "config.yaml").read_bytes() == saved  # a refused resume leaves the run's config


def test_resume_without_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="does not exist|missing"):
        Trainer(tiny("ddpg"), tmp_path / "none", resume=True, progress=False)


def _fake_rewarded(trainer, n=6):
    rng = np.random.default_rng(0)
    d = trainer.learner.layout.obs_dim
    cols = trainer.learner.layout.goal_cols
    next_obs = rng.normal(0, 0.02, (n, d)).astype(np.float32)
    batch = {"obs": rng.normal(0, 0.02, (n, d)).astype(np.float32),
             "action": rng.uniform(-1, 1, (n, 3)).astype(np.float32), "reward": np.ones(n, np.float32),
             "next_obs": next_obs, "done": np.ones(n, np.float32), "object_id": np.full(n, 3),
             "extrinsic": np.zeros(n, np.float32)}
    trainer.learner.buffer.add_batch(batch)
    return next_obs[:, cols]


@pytest.mark.parametrize("method", ["ddpg_per_ger", "ddpg_per_ger_potential"])
def test_prior_ger_fits_from_first_successes_and_relabels_buffer(method, tmp_path):
    trainer = Trainer(tiny(method), tmp_path, progress=False)
    try:
        trainer.train(1)
        assert trainer.learner.ger.pooled is None and np.all(trainer.learner.buffer.as_dict()["extrinsic"] == 0)
        trainer.learner.success_log = [(3, [0.01, -0.01]), (3, [0.0, 0.02]), (4, [-0.01, 0.0])]
        trainer.learner._maybe_fit_ger()
        assert trainer.learner.ger.pooled is not None and trainer.learner.ger.params_for(3) is not None
        assert np.any(trainer.learner.buffer.as_dict()["extrinsic"] != 0)
        trainer.train(1)
        assert _rows(tmp_path)[-1]["extrinsic_reward"] != "0.0"
    finally:
        trainer.close()


def test_from_scratch_ger_refits_from_buffer(tmp_path):
    trainer = Trainer(tiny("ddpg_per_ger_scratch"), tmp_path, progress=False)
    try:
        trainer.train(1)
        assert trainer.learner.ger.pooled is None
        trainer.learner.scratch_burn_in = False  # the periodic refit, after the burn-in (tested below)
        _fake_rewarded(trainer)
        trainer.learner.episode += 1
        trainer.learner._maybe_fit_ger()
        assert trainer.learner.ger.last_fit_episode == trainer.learner.episode and trainer.learner.ger.counts == {3: 6}
        ext = trainer.learner.buffer.as_dict()["extrinsic"]
        assert np.all(ext[-6:] > 0) and np.all(ext <= 1.0)
    finally:
        trainer.close()


def test_from_scratch_burns_in_until_every_object_has_a_success(tmp_path):
    trainer = Trainer(tiny("ddpg_per_ger_scratch"), tmp_path, progress=False)
    try:
        trainer.train(2)
        assert trainer.learner.scratch_burn_in and trainer.learner.updates == 0  # random actions, no learning yet
        _fake_rewarded(trainer)
        trainer.learner.success_log = [(o, [0.0, 0.0]) for o in trainer.env.object_ids[:-1]]
        trainer.learner._maybe_fit_ger()
        assert trainer.learner.scratch_burn_in and trainer.learner.ger.pooled is None  # one object still missing
        trainer.learner.success_log.append((trainer.env.object_ids[-1], [0.0, 0.0]))
        trainer.learner._maybe_fit_ger()
        assert not trainer.learner.scratch_burn_in and trainer.learner.ger.pooled is not None
        trainer.train(1)
        assert trainer.learner.updates > 0
    finally:
        trainer.close()


def test_from_scratch_burn_in_stops_at_its_cap(tmp_path):
    config = tiny("ddpg_per_ger_scratch", **{"learner_node.ger_burn_in_max_episodes": 1})
    trainer = Trainer(config, tmp_path, progress=False)
    try:
        trainer.train(1)
        assert not trainer.learner.scratch_burn_in
    finally:
        trainer.close()


def _burn_in_file(tmp_path, config):
    from kuka_rl.task import feature_names

    names = feature_names(config.sim.include_object_yaw)
    rng = np.random.default_rng(1)
    n = 12
    data = {"obs": rng.normal(0, 0.02, (n, len(names))).astype(np.float32),
            "action": rng.uniform(-1, 1, (n, 3)).astype(np.float32),
            "reward": (np.arange(n) % 3 == 0).astype(np.float32),
            "next_obs": rng.normal(0, 0.02, (n, len(names))).astype(np.float32),
            "done": (np.arange(n) % 3 == 0).astype(np.float32), "object_id": np.full(n, 5)}
    path = tmp_path / "burn_in.safetensors"
    save_burn_in(path, data, {"feature_names": list(names), "action_type": "continuous", "height_hack": True})
    return path, data


def test_burn_in_file_seeds_buffer_and_ger(tmp_path):
    path, data = _burn_in_file(tmp_path, tiny("ddpg_per_ger"))
    config = tiny("ddpg_per_ger", **{"learner_node.burn_in_file": str(path), "learner_node.burn_in_transitions": 10})
    trainer = Trainer(config, tmp_path / "run", progress=False)
    try:
        assert len(trainer.learner.buffer) == 10
        assert trainer.learner.ger.pooled is not None  # fitted from the burn-in successes
        stored = trainer.learner.buffer.as_dict()
        expected = np.clip(stored["reward"] + stored["extrinsic"], 0.01, 2.0)  # priority = reward (+ R_g)
        np.testing.assert_allclose(trainer.learner.buffer.priorities, expected, rtol=1e-6)
    finally:
        trainer.close()
    potential = tiny("ddpg_per_ger_potential", **{"learner_node.burn_in_file": str(path)})
    trainer = Trainer(potential, tmp_path / "run_potential", progress=False)
    try:
        assert len(trainer.learner.buffer) == 12 and np.all(trainer.learner.buffer.priorities >= 0.01)
    finally:
        trainer.close()
    bad = tiny("ddpg_per_ger_yaw", **{"learner_node.burn_in_file": str(path)})
    with pytest.raises(ValueError, match="burn_in_file"):
        Trainer(bad, tmp_path / "run2", progress=False)


def test_wilson_interval():
    lo, hi = wilson_interval(7, 10)
    assert lo == pytest.approx(0.3968, abs=1e-3) and hi == pytest.approx(0.8922, abs=1e-3)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_ger_parameters_are_written_beside_the_checkpoint(tmp_path):
    import json

    trainer = Trainer(tiny("ddpg_per_ger"), tmp_path, progress=False)
    try:
        trainer.learner.success_log = [(3, [0.01, -0.01]), (3, [0.0, 0.02]), (4, [-0.01, 0.0])]
        trainer.learner._maybe_fit_ger()
        trainer.save()
        saved = json.loads((tmp_path / "ger.json").read_text())
        assert saved == json.loads(json.dumps(trainer.learner.ger.state_dict()))
    finally:
        trainer.close()


def test_torch_threads_come_from_the_config(tmp_path):
    trainer = Trainer(tiny("ddpg", **{"learner_node.torch_threads": 2}), tmp_path, progress=False)
    try:
        assert torch.get_num_threads() == 2
    finally:
        trainer.close()
        torch.set_num_threads(1)


def test_a_mirroring_run_burns_in_each_transition_and_its_mirror_image(tmp_path):
    from kuka_rl.task import mirror_features

    path, data = _burn_in_file(tmp_path, tiny("td3"))
    config = tiny("td3", **{"learner_node.burn_in_file": str(path), "learner_node.burn_in_transitions": 10,
                            "learner_node.mirror_transitions": True})
    trainer = Trainer(config, tmp_path / "run", progress=False)
    try:
        stored = trainer.learner.buffer.as_dict()
        assert len(trainer.learner.buffer) == 20
        np.testing.assert_array_equal(stored["obs"][10:], mirror_features(data["obs"][:10],
                                                                          trainer.learner.layout.feature_names))
        np.testing.assert_array_equal(stored["reward"][10:], data["reward"][:10])
    finally:
        trainer.close()
