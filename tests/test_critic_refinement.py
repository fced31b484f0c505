"""bench/critic_refinement.py: the critic's pick is the actor's action or a nearby one it scores higher, the
plain actor and the refinement play the evaluation scenes side by side, and checkpoints without a TD3 critic are
refused."""

from pathlib import Path

import numpy as np
import pytest
import torch

from kuka_rl.cli import main
from kuka_rl.training.evaluate import greedy_policy, load_acting_policy
from tests.bench_scripts import TINY_RUN_SETS, load_bench

refinement = load_bench("critic_refinement")


def _run(tmp_path: Path, config: str) -> Path:
    run = tmp_path / Path(config).stem
    assert main(["train", "--config", config, "--episodes", "2", "--out", str(run), *TINY_RUN_SETS]) == 0
    return run


def _min_q(agent, obs: np.ndarray, action: np.ndarray) -> float:
    q1, q2 = agent.critic(torch.as_tensor(obs[None], dtype=torch.float32),
                          torch.as_tensor(np.asarray(action)[None], dtype=torch.float32))
    return float(torch.minimum(q1, q2))


def test_the_critic_picks_an_action_it_scores_at_least_as_high_and_both_play_the_same_scenes(tmp_path, capsys):
    run = _run(tmp_path, "config/td3.yaml")
    config, agent, _ = load_acting_policy(run)
    obs = np.random.default_rng(0).uniform(-0.2, 0.2, size=agent.obs_dim).astype(np.float32)
    greedy = np.asarray(greedy_policy(config, agent)(obs))
    with torch.no_grad():
        picked = refinement.refined_policy(agent, 64, 0.3, seed=0)(obs)
        assert np.all(np.abs(picked) <= 1.0)  # clipped to the action box
        assert _min_q(agent, obs, picked) >= _min_q(agent, obs, greedy)
        assert not np.allclose(picked, greedy)  # 64 wide samples: some scores higher than an untrained actor's pick

    capsys.readouterr()  # the training's own output
    assert refinement.main([str(run), "--split", "default", "--episodes", "2", "--samples", "4"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].endswith("2 exact-physics evaluation episodes on the 'default' objects, seed 0")
    assert [line.split(":")[0] for line in out[1:]] == ["actor", "critic's pick of 4 + 1 (sigma 0.03)"]


def test_exported_policies_discrete_agents_and_bad_flags_are_refused(tmp_path):
    ddqn = _run(tmp_path, "config/ddqn.yaml")
    with pytest.raises(ValueError, match="TD3"):
        refinement._load(str(ddqn))
    with pytest.raises(SystemExit):
        refinement.main([str(ddqn)])
    snapshot = sorted((ddqn / "snapshots").glob("policy-*.json"))[0]
    with pytest.raises(ValueError, match="no critic"):
        refinement._load(str(snapshot))
    with pytest.raises(SystemExit):
        refinement.main([str(ddqn), "--sigma", "0"])
