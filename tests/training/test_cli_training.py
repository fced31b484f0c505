"""CLI: train, resume, evaluate, burn-in and plot, on tiny settings."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from kuka_rl.checkpoint import CheckpointError, load_checkpoint, load_policy, restore_agent
from kuka_rl.cli import main
from kuka_rl.config import load_config
from kuka_rl.training.common import load_burn_in
from kuka_rl.training.evaluate import collect_scripted_burn_in

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[2]

SETS = ["--set", "learner_node.batch_size=4", "--set", "learner_node.warmup_steps=3",
        "--set", "learner_node.tensorboard=false", "--set", "learner_node.agent_params.hidden_sizes=[8]"]


def test_train_resume_evaluate_burn_in_plot(tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["train", "--config", "config/ddpg_per.yaml", "--episodes", "1", "--out", str(run), *SETS]
    assert main(argv) == 0
    assert "1 episodes" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:  # refuses to overwrite a run
        main(argv)
    assert exc.value.code == 2 and "--resume" in capsys.readouterr().err
    assert main([*argv, "--resume"]) == 0
    assert "2 episodes" in capsys.readouterr().out
    assert main(["train", "--resume", "--out", str(run), "--episodes", "1"]) == 0  # the run's own config
    assert "3 episodes" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:  # a resume keeps the networks and data; it may fine-tune
        main(["train", "--resume", "--out", str(run), "--episodes", "1", "--set", "learner_node.n_step=2"])
    assert exc.value.code == 2 and "keeps 'learner_node.n_step'" in capsys.readouterr().err
    assert main(["train", "--resume", "--out", str(run), "--episodes", "1",
                 "--set", "learner_node.agent_params.actor_lr=1e-5"]) == 0
    captured = capsys.readouterr()
    assert "4 episodes" in captured.out and "actor_lr=1e-05 (the checkpoint had actor_lr=0.0001)" in captured.err

    assert main(["evaluate", "--checkpoint", str(run), "--split", "test", "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "Wilson 95% interval" in out and "per object" in out
    sidecar = run / "checkpoint" / "checkpoint.json"  # a checkpoint's sidecar file is a checkpoint, not a policy
    assert main(["evaluate", "--checkpoint", str(sidecar), "--split", "test", "--episodes", "2"]) == 0
    assert capsys.readouterr().out == out

    burn = tmp_path / "burn.safetensors"
    assert main(["burn-in", "--checkpoint", str(run), "--transitions", "10", "--out", str(burn)]) == 0
    arrays, meta = load_burn_in(burn)
    assert len(arrays["reward"]) == 10 and meta["action_type"] == "continuous" and meta["physics"] == "exact"
    fast = tmp_path / "fast.safetensors"  # the shipped policy's transitions, collected in the fast profile
    assert main(["burn-in", "--checkpoint", "shipped", "--physics", "fast", "--transitions", "10", "--out",
                 str(fast)]) == 0
    fast_arrays, meta = load_burn_in(fast)
    assert meta["physics"] == "fast" and meta["checkpoint"].endswith("shipped_policy.json")
    again = tmp_path / "again.safetensors"  # the same command, the same transitions (the study relies on it)
    assert main(["burn-in", "--checkpoint", "shipped", "--physics", "fast", "--transitions", "10", "--out",
                 str(again)]) == 0
    again_arrays, _ = load_burn_in(again)
    assert fast_arrays.keys() == again_arrays.keys()
    assert all(np.array_equal(fast_arrays[k], again_arrays[k]) for k in fast_arrays)

    assert main(["plot", str(run), "--out", str(tmp_path / "plots")]) == 0
    assert (tmp_path / "plots" / "training_curves.png").stat().st_size > 0

    in_the_way = tmp_path / "a_file"
    in_the_way.write_text("not a folder")
    for argv in (["plot", str(run), "--out", str(in_the_way)],
                 ["export", "--checkpoint", str(run), "--out", str(in_the_way / "policy")],
                 ["evaluate", "--checkpoint", str(run), "--episodes", "1", "--json", str(in_the_way / "e.json")]):
        with pytest.raises(SystemExit) as exc:  # unwritable outputs: a clear message, no traceback
            main(argv)
        assert exc.value.code == 2 and f"kuka_rl {argv[0]}: error:" in capsys.readouterr().err
    assert in_the_way.read_text() == "not a folder"


def test_export_policy_acts_like_the_checkpoint_and_evaluates(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--config", "config/ddpg_per_ger.yaml", "--episodes", "2", "--out", str(run), *SETS]) == 0
    record = tmp_path / "eval_test.json"
    assert main(["evaluate", "--checkpoint", str(run), "--split", "test", "--episodes", "2",
                 "--json", str(record)]) == 0
    evaluated = json.loads(record.read_text())
    assert evaluated["trained_episodes"] == 2 and evaluated["split"] == "test"

    out = tmp_path / "assets" / "policy"
    assert main(["export", "--checkpoint", str(run), "--out", str(out), "--eval-json", str(record),
                 "--note", "tiny"]) == 0
    weights, sidecar = out.with_suffix(".safetensors"), out.with_suffix(".json")
    agent_files = list((run / "checkpoint").glob("agent-*.safetensors"))
    assert weights.stat().st_size < agent_files[0].stat().st_size / 3  # actor only: no critic, targets, Adam
    meta, policy = load_policy(sidecar)
    assert meta["counters"]["episode"] == 2 and meta["extra"]["evaluations"]["test"] == evaluated
    assert meta["config"]["learner_node"]["ros__parameters"]["method"] == "ddpg_per_ger"
    assert meta["extra"]["note"] == "tiny"
    full = restore_agent(load_checkpoint(run, load_buffer=False))
    obs = np.random.default_rng(0).normal(size=(16, full.obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(policy.act(obs, explore=False), full.act(obs, explore=False))

    capsys.readouterr()  # the exported policy evaluates exactly like its checkpoint (same scenes, same actions)
    assert main(["evaluate", "--checkpoint", str(sidecar), "--split", "test", "--episodes", "2",
                 "--json", str(tmp_path / "again.json")]) == 0
    again = json.loads((tmp_path / "again.json").read_text())
    assert {k: again[k] for k in ("successes", "per_object", "trained_episodes")} == \
        {k: evaluated[k] for k in ("successes", "per_object", "trained_episodes")}

    weights.write_bytes(weights.read_bytes()[:-4] + b"\0\0\0\0")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_policy(sidecar)
    with pytest.raises(SystemExit) as exc:
        main(["export", "--checkpoint", str(run), "--out", str(out), "--eval-json", str(sidecar)])
    assert exc.value.code == 2 and "not a `kuka_rl evaluate --json` record" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--config", "config/ddpg.yaml", "--set", "learner_node.batch_sise=3"], "batch_sise"),
        (["train", "--config", "nope.yaml"], "does not exist"),
        (["evaluate", "--checkpoint", "/nonexistent/run"], "does not exist"),
        (["train", "--config", "config/ddpg.yaml", "--resume", "--out", "/nonexistent/run"], "no checkpoint"),
        (["train", "--episodes", "1"], "--config is required"),
        (["train", "--resume"], "--resume needs --out"),
    ],
)
def test_bad_training_commands_are_clear_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_scripted_burn_in_seeds_a_run(tmp_path, capsys):
    burn = tmp_path / "scripted.safetensors"
    assert main(["burn-in", "--scripted", "--config", "config/ddpg_per_ger.yaml", "--transitions", "40",
                 "--out", str(burn)]) == 0
    arrays, meta = load_burn_in(burn)
    assert meta["scripted"] is True and len(arrays["reward"]) == 40
    # the controller centres the gripper: its actions are the clipped x, y gap, no rotation
    assert np.all(arrays["action"][:, 2] == 0.0) and np.all(np.abs(arrays["action"]) <= 1.0)
    rewarded = int(arrays["reward"].sum())  # the last episode may be cut at 40 transitions
    assert rewarded <= meta["successes"] <= rewarded + 1 and meta["episodes"] >= 40 // 8
    run = tmp_path / "run"
    assert main(["train", "--config", "config/ddpg_per_ger.yaml", "--episodes", "1", "--out", str(run), *SETS,
                 "--set", f"learner_node.burn_in_file={burn}"]) == 0
    assert main(["export", "--checkpoint", str(run), "--out", str(tmp_path / "policy")]) == 0
    burn.unlink()  # a shipped policy or a copied run evaluates without the burn-in file it was trained with
    for checkpoint in (run, tmp_path / "policy.json"):
        assert main(["evaluate", "--checkpoint", str(checkpoint), "--split", "test", "--episodes", "1"]) == 0
    assert json.loads((tmp_path / "policy.json").read_text())["config"]["learner_node"]["ros__parameters"][
        "burn_in_file"] == str(burn)  # the record of how it was trained is kept
    for argv, message in ((["burn-in", "--out", str(burn)], "exactly one source"),
                          (["burn-in", "--scripted", "--out", str(burn)], "--scripted needs --config"),
                          (["burn-in", "--scripted", "--config", "config/ddqn.yaml", "--out", str(burn)],
                           "continuous action_type")):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2 and message in capsys.readouterr().err


def test_a_scripted_burn_in_split_over_processes_is_the_one_process_file(tmp_path, capsys):
    """Blocks of 3 episodes over 2 workers, cut mid-episode: the same transitions, counts and record."""
    config = load_config("config/recipe.yaml")
    files = {}
    for workers in (1, 2):
        files[workers] = tmp_path / f"workers{workers}.safetensors"
        summary = collect_scripted_burn_in(config, 61, files[workers], seed=4, workers=workers, block=3)
        assert summary["transitions"] == 61 and summary["episodes"] >= 61 // 8
    (one, one_meta), (two, two_meta) = load_burn_in(files[1]), load_burn_in(files[2])
    assert one.keys() == two.keys() and all(np.array_equal(one[k], two[k]) for k in one)
    assert one_meta == two_meta and one_meta["episodes"] > 3 * 2  # more blocks than workers
    with pytest.raises(SystemExit) as exc:
        main(["burn-in", "--checkpoint", "shipped", "--workers", "2", "--out", str(tmp_path / "x.safetensors")])
    assert exc.value.code == 2 and "--workers splits a --scripted burn-in" in capsys.readouterr().err


def test_export_select_by_picks_the_best_evaluated_run(tmp_path, capsys):
    runs = [tmp_path / "seed0", tmp_path / "seed1"]
    for seed, (run, rate) in enumerate(zip(runs, (0.25, 0.75), strict=True)):
        assert main(["train", "--config", "config/ddpg.yaml", "--episodes", "1", "--seed", str(seed),
                     "--out", str(run), *SETS]) == 0
        (run / "eval_default.json").write_text(json.dumps({"split": "default", "success_rate": rate,
                                                           "trained_episodes": 1}))
    (runs[1] / "eval_test.json").write_text(json.dumps({"split": "test", "success_rate": 0.5,
                                                        "trained_episodes": 0}))  # of an older checkpoint
    out = tmp_path / "best"
    argv = ["export", "--checkpoint", str(runs[0]), "--checkpoint", str(runs[1]), "--out", str(out)]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2 and "--select-by" in capsys.readouterr().err
    assert main([*argv, "--select-by", "default"]) == 0
    printed = capsys.readouterr()
    assert f"{runs[1]}: success 0.750 on default  <- exported" in printed.out
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["extra"]["evaluations"]["default"]["success_rate"] == 0.75
    assert "test" not in meta["extra"]["evaluations"]  # the stale record is not kept...
    assert "evaluated a checkpoint of 0 episodes, this one has 1" in printed.err  # ...and says so
    assert meta["source_checkpoint"] == str(runs[1] / "checkpoint")
    other_scenes = {"split": "default", "success_rate": 0.5, "trained_episodes": 1, "seed": 1}
    (runs[1] / "eval_default_seed1.json").write_text(json.dumps(other_scenes))  # `evaluate --seed 1`: beside it
    assert main(["export", "--checkpoint", str(runs[1]), "--out", str(out)]) == 0
    kept = json.loads(out.with_suffix(".json").read_text())["extra"]["evaluations"]
    assert kept["default"]["success_rate"] == 0.75 and kept["default_seed1"] == other_scenes
    (runs[1] / "eval_default_again.json").write_text(json.dumps({**other_scenes, "seed": 0}))
    with pytest.raises(SystemExit) as exc:  # two records for one split and seed: which one the docs quote is unclear
        main(["export", "--checkpoint", str(runs[1]), "--out", str(out)])
    assert exc.value.code == 2 and "two evaluations of split 'default'" in capsys.readouterr().err
    (runs[1] / "eval_default_again.json").unlink()
    (runs[1] / "eval_default_seed1.json").unlink()
    (runs[0] / "eval_default.json").write_text(json.dumps({"split": "default", "success_rate": 0.9,
                                                           "trained_episodes": 0}))
    with pytest.raises(SystemExit) as exc:  # a stale record cannot choose the exported run
        main([*argv, "--select-by", "default"])
    assert exc.value.code == 2 and "evaluate it again" in capsys.readouterr().err


REPORT_POLICY = Path(__file__).resolve().parents[2] / "kuka_rl" / "assets" / "report_ddpg_per_ger_policy.json"


def test_the_shipped_policy_loads_and_carries_its_documented_evaluations(tmp_path):
    from kuka_rl.checkpoint import SHIPPED_POLICY

    meta, agent = load_policy(SHIPPED_POLICY)
    assert SHIPPED_POLICY.with_suffix(".safetensors").stat().st_size < 1_000_000  # small: the actor only
    evaluations = meta["extra"]["evaluations"]
    # docs/results.md quotes these: 200 greedy episodes of this checkpoint, three evaluation seeds of each goal's set
    goal_seeds = {f"{split}_seed{k}" for split in ("default", "test") for k in (1, 2)}
    assert set(evaluations) == {"default", "test", "train", *goal_seeds}
    for name, record in evaluations.items():
        assert record["episodes"] == 200 and record["trained_episodes"] == meta["counters"]["episode"]
        assert record["seed"] == (int(name[-1]) if "_seed" in name else 0)
    record = tmp_path / "shipped.json"
    assert main(["evaluate", "--checkpoint", "shipped", "--split", "test", "--episodes", "1",
                 "--json", str(record)]) == 0
    evaluated = json.loads(record.read_text())
    assert evaluated["checkpoint"] == str(SHIPPED_POLICY)
    assert evaluated["trained_episodes"] == meta["counters"]["episode"] <= 10_000  # the selected snapshot
    assert evaluated["episodes"] == 1 and all(int(i) % 10 == 0 for i in evaluated["per_object"])  # held out
    assert agent.name == meta["agent_hparams"]["name"] == "td3"  # the recipe's
    sim = meta["config"]["sim_node"]["ros__parameters"]
    assert sim["include_object_footprint"] is sim["include_object_silhouette"] is True
    assert sim["include_object_yaw"] is False


def test_the_report_methods_policy_is_kept_for_the_studys_burn_in():
    """The former shipped policy (DDPG + PER + GER, report features): the 10,000-episode study burns in from it."""
    meta, agent = load_policy(REPORT_POLICY)
    assert agent.name == "ddpg" and meta["counters"]["episode"] == 2500
    assert "include_object_footprint" not in meta["config"]["sim_node"]["ros__parameters"]


def test_burn_in_scripted_collects_the_runs_transitions_once_and_trains_from_them(tmp_path, capsys):
    run = tmp_path / "run"
    scripted = ["--set", "learner_node.burn_in_scripted=true", "--set", "learner_node.burn_in_transitions=30",
                "--set", "learner_node.warmup_steps=0"]
    argv = ["train", "--config", "config/td3.yaml", "--episodes", "1", "--seed", "3", "--out", str(run),
            *SETS, *scripted]
    assert main(argv) == 0
    assert "scripted burn-in: 30 transitions" in capsys.readouterr().err
    burn = run / "burn_in.safetensors"
    arrays, meta = load_burn_in(burn)
    assert len(arrays["reward"]) == 30 and meta["scripted"] is True and meta["seed"] == 3
    assert meta["physics"] == "exact"
    checkpoint = load_checkpoint(run / "checkpoint")
    lc = checkpoint.config["learner_node"]["ros__parameters"]
    assert lc["burn_in_file"] == str(burn) and lc["burn_in_scripted"] is False  # the run's record: from that file
    assert checkpoint.meta["buffer_meta"]["size"] == 30 + checkpoint.counters["env_steps"]  # burnt in, then trained

    stamp = burn.stat().st_mtime_ns  # a rerun in the same directory (a crash before the checkpoint) keeps it
    (run / "checkpoint").rename(tmp_path / "old_checkpoint")
    assert main(argv) == 0
    assert burn.stat().st_mtime_ns == stamp and "scripted burn-in" not in capsys.readouterr().err

    for sets, message in ((["--set", "learner_node.burn_in_file=" + str(burn)], "burn_in_file ''"),
                          ([], "continuous actions")):
        config = "config/ddqn.yaml" if not sets else "config/td3.yaml"
        with pytest.raises(SystemExit) as exc:
            main(["train", "--config", config, "--out", str(tmp_path / "bad"), *scripted, *sets])
        assert exc.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_train_checkpoints_every_finished_episode(tmp_path, sig):
    """Ctrl-C, or a supervisor's SIGTERM: the checkpoint holds the episodes in progress.csv, and resume goes on."""
    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "kuka_rl.cli", "train", "--config", "config/ddpg.yaml",
                             "--episodes", "100000", "--out", str(run), *SETS], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    progress = run / "progress.csv"
    deadline = time.monotonic() + 120
    while not (progress.is_file() and len(progress.read_text().splitlines()) > 3):
        assert time.monotonic() < deadline and proc.poll() is None, proc.stderr.read() if proc.poll() else ""
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-2000:]
    rows = len(progress.read_text().splitlines()) - 1
    assert load_checkpoint(run / "checkpoint").counters["episode"] == rows >= 3  # at an episode's end:
    assert f"interrupted: checkpoint at episode {rows}" in err  # counters, buffer and rows agree
    assert [int(line.split(",")[0]) for line in progress.read_text().splitlines()[1:]] == list(range(1, rows + 1))
    assert main(["train", "--resume", "--out", str(run), "--episodes", "2"]) == 0
    assert len(progress.read_text().splitlines()) - 1 == rows + 2


def test_evaluation_split_over_processes_is_the_same_evaluation(tmp_path, capsys):
    records = []
    for workers in ("1", "2"):  # 5 episodes, 2 workers: blocks of 2, 2 and 1
        record = tmp_path / f"w{workers}.json"
        assert main(["evaluate", "--checkpoint", "shipped", "--split", "default", "--episodes", "5",
                     "--workers", workers, "--json", str(record)]) == 0
        records.append(json.loads(record.read_text()))
    assert records[0] == records[1] and records[0]["episodes"] == 5
    assert sum(n for _, n in records[0]["per_object"].values()) == 5
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "--checkpoint", "shipped", "--episodes", "1", "--workers", "2",
              "--video", str(tmp_path / "v.mp4")])
    assert exc.value.code == 2 and "drop --workers" in capsys.readouterr().err
