"""The experiment runner: validation, a tiny parallel run, resume/skip, and the aggregation math."""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from kuka_rl.cli import main
from kuka_rl.experiment import (
    Experiment,
    aggregate,
    archived_trained,
    command,
    difference_interval,
    episodes_to_reach,
    load_experiment,
    markdown_table,
    mean_interval,
    parse_experiment,
    plan,
    run_metrics,
)
from kuka_rl.training.trainer import CSV_COLUMNS

TINY = {
    "learner_node.batch_size": 4,
    "learner_node.warmup_steps": 3,
    "learner_node.buffer_capacity": 500,
    "learner_node.checkpoint_every": 1,
    "learner_node.tensorboard": False,
    "learner_node.agent_params.hidden_sizes": [8],
}
REPO = Path(__file__).resolve().parents[1]
VALID = {"name": "t", "methods": ["ddpg", "ddqn"], "seeds": [0, 1], "episodes": 2, "overrides": TINY}


@pytest.mark.parametrize("change, match", [
    ({"colour": "red"}, "unknown key.*'colour'"),
    ({"methods": ["ddpg", "warp_drive"]}, "'methods': unknown method 'warp_drive'"),
    ({"methods": []}, "'methods' must be a non-empty list"),
    ({"seeds": []}, "'seeds' must be a non-empty list"),
    ({"seeds": [0, "one"]}, "'seeds' must hold integers"),
    ({"episodes": 0}, "'episodes' must be an integer >= 1"),
    ({"episodes": 1.5}, "'episodes' must be an integer >= 1"),
    ({"parallel": 0}, "'parallel' must be an integer >= 1"),
    ({"overrides": ["x"]}, "'overrides' must map"),
    ({"overrides": {"learner_node.no_such_key": 1}}, "'overrides' with method 'ddpg'.*no_such_key"),
    ({"name": ""}, "'name' must be letters, digits"),
    ({"name": ".."}, "'name' must be letters, digits"),
    ({"name": "a/b"}, "'name' must be letters, digits"),
    ({"seeds": [0, -1]}, "'overrides' with method 'ddpg', seed -1.*learner_node.seed"),
    ({"overrides": {"learner_node.agent_params.noise": "bogus"}}, "'overrides' with method 'ddpg'.*unknown noise"),
    ({"eval_episodes": -1}, "'eval_episodes' must be an integer >= 0"),
    ({"eval_splits": ["moon"]}, "'eval_splits' must be a non-empty list of distinct object sets"),
    ({"eval_splits": ["test", "test"]}, "'eval_splits' must be a non-empty list of distinct"),
    ({"reference": {"sac": "0.9"}}, "'reference' names methods not in 'methods': sac"),
    ({"reference": ["ddpg"]}, "'reference' must map method names to text"),
    ({"method_overrides": {"sac": {"learner_node.batch_size": 8}}}, "'method_overrides' names methods not in"),
    ({"method_overrides": {"ddpg": 3}}, "'method_overrides' must map method names"),
    ({"method_overrides": {"ddqn": {"learner_node.batch_size": 0}}}, "'overrides' with method 'ddqn'.*batch_size"),
    ({"order": "random"}, "'order' must be one of method, seed"),
    ({"archive": ""}, "'archive' must be a folder path"),
    ({"archive": 3}, "'archive' must be a folder path"),
])
def test_validation_errors_name_the_key(change, match):
    with pytest.raises(ValueError, match=match):
        parse_experiment({**VALID, **change})


def test_missing_key_and_bad_file(tmp_path):
    with pytest.raises(ValueError, match="missing required key 'seeds'"):
        parse_experiment({k: v for k, v in VALID.items() if k != "seeds"})
    with pytest.raises(ValueError, match="experiment file .*nope.yaml' does not exist"):
        load_experiment(tmp_path / "nope.yaml")
    with pytest.raises(ValueError, match="experiment file .* is a folder"):  # config.read_text_file's checks
        load_experiment(tmp_path)


