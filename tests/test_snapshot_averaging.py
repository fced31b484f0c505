"""bench/snapshot_averaging.py: the averaged policy carries the mean of the snapshots' weights, and it is
scored on validation scenes like a selection candidate."""

import importlib.util
from pathlib import Path

import pytest
import torch

from kuka_rl.checkpoint import load_policy
from kuka_rl.cli import main

REPO = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("snapshot_averaging", REPO / "bench" / "snapshot_averaging.py")
averaging = importlib.util.module_from_spec(spec)
spec.loader.exec_module(averaging)

SETS = ["--set", "learner_node.batch_size=4", "--set", "learner_node.warmup_steps=3",
        "--set", "learner_node.tensorboard=false", "--set", "learner_node.agent_params.hidden_sizes=[8]",
        "--set", "learner_node.snapshot_every=1", "--set", "sim_node.physics=fast"]


def test_the_average_of_two_snapshots_is_their_mean_and_it_is_scored(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--config", "config/td3.yaml", "--episodes", "3", "--out", str(run), *SETS]) == 0
    snapshots = sorted((run / "snapshots").glob("policy-*.json"))
    assert len(snapshots) == 3
    _, agent = averaging.averaged_agent(snapshots[:2])
    first, second = (load_policy(p)[1].policy_state_dict() for p in snapshots[:2])
    averaged = agent.policy_state_dict()
    assert any(not torch.equal(first[k], second[k]) for k in first)  # training moved the weights
    for key in first:
        torch.testing.assert_close(averaged[key], (first[key] + second[key]) / 2)
    assert averaging.main([str(run), "--last", "1", "2", "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "2 validation episodes on the 'train' objects" in out
    assert "last  1 (policy-0000003): " in out and "last  2 (policy-0000002..policy-0000003): " in out
    with pytest.raises(SystemExit):
        averaging.main([str(run), "--last", "4"])  # more snapshots than the run has
