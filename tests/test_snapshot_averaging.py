"""bench/snapshot_averaging.py: the averaged policy carries the mean of the snapshots' weights, and it is
scored on validation scenes like a selection candidate."""


import pytest
import torch

from kuka_rl.checkpoint import load_policy
from kuka_rl.cli import main
from tests.bench_scripts import TINY_RUN_SETS, load_bench

averaging = load_bench("snapshot_averaging")


def test_the_average_of_two_snapshots_is_their_mean_and_it_is_scored(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--config", "config/td3.yaml", "--episodes", "3", "--out", str(run), *TINY_RUN_SETS]) == 0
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
    assert averaging.main([str(run), "--last", "2", "--episodes", "2", "--end", "2", "--save", str(tmp_path)]) == 0
    assert "last  2 (policy-0000001..policy-0000002): " in capsys.readouterr().out
    _, saved = load_policy(tmp_path / "average_1_2.json")  # the average of snapshots 1 and 2, playable
    first, second = (load_policy(p)[1].policy_state_dict() for p in snapshots[:2])
    for key, value in saved.policy_state_dict().items():
        torch.testing.assert_close(value, (first[key] + second[key]) / 2)
    assert main(["evaluate", "--checkpoint", str(tmp_path / "average_1_2.json"), "--episodes", "1"]) == 0
    with pytest.raises(SystemExit):
        averaging.main([str(run), "--end", "7"])  # no snapshot of that episode