def test_example_file_is_valid():
    experiment = load_experiment("config/experiments/report_smoke.yaml")
    assert len(experiment.methods) == 6 and len(experiment.seeds) >= 3


def _csv_rows(path):
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_tiny_experiment_runs_aggregates_and_skips_on_rerun(tmp_path, capsys):
    spec = tmp_path / "tiny.yaml"
    spec.write_text(yaml.safe_dump({**VALID, "parallel": 2}))
    out = tmp_path / "out"
    assert main(["experiment", str(spec), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "[4/4]" in printed
    for method in VALID["methods"]:
        for seed in VALID["seeds"]:
            run = out / method / f"seed{seed}"
            assert len(_csv_rows(run / "progress.csv")) == 2
            assert (run / "checkpoint").is_dir() and (out / method / f"seed{seed}.log").is_file()
    table = (out / "results.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| ") and not line.startswith("| method")]
    assert [r.split("|")[1].strip() for r in rows] == ["ddpg", "ddqn"]
    assert "| ddpg | 2/2 |" in table and "never" in table and table in printed
    results = json.loads((out / "results.json").read_text())
    assert results["methods"]["ddqn"]["summary"]["seeds_complete"] == 2
    assert results["methods"]["ddpg"]["runs"]["0"]["wallclock_s"] > 0

    mtimes = {p: p.stat().st_mtime_ns for p in out.glob("*/seed*/progress.csv")}
    assert main(["experiment", str(spec), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("skip ") == 4
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/seed*/progress.csv")} == mtimes
    assert all(len(_csv_rows(p)) == 2 for p in mtimes)

    bigger = tmp_path / "bigger.yaml"  # --report: a budget the runs have not reached yet; nothing runs
    bigger.write_text(yaml.safe_dump({**VALID, "episodes": 5}))
    assert main(["experiment", str(bigger), "--out", str(out), "--report"]) == 0
    printed = capsys.readouterr().out
    assert "ddpg seed 0: 2/5 episodes in" in printed and "0/4 runs complete" in printed
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/seed*/progress.csv")} == mtimes
    assert "| ddpg | 0/2 |" in (out / "results.md").read_text()


def test_plan_resumes_short_runs_and_starts_others_fresh(tmp_path):
    experiment = Experiment("t", ["ddpg"], [0, 1, 2, 3], 5, dict(TINY))
    for seed, episodes in ((1, 3), (2, 5)):
        ckpt = tmp_path / "ddpg" / f"seed{seed}" / "checkpoint"
        ckpt.mkdir(parents=True)
        (ckpt / "checkpoint.json").write_text(json.dumps({"counters": {"episode": episodes}}))
    (tmp_path / "ddpg" / "seed3" / "checkpoint").mkdir(parents=True)  # no sidecar: unusable, reported
    runs = plan(experiment, tmp_path)
    assert [r.action for r in runs] == ["fresh", "resume", "skip", "error"]
    fresh, resume = command(experiment, runs[0]), command(experiment, runs[1])
    assert "--resume" not in fresh and fresh[fresh.index("--seed") + 1] == "0"
    assert "learner_node.agent_params.hidden_sizes=[8]" in fresh
    assert "--resume" in resume and resume[resume.index("--episodes") + 1] == "2"


def _write_progress(run_dir, successes, rewards=None):
    run_dir.mkdir(parents=True)
    with (run_dir / "progress.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS, restval="")
        writer.writeheader()
        for i, s in enumerate(successes):
            writer.writerow({"episode": i + 1, "success": s, "reward": s if rewards is None else rewards[i]})


def test_episodes_to_reach_uses_a_full_window():
    assert episodes_to_reach([1] * 99, 0.5) is None  # never a full window
    assert episodes_to_reach([1] * 100, 0.9) == 100
    # 100 failures then successes: the trailing window reaches 50 % at episode 150, 90 % at 190
    curve = [0] * 100 + [1] * 100
    assert episodes_to_reach(curve, 0.5) == 150 and episodes_to_reach(curve, 0.9) == 190
    assert episodes_to_reach(curve, 1.0) == 200 and episodes_to_reach([0] * 300, 0.5) is None


def test_aggregation_math_on_synthetic_progress(tmp_path):
    experiment = Experiment("synthetic", ["ddpg", "td3"], [0, 1], 200)
    _write_progress(tmp_path / "ddpg" / "seed0", [0] * 100 + [1] * 100)  # final 1.0, to50 150, to90 190
    _write_progress(tmp_path / "ddpg" / "seed1", [0] * 150 + [1] * 50)  # final 0.5, to50 200, never 90
    _write_progress(tmp_path / "td3" / "seed0", [0] * 250)  # longer than the budget: first 200 count
    (tmp_path / "ddpg" / "seed0" / "wallclock.json").write_text('{"seconds": 10}')
    (tmp_path / "ddpg" / "seed1" / "wallclock.json").write_text('{"seconds": 20}')
    assert run_metrics(_csv_rows(tmp_path / "ddpg" / "seed1" / "progress.csv"))["episodes_to_50"] == 200

    results = aggregate(experiment, tmp_path)
    ddpg = results["methods"]["ddpg"]["summary"]
    assert ddpg["seeds_complete"] == 2
    assert ddpg["final_success_mean"] == pytest.approx(0.75)
    assert ddpg["final_success_sd"] == pytest.approx(0.3535533906)  # sample sd of (1.0, 0.5)
    assert ddpg["cumulative_reward_mean"] == pytest.approx(75.0)
    assert ddpg["episodes_to_50_mean"] == pytest.approx(175.0) and ddpg["episodes_to_50_reached"] == 2
    assert ddpg["episodes_to_90_mean"] == pytest.approx(190.0) and ddpg["episodes_to_90_reached"] == 1
    assert ddpg["wallclock_s_mean"] == pytest.approx(15.0)
    td3 = results["methods"]["td3"]
    assert td3["runs"]["0"]["episodes"] == 200 and not td3["runs"]["1"]["complete"]
    assert td3["summary"]["seeds_complete"] == 1 and td3["summary"]["final_success_mean"] == 0.0

    table = markdown_table(results)
    assert "| ddpg | 2/2 | 0.750 ± 0.354 | 75.0 | 175 | 190 (1/2 seeds) | 15.0 |" in table
    assert "| td3 | 1/2 | 0.000 ± 0.000 | 0.0 | never | never | n/a |" in table


def test_short_runs_resume_and_a_failed_run_does_not_stop_the_others(tmp_path, capsys):
    spec = tmp_path / "resume.yaml"
    spec.write_text(yaml.safe_dump({**VALID, "methods": ["ddpg"], "episodes": 1, "parallel": 2}))
    out = tmp_path / "out"
    assert main(["experiment", str(spec), "--out", str(out)]) == 0
    broken = out / "ddpg" / "seed0" / "checkpoint"  # keep the sidecar, lose the weights: the resume fails in the child
    for path in broken.iterdir():
        if path.name != "checkpoint.json":
            path.unlink()
    spec.write_text(yaml.safe_dump({**VALID, "methods": ["ddpg"], "episodes": 2, "parallel": 2}))
    capsys.readouterr()
    assert main(["experiment", str(spec), "--out", str(out)]) == 1
    printed = capsys.readouterr().out
    assert "FAILED ddpg seed 0: train exit code" in printed and str(out / "ddpg" / "seed0.log") in printed
    assert "ddpg seed 1: resumed 1 episodes" in printed
    assert [r["episode"] for r in _csv_rows(out / "ddpg" / "seed1" / "progress.csv")] == ["1", "2"]
    assert "--resume --episodes 1" in (out / "ddpg" / "seed1.log").read_text()
    assert "| ddpg | 1/2 |" in (out / "results.md").read_text()


def test_evaluations_run_after_training_and_only_rerun_when_stale(tmp_path, capsys):
    spec = tmp_path / "eval.yaml"
    archive = tmp_path / "curves"
    spec.write_text(yaml.safe_dump({**VALID, "methods": ["ddpg"], "seeds": [0], "eval_episodes": 2,
                                    "reference": {"ddpg": "65-70 %"}, "archive": str(archive)}))
    out = tmp_path / "out"
    assert main(["experiment", str(spec), "--out", str(out)]) == 0
    run = out / "ddpg" / "seed0"
    archived = archive / "ddpg" / "seed0"  # the finished run's curves and evaluations, as soon as it is done
    assert (archived / "progress.csv.gz").is_file()
    assert (archived / "eval_test.json").read_bytes() == (run / "eval_test.json").read_bytes()
    records = {split: json.loads((run / f"eval_{split}.json").read_text()) for split in ("default", "test")}
    for split, record in records.items():
        assert record["split"] == split and record["episodes"] == 2 and record["trained_episodes"] == 2
        assert 0.0 <= record["success_rate"] <= 1.0 and sum(n for _, n in record["per_object"].values()) == 2
    assert all(int(i) % 10 == 0 for i in records["test"]["per_object"])  # held-out ids end in 0
    assert all(int(i) % 10 != 0 for i in records["default"]["per_object"])
    table = (out / "results.md").read_text()
    assert "| method | report | seeds |" in table and "eval, held-out objects" in table
    assert table.count("| ddpg | 65-70 % | 1/1 |") == 1
    summary = json.loads((out / "results.json").read_text())["methods"]["ddpg"]["summary"]
    assert summary["eval"]["test"]["episodes"] == 2 and summary["eval"]["test"]["seeds"] == 1

    (run / "eval_test.json").unlink()
    kept = (run / "eval_default.json").stat().st_mtime_ns
    capsys.readouterr()
    assert main(["experiment", str(spec), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "eval test in" in printed and "eval default" not in printed and "resumed" not in printed
    assert (run / "eval_test.json").is_file() and (run / "eval_default.json").stat().st_mtime_ns == kept

    (archived / "progress.csv.gz").unlink()  # a finished run with nothing to do is archived again
    assert main(["experiment", str(spec), "--out", str(out)]) == 0
    assert (archived / "progress.csv.gz").is_file()

    before = json.loads((out / "results.json").read_text())["methods"]["ddpg"]
    shutil.rmtree(run)  # the machine is gone, the committed archive is not: nothing is retrained
    capsys.readouterr()
    assert main(["experiment", str(spec), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "finished elsewhere" in printed and "ran 2 episodes" not in printed and not run.exists()
    after = json.loads((out / "results.json").read_text())["methods"]["ddpg"]
    assert after["summary"] == before["summary"] and after["runs"]["0"]["archived"] == str(archived)
    (archived / "eval_test.json").unlink()  # an archive without every evaluation is not a finished run
    assert main(["experiment", str(spec), "--out", str(out)]) == 0
    assert "ran 2 episodes" in capsys.readouterr().out and (run / "checkpoint").is_dir()


def test_a_run_that_cannot_be_archived_makes_the_command_fail(tmp_path, capsys):
    spec = tmp_path / "blocked.yaml"
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    spec.write_text(yaml.safe_dump({**VALID, "methods": ["ddpg"], "seeds": [0], "archive": str(blocker)}))
    assert main(["experiment", str(spec), "--out", str(tmp_path / "out")]) == 1
    captured = capsys.readouterr()
    assert "ddpg seed 0: not archived" in captured.out and "1 run(s) failed or not archived" in captured.err
    assert (tmp_path / "out" / "ddpg" / "seed0" / "progress.csv").is_file()  # the run itself is kept


def test_eval_aggregation_pools_episodes_and_ignores_stale_records(tmp_path):
    experiment = Experiment("synthetic", ["ddpg"], [0, 1, 2], 100, eval_episodes=10, eval_splits=["test"])
    for seed, successes in ((0, 10), (1, 5), (2, 7)):
        run = tmp_path / "ddpg" / f"seed{seed}"
        _write_progress(run, [0] * 100)
        (run / "checkpoint").mkdir()
        (run / "checkpoint" / "checkpoint.json").write_text(json.dumps({"counters": {"episode": 100}}))
        trained = 99 if seed == 2 else 100  # seed 2's evaluation is of an older checkpoint: not counted
        (run / "eval_test.json").write_text(json.dumps(
            {"trained_episodes": trained, "episodes": 10, "successes": successes, "success_rate": successes / 10}))
    test = aggregate(experiment, tmp_path)["methods"]["ddpg"]["summary"]["eval"]["test"]
    assert test["seeds"] == 2 and test["successes"] == 15 and test["episodes"] == 20
    assert test["success_mean"] == pytest.approx(0.75) and test["success_sd"] == pytest.approx(0.3535533906)
    lo, hi = test["interval_95"]
    assert lo < 0.75 < hi and hi - lo < 0.5
    assert "0.750 ± 0.354 [" in markdown_table(aggregate(experiment, tmp_path)) and "2/3 seeds]" in \
        markdown_table(aggregate(experiment, tmp_path))


def test_method_overrides_reach_only_their_method_and_seed_order_interleaves(tmp_path):
    experiment = parse_experiment({**VALID, "order": "seed",
                                   "method_overrides": {"ddpg": {"learner_node.batch_size": 8}}})
    runs = plan(experiment, tmp_path)
    assert [r.label for r in runs] == ["ddpg seed 0", "ddqn seed 0", "ddpg seed 1", "ddqn seed 1"]
    ddpg, ddqn = command(experiment, runs[0]), command(experiment, runs[1])
    assert "learner_node.batch_size=8" in ddpg and "learner_node.batch_size=4" not in ddpg  # the method's wins
    assert "learner_node.batch_size=4" in ddqn and "learner_node.batch_size=8" not in ddqn
    by_method = plan(parse_experiment(VALID), tmp_path)
    assert [r.label for r in by_method] == ["ddpg seed 0", "ddpg seed 1", "ddqn seed 0", "ddqn seed 1"]


EXPERIMENT_FILES = sorted((Path(__file__).resolve().parents[1] / "config" / "experiments").glob("*.yaml"))


def test_the_experiment_files_are_found():
    assert len(EXPERIMENT_FILES) >= 30  # the parametrized test below would pass on none


@pytest.mark.parametrize("path", EXPERIMENT_FILES, ids=lambda p: p.name)
def test_every_shipped_experiment_file_is_valid(path):
    """A typo in a committed experiment file fails here, not hours into a study. Some studies start from a file
    an earlier one writes under runs/ (a burn-in); on a fresh clone it is absent, and only that is let pass."""
    experiment = load_experiment(path, check_overrides=False)
    assert experiment.methods and experiment.seeds and experiment.episodes > 0
    try:
        load_experiment(path)
    except ValueError as error:
        assert "names a file that does not exist, got 'runs/" in str(error), error


def test_study_files_are_valid():
    study = load_experiment("config/experiments/results.yaml")
    assert len(study.methods) == 12 and len(study.seeds) >= 3 and study.eval_episodes > 0
    assert set(study.reference) == set(study.methods) and study.eval_splits == ["default", "test"]
    shipped = load_experiment("config/experiments/shipped.yaml")
    first_half = load_experiment("config/experiments/recipe_silhouette.yaml")  # shipped resumes its seeds 0 and 1
    assert shipped.methods == first_half.methods == ["recipe"] and shipped.overrides == first_half.overrides
    assert (shipped.select_episodes, shipped.eval_episodes) == (first_half.select_episodes, first_half.eval_episodes)
    assert shipped.episodes == 2 * first_half.episodes and set(shipped.eval_splits) == set(first_half.eval_splits)
    assert set(shipped.seeds) <= set(first_half.seeds) and shipped.eval_episodes >= 200
    sac, sac_long = (load_experiment(f"config/experiments/shipped_sac{s}.yaml") for s in ("", "_long"))
    assert sac.methods == sac_long.methods == ["recipe_sac"]
    assert sac.overrides == sac_long.overrides == shipped.overrides
    assert (sac.seeds, sac.episodes, sac_long.episodes) == (sac_long.seeds, shipped.episodes, 1.5 * shipped.episodes)
    assert sac.eval_splits == sac_long.eval_splits == shipped.eval_splits  # the same protocol as the TD3 candidate
    height = load_experiment("config/experiments/shipped_height.yaml")  # the shipped config + the object's height
    assert height.overrides == {**shipped.overrides, "sim_node.include_object_height": True}
    assert (height.methods, height.seeds, height.episodes, height.eval_splits, height.select_episodes) == (
        shipped.methods, shipped.seeds, shipped.episodes, shipped.eval_splits, shipped.select_episodes)
    third = load_experiment("config/experiments/shipped_third_seed.yaml")  # the shipped config, another seed
    assert third.overrides == shipped.overrides and set(third.seeds).isdisjoint(shipped.seeds)
    assert (third.methods, third.episodes, third.eval_splits, third.select_episodes) == (
        shipped.methods, shipped.episodes, shipped.eval_splits, shipped.select_episodes)
    for variant, key, value in (("shipped_wide", "learner_node.agent_params.hidden_sizes", [512, 512]),
                                ("shipped_mirror", "learner_node.mirror_transitions", True),
                                ("shipped_exact", "sim_node.physics", "exact"),
                                ("shipped_heightmap", "sim_node.include_object_heightmap", True),
                                ("shipped_flat", "sim_node.objects", "mix_flat"),
                                ("shipped_residual", "learner_node.agent_params.residual", True)):
        candidate = load_experiment(f"config/experiments/{variant}.yaml")  # the shipped protocol, one key changed
        assert candidate.overrides == {**shipped.overrides, key: value} and candidate.seeds == shipped.seeds
        assert (candidate.methods, candidate.episodes, candidate.eval_splits, candidate.select_episodes) == (
            shipped.methods, shipped.episodes, shipped.eval_splits, shipped.select_episodes)
    long_10k = load_experiment("config/experiments/shipped_10k.yaml")  # the shipped config, 10,000 episodes
    assert long_10k.overrides == shipped.overrides and long_10k.seeds == shipped.seeds and long_10k.episodes == 10_000
    assert long_10k.select_last == shipped.episodes // 100 and long_10k.eval_splits == shipped.eval_splits
    more_seeds = load_experiment("config/experiments/shipped_10k_more_seeds.yaml")  # the same, other seeds
    assert (more_seeds.overrides, more_seeds.episodes, more_seeds.select_last, more_seeds.eval_splits) == (
        long_10k.overrides, long_10k.episodes, long_10k.select_last, long_10k.eval_splits)
    assert set(more_seeds.seeds).isdisjoint(long_10k.seeds)
    long_20k = load_experiment("config/experiments/shipped_20k.yaml")  # twice that
    assert (long_20k.overrides, long_20k.seeds, long_20k.select_last) == (long_10k.overrides, long_10k.seeds, 30)
    assert long_20k.episodes == 20_000 and long_20k.eval_splits == long_10k.eval_splits
    big_buffer = load_experiment("config/experiments/shipped_buffer_20k.yaml")  # that, with a larger buffer
    assert big_buffer.overrides == {**long_20k.overrides, "learner_node.buffer_capacity": 300_000}
    assert (big_buffer.episodes, big_buffer.select_last, big_buffer.seeds) == (20_000, 30, [0])
    height_long = load_experiment("config/experiments/shipped_height_long.yaml")  # resumes shipped_height's runs
    assert height_long.overrides == height.overrides and height_long.seeds[:2] == height.seeds
    assert height_long.episodes == 1.5 * height.episodes and height_long.eval_splits == height.eval_splits
    current = load_experiment("config/experiments/recipe.yaml")  # the recipe as config/recipe.yaml has it
    assert "sim_node.objects" not in current.overrides and current.eval_splits[:2] == ["default", "test"]
    demo = load_experiment("config/experiments/ger3d_demo.yaml", check_overrides=False)
    assert demo.methods == ["ddpg_per_ger_3d"] and demo.episodes == study.episodes and demo.seeds == study.seeds
    report = load_experiment("config/experiments/report10k.yaml", check_overrides=False)  # its burn-in is made first
    beyond = load_experiment("config/experiments/beyond10k.yaml", check_overrides=False)
    assert report.methods == study.methods[:6] and beyond.methods == study.methods[6:]
    assert report.episodes == beyond.episodes == 10_000 and len(report.seeds) == 3 and len(beyond.seeds) == 2
    assert report.overrides["sim_node.physics"] == beyond.overrides["sim_node.physics"] == "fast"
    assert report.eval_episodes >= 100 and beyond.eval_episodes >= 100


def _processes_naming(text: str) -> list[int]:
    """Pids of the live processes whose command line contains ``text``."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and text in (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode():
                pids.append(int(proc.name))
        except OSError:
            pass
    return pids


def test_ctrl_c_stops_the_running_runs_starts_no_other_and_keeps_their_wallclock(tmp_path):
    spec = tmp_path / "long.yaml"
    spec.write_text(yaml.safe_dump({**VALID, "methods": ["ddpg"], "episodes": 10_000, "parallel": 1}))
    out = tmp_path / "out"
    experiment = subprocess.Popen([sys.executable, "-m", "kuka_rl.cli", "experiment", str(spec), "--out", str(out)],
                                  cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "ddpg" / "seed0" / "progress.csv").exists() and time.monotonic() < deadline:
            time.sleep(0.1)  # the first episode is in: training runs
        assert experiment.poll() is None, experiment.stdout.read()
        os.kill(experiment.pid, signal.SIGINT)  # what Ctrl-C in its terminal does
        printed, _ = experiment.communicate(timeout=30)
    finally:
        if experiment.poll() is None:
            os.killpg(experiment.pid, signal.SIGKILL)
            experiment.wait()
    assert experiment.returncode == 130, printed
    assert "stopped ddpg seed 0 (train); its last checkpoint is kept" in printed
    assert "interrupted: rerun the same command to resume" in printed and "results:" not in printed
    assert json.loads((out / "ddpg" / "seed0" / "wallclock.json").read_text())["seconds"] > 0
    assert not (out / "ddpg" / "seed1.log").exists()  # parallel 1: seed 1 was waiting and never started
    assert _processes_naming(str(out)) == []  # no train process left behind


def test_with_select_episodes_the_selected_snapshot_is_evaluated_and_reselected_only_when_stale(tmp_path, capsys):
    spec = tmp_path / "sel.yaml"
    spec.write_text(yaml.safe_dump({**VALID, "methods": ["td3"], "seeds": [0], "episodes": 3, "eval_episodes": 2,
                                    "eval_splits": ["default"], "select_episodes": 2,
                                    "overrides": {**TINY, "learner_node.snapshot_every": 1}}))
    out = tmp_path / "out"
    assert main(["experiment", str(spec), "--out", str(out)]) == 0
    run = out / "td3" / "seed0"
    selection = json.loads((run / "selection.json").read_text())
    assert [c["episode"] for c in selection["candidates"]] == [1, 2, 3] and selection["episodes"] == 2
    record = json.loads((run / "eval_default.json").read_text())
    assert record["checkpoint"] == str(run / "selected_policy.json")
    assert record["trained_episodes"] == selection["selected_episode"]
    results = json.loads((out / "results.json").read_text())["methods"]["td3"]
    assert results["summary"]["eval"]["default"]["seeds"] == 1  # the record of the selected policy counts
    curve = results["runs"]["0"]["validation_curve"]
    assert [e for e, _ in curve] == [1, 2, 3] and all(r == c["successes"] / 2 for (_, r), c in
                                                       zip(curve, selection["candidates"], strict=True))
    first_50 = next((e for e, r in curve if r >= 0.5), None)
    assert results["runs"]["0"]["validation_to_50"] == first_50
    assert "greedy validation: episodes to 50 % / 90 %" in (out / "results.md").read_text()

    capsys.readouterr()
    assert main(["experiment", str(spec), "--out", str(out)]) == 0  # nothing stale: nothing runs
    printed = capsys.readouterr().out
    assert "select in" not in printed and "eval default in" not in printed
    spec.write_text(spec.read_text().replace("select_episodes: 2", "select_episodes: 3"))
    assert main(["experiment", str(spec), "--out", str(out)]) == 0  # another validation size: select again
    printed = capsys.readouterr().out
    assert "select in" in printed and "eval default in" in printed
    spec.write_text(spec.read_text().replace("select_episodes: 3", "select_episodes: 3\nselect_split: train"))
    assert main(["experiment", str(spec), "--out", str(out)]) == 0  # other validation objects: select again
    printed = capsys.readouterr().out
    assert "select in" in printed and "eval default in" in printed
    assert json.loads((run / "selection.json").read_text())["split"] == "train"
    assert main(["experiment", str(spec), "--out", str(out)]) == 0  # and only once
    assert "select in" not in capsys.readouterr().out
    spec.write_text(spec.read_text().replace("select_split: train", "select_split: train\nselect_last: 2"))
    assert main(["experiment", str(spec), "--out", str(out)]) == 0  # fewer candidates: select again, among the last
    assert "select in" in capsys.readouterr().out
    selection = json.loads((run / "selection.json").read_text())
    assert [c["episode"] for c in selection["candidates"]] == [2, 3] and selection["last"] == 2
    assert main(["experiment", str(spec), "--out", str(out)]) == 0
    assert "select in" not in capsys.readouterr().out
    with pytest.raises(ValueError, match="'select_last' must be an integer >= 1"):
        parse_experiment({**VALID, "eval_episodes": 2, "select_episodes": 5, "select_last": 0})
    with pytest.raises(ValueError, match="'select_last' needs 'select_episodes'"):
        parse_experiment({**VALID, "select_last": 3})
    with pytest.raises(ValueError, match="'select_episodes' needs 'eval_episodes'"):
        parse_experiment({**VALID, "select_episodes": 5})
    with pytest.raises(ValueError, match="'select_split' must be one of default, train.*held-out"):
        parse_experiment({**VALID, "eval_episodes": 2, "select_episodes": 5, "select_split": "test"})
    with pytest.raises(ValueError, match="'select_split' needs 'select_episodes'"):
        parse_experiment({**VALID, "select_split": "train"})


def test_an_archive_selected_on_other_objects_is_not_this_experiments_evaluation(tmp_path):
    (tmp_path / "selection.json").write_text(json.dumps({"split": "default", "selected_episode": 700}))
    by_default = parse_experiment({**VALID, "eval_episodes": 2, "select_episodes": 5})
    by_train_split = parse_experiment({**VALID, "eval_episodes": 2, "select_episodes": 5, "select_split": "train"})
    assert archived_trained(by_default, tmp_path) == 700
    assert archived_trained(by_train_split, tmp_path) is None  # run again: select on the 900 objects


def test_intervals_over_seeds_match_textbook_values():
    mean, low, high = mean_interval([0.6, 0.7, 0.8])  # sd 0.1, n 3: t(0.975, 2) = 4.303
    assert mean == pytest.approx(0.7) and high - mean == pytest.approx(4.3027 * 0.1 / 3 ** 0.5, rel=1e-4)
    diff, low, high = difference_interval([0.1, 0.2, 0.3], [0.5, 0.6, 0.7])  # equal sds: Welch df = 4
    assert diff == pytest.approx(0.4) and high - diff == pytest.approx(2.7764 * (2 * 0.01 / 3) ** 0.5, rel=1e-4)
    assert difference_interval([0.5, 0.5], [0.6, 0.6]) == pytest.approx((0.1, 0.1, 0.1))
    with pytest.raises(ValueError, match="at least 2"):
        mean_interval([0.5])
