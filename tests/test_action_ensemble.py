"""bench/action_ensemble.py: the ensemble acts with the mean of its members' greedy actions, plays the
evaluation scenes, and refuses members it cannot average."""

from pathlib import Path

import numpy as np
import pytest
import torch

from kuka_rl.cli import main
from kuka_rl.training.evaluate import EvalResult, greedy_policy, load_acting_policy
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
    assert act(obs).dtype == np.float32  # as the agents act: the env steps in the action's dtype
    np.testing.assert_allclose(act(obs), (first + second) / 2, rtol=1e-6)
    _, alone_act, _ = ensemble.ensemble_policy(members[:1])
    assert np.array_equal(alone_act(obs), alone[0](obs))  # one member plays exactly as `kuka_rl evaluate`

    capsys.readouterr()  # the training's own output
    assert ensemble.main([*members, "--split", "default", "--episodes", "2", "--each"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "2 policies, 2 exact-physics evaluation episodes on the 'default' objects, seed 0"
    assert [line.split(":")[0] for line in out[1:]] == [f"alone {members[0]}", f"alone {members[1]}",
                                                        "members' misses", "average of 2"]


def test_discrete_members_and_a_single_policy_are_refused(tmp_path):
    ddqn = _snapshots(tmp_path, "config/ddqn.yaml")
    with pytest.raises(ValueError, match="continuous actors"):
        ensemble.ensemble_policy(ddqn)
    with pytest.raises(SystemExit):
        ensemble.main(ddqn)
    with pytest.raises(SystemExit):
        ensemble.main(ddqn[:1])


def test_the_critics_pick_one_members_action_and_the_misses_overlap_is_counted(tmp_path, capsys):
    members = _snapshots(tmp_path, "config/td3.yaml")
    run = str(Path(members[0]).parents[1])  # the training run: its checkpoint holds the twin critic
    loaded = [load_acting_policy(p) for p in members]
    critics = ensemble.load_critics([run], loaded[0][0])
    _, act, _ = ensemble._critics_pick(loaded, critics)
    rng = np.random.default_rng(1)
    for _ in range(10):
        obs = rng.uniform(-0.2, 0.2, size=len(ensemble.sim_feature_names(loaded[0][0])))
        proposals = [np.asarray(greedy_policy(c, a)(obs), dtype=np.float64) for c, a, _ in loaded]
        x = torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1)
        with torch.no_grad():
            scores = [float(torch.minimum(*critics[0](x, torch.as_tensor(a, dtype=torch.float32).reshape(1, -1))))
                      for a in proposals]
        np.testing.assert_allclose(np.asarray(act(obs), dtype=np.float64), proposals[int(np.argmax(scores))],
                                   atol=1e-6)

    capsys.readouterr()
    assert ensemble.main([*members, "--episodes", "2", "--each", "--medoid", "--critics", run]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[3].startswith("members' misses: ") and out[3].endswith("by all 2")
    assert [line.split(":")[0] for line in out[4:]] == ["average of 2", "medoid of 2", "critics' pick of 2 (1 critics)"]
    with pytest.raises(SystemExit):  # an exported policy has no critic
        ensemble.main([*members, "--critics", members[0]])


def test_miss_overlap_counts_scenes():
    results = [EvalResult(4, 2, {}, None, [True, False, False, True]),
               EvalResult(4, 3, {}, None, [True, True, False, True]),
               EvalResult(4, 2, {}, None, [False, True, False, True])]
    assert ensemble.miss_overlap(results) == ("members' misses: 3 scenes missed by any, 1 by at least half, "
                                              "1 by all 3")


def test_the_medoid_is_the_member_action_nearest_the_others():
    actions = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [1.0, 1.0, 1.0]], dtype=np.float32)
    np.testing.assert_array_equal(ensemble.medoid_action(actions), actions[1])  # the mean, 0.37, is no member's
    np.testing.assert_array_equal(ensemble.medoid_action(actions[[2, 0, 1]]), actions[1])
