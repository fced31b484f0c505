"""Checkpoints: exact round trip, atomic files, clear errors on missing or corrupt files."""

import json
import shutil

import numpy as np
import pytest
import torch

from kuka_rl.agents import make_agent
from kuka_rl.checkpoint import (
    SHIPPED_POLICY,
    SIDECAR,
    CheckpointError,
    load_checkpoint,
    load_policy,
    restore_agent,
    save_checkpoint,
)
from kuka_rl.replay import PrioritizedReplayBuffer
from kuka_rl.rewards import GaussianExtrinsicReward

torch.set_num_threads(1)


def _agent_and_buffer():
    agent = make_agent("ddpg", obs_dim=4, action_dim=3, seed=1, hidden_sizes=(8,))
    buf = PrioritizedReplayBuffer(50, 4, (3,), seed=2, store_extrinsic=True)
    rng = np.random.default_rng(0)
    n = 20
    buf.add_batch({
        "obs": rng.normal(size=(n, 4)).astype(np.float32),
        "action": rng.uniform(-1, 1, (n, 3)).astype(np.float32),
        "reward": (rng.random(n) > 0.7).astype(np.float32),
        "next_obs": rng.normal(size=(n, 4)).astype(np.float32),
        "done": np.zeros(n, np.float32),
        "object_id": np.arange(n) % 3,
        "extrinsic": rng.random(n).astype(np.float32),
    })
    from kuka_rl.agents import Batch

    b = buf.sample(8)
    agent.update(Batch(b.obs, b.action, b.reward, b.next_obs, b.done))
    return agent, buf


def _save(directory, agent, buf):
    ger = GaussianExtrinsicReward(dim=2)
    ger.fit([1, 1, 1, 2, 2, 2], np.random.default_rng(0).normal(size=(6, 2)), [1] * 6)
    return save_checkpoint(
        directory, agent.state_dict(), config={"learner_node": {"ros__parameters": {"seed": 0}}},
        counters={"episode": 7, "env_steps": 40}, agent_hparams=agent.hparams(), ger=ger.state_dict(),
        rng={"numpy": np.random.default_rng(3).bit_generator.state}, buffer_state=buf.state_dict(),
        buffer_meta={"kind": "per"},
    )


def test_round_trip_is_exact(tmp_path):
    agent, buf = _agent_and_buffer()
    _save(tmp_path, agent, buf)
    ckpt = load_checkpoint(tmp_path)
    assert ckpt.counters == {"episode": 7, "env_steps": 40}
    restored = restore_agent(ckpt)
    for k, v in agent.state_dict().items():
        assert torch.equal(v, restored.state_dict()[k]), k
    obs = np.ones(4, np.float32)
    assert np.array_equal(agent.act(obs, explore=True), restored.act(obs, explore=True))  # RNG restored
    buf2 = PrioritizedReplayBuffer(50, 4, (3,), store_extrinsic=True)
    buf2.load_state_dict(ckpt.buffer_state)
    assert np.array_equal(buf2.priorities, buf.priorities)
    assert np.array_equal(buf2.sample(5).indices, buf.sample(5).indices)
    ger = GaussianExtrinsicReward.from_state_dict(ckpt.meta["ger"])
    assert ger.params_for(1) is not None
    assert load_checkpoint(tmp_path / SIDECAR).meta == ckpt.meta
    assert load_checkpoint(tmp_path, load_buffer=False).buffer_state is None


def test_resave_replaces_files_and_leaves_no_temp_files(tmp_path):
    agent, buf = _agent_and_buffer()
    _save(tmp_path, agent, buf)
    _save(tmp_path, agent, buf)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert len(names) == 3 and SIDECAR in names and not any(n.endswith(".tmp") for n in names)


def test_corrupt_and_missing_files_are_clear_errors(tmp_path):
    agent, buf = _agent_and_buffer()
    _save(tmp_path, agent, buf)
    meta = json.loads((tmp_path / SIDECAR).read_text())
    agent_file = tmp_path / meta["files"]["agent"]["name"]
    data = bytearray(agent_file.read_bytes())
    data[-1] ^= 0xFF
    agent_file.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(tmp_path)
    (tmp_path / meta["files"]["replay"]["name"]).unlink()
    agent_file.unlink()
    with pytest.raises(CheckpointError, match="missing"):
        load_checkpoint(tmp_path)
    (tmp_path / SIDECAR).write_text("{not json")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(tmp_path)
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(CheckpointError, match="missing"):
        load_checkpoint(tmp_path / "empty")


@pytest.mark.parametrize("key, value, message", [
    ("counters", "x", "'counters' must be a mapping"),
    ("counters", {"episode": "ten"}, "'counters' must hold integers"),
    ("files", ["agent.safetensors"], "'files' must be a mapping"),
    ("config", None, "lacks 'config'"),
])
def test_a_hand_edited_checkpoint_sidecar_names_its_bad_key(tmp_path, key, value, message):
    agent, buf = _agent_and_buffer()
    _save(tmp_path, agent, buf)
    meta = json.loads((tmp_path / SIDECAR).read_text())
    (tmp_path / SIDECAR).write_text(json.dumps({**meta, key: value}))
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(tmp_path)


@pytest.mark.parametrize("key, value, message", [
    ("counters", "x", "'counters' must be a mapping"),
    ("file", "x.safetensors", "'file' must be a mapping"),
    ("agent_hparams", [1], "'agent_hparams' must be a mapping"),
])
def test_a_hand_edited_policy_sidecar_names_its_bad_key(tmp_path, key, value, message):
    for suffix in (".json", ".safetensors"):
        shutil.copy(SHIPPED_POLICY.with_suffix(suffix), tmp_path / f"policy{suffix}")
    meta = json.loads((tmp_path / "policy.json").read_text())
    (tmp_path / "policy.json").write_text(json.dumps({**meta, key: value}))
    with pytest.raises(CheckpointError, match=message):
        load_policy(tmp_path / "policy.json")
