"""bench/action_ensemble.py: the ensemble acts with the mean of its members' greedy actions, plays the
evaluation scenes, and refuses members it cannot average."""

from pathlib import Path

import numpy as np
import pytest

from kuka_rl.cli import main
from kuka_rl.training.evaluate import greedy_policy, load_acting_policy
from tests.bench_scripts import TINY_RUN_SETS, load_bench

ensemble = load_bench("action_ensemble")


def _snapshots(tmp_path: Path, config: str) -> list[str]:
    run = tmp_path / Path(config).stem
    assert main(["train", "--config", config, "--episodes", "2", "--out", str(run), *TINY_RUN_SETS]) == 0
    return [str(p) for p in sorted((run / "snapshots").glob("policy-*.json"))]


def test_the_ensemble_acts_with_the_mean_action_and_plays_the_evaluation_scenes(tmp_path, capsys):
    members = _snapshots(tmp_path, "config/td3.yaml")
    assert len(members) == 2
    config, act, _ = ensemble.ensemble_policy(members)
    alone = [greedy_policy(c, a) for c, a, _ in (load_acting_policy(p) for p in members)]
    obs = np.random.default_rng(0).uniform(-0.2, 0.2, size=len(ensemble.sim_feature_names(config)))
    first, second = (np.asarray(f(obs), dtype=np.float64) for f in alone)
    assert not np.allclose(first, second)  # training moved the weights between the snapshots
    np.testing.assert_allclose(act(obs), (first + second) / 2)

    capsys.readouterr()  # the training's own output
    assert ensemble.main([*members, "--split", "default", "--episodes", "2", "--each"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "2 policies, 2 exact-physics evaluation episodes on the 'default' objects, seed 0"
    assert [line.split(":")[0] for line in out[1:]] == [f"alone {members[0]}", f"alone {members[1]}",
                                                        "average of 2"]


def test_discrete_members_and_a_single_policy_are_refused(tmp_path):
    ddqn = _snapshots(tmp_path, "config/ddqn.yaml")
    with pytest.raises(ValueError, match="continuous actors"):
        ensemble.ensemble_policy(ddqn)
    with pytest.raises(SystemExit):
        ensemble.main(ddqn)
    with pytest.raises(SystemExit):
        ensemble.main(ddqn[:1])
