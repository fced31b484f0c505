"""bench/report_claims.py: the verdict rules on synthetic finished runs."""

import csv
import json
from pathlib import Path

import pytest

from kuka_rl.curves import archive_run
from tests.bench_scripts import load_bench

claims = load_bench("report_claims")


def _run(root: Path, method: str, seed: int, rate: float, greedy: float, episodes: int = claims.BUDGET) -> None:
    run = root / method / f"seed{seed}"
    run.mkdir(parents=True)
    with (run / "progress.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["episode", "success"])
        for k in range(episodes):  # the last 1,000 episodes succeed at `rate`
            writer.writerow([k + 1, int((k % 1000) < rate * 1000)])
    (run / "eval_default.json").write_text(json.dumps({"success_rate": greedy}))


@pytest.mark.parametrize("kind, low, high, target, want", [
    ("above", 0.01, 0.2, 0.0, "holds"), ("above", -0.2, -0.01, 0.0, "does not hold"),
    ("above", -0.1, 0.1, 0.0, "undecided"), ("near", 0.6, 0.7, 0.65, "holds"),
    ("near", 0.8, 0.9, 0.65, "does not hold"), ("near", 0.5, 0.7, 0.65, "undecided"),
    ("exceeds", 0.91, 0.95, 0.9, "holds"), ("exceeds", 0.7, 0.8, 0.9, "does not hold"),
])
def test_verdict_rules(kind, low, high, target, want):
    assert claims.verdict(kind, low, high, target) == want


def test_claims_from_runs_use_only_finished_seeds(tmp_path):
    for seed, (low, high) in enumerate([(0.30, 0.60), (0.32, 0.62), (0.34, 0.64)]):
        _run(tmp_path, "ddqn", seed, low, 0.3)
        _run(tmp_path, "ddqn_per", seed, high, 0.6)
    _run(tmp_path, "ddpg", 0, 0.65, 0.6)
    _run(tmp_path, "ddpg", 1, 0.9, 0.9, episodes=500)  # unfinished: not counted
    values = {m: claims.run_values([tmp_path], m, 1000) for m in ("ddqn", "ddqn_per", "ddpg")}
    assert values["ddqn"]["train"] == pytest.approx([0.30, 0.32, 0.34]) and len(values["ddpg"]["train"]) == 1
    above = claims.judge(claims.CLAIMS[0], values, "train")
    assert above["verdict"] == "holds" and above["value"] == pytest.approx(0.30)
    assert claims.judge(claims.CLAIMS[2], values, "train")["verdict"] == "pending"  # one finished DDPG seed


def test_a_seed_counts_from_its_archive_when_its_folder_is_gone_or_unfinished(tmp_path):
    runs, archives, scratch = tmp_path / "runs", tmp_path / "curves", tmp_path / "scratch"
    _run(scratch, "ddpg", 0, 0.6, 0.7)
    _run(runs, "ddpg", 1, 0.8, 0.9)
    _run(runs, "ddpg", 2, 0.9, 0.9, episodes=500)  # in progress here; finished elsewhere
    _run(scratch, "ddpg", 2, 0.4, 0.5)
    for seed in (0, 2):
        (scratch / "ddpg" / f"seed{seed}" / "progress.csv").write_text(  # the columns an archive needs
            "episode,reward,success,object_id,final_rel_x,final_rel_y,intrinsic_reward,extrinsic_reward\n" + "".join(
                f"{k + 1},0,{int((k % 1000) < (0.6 if seed == 0 else 0.4) * 1000)},1,0,0,0,0\n"
                for k in range(claims.BUDGET)))
        archive_run(scratch / "ddpg" / f"seed{seed}", archives / "ddpg" / f"seed{seed}")
    values = claims.run_values([runs, archives], "ddpg", 1000)
    assert values["train"] == pytest.approx([0.6, 0.8, 0.4]) and values["greedy"] == pytest.approx([0.7, 0.9, 0.5])
