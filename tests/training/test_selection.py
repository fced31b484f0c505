"""Policy selection: snapshots are kept, every candidate is scored on validation scenes in the training
physics, the best (the later on a tie) becomes the selected policy file, byte-for-byte its weights."""

import importlib
import json
import shlex
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

from kuka_rl.checkpoint import load_policy
from kuka_rl.cli import main
from kuka_rl.training import selection
from kuka_rl.training.common import episode_seed
from kuka_rl.training.evaluate import EVAL_SEED_OFFSET, EvalResult

torch.set_num_threads(1)
evaluate_module = importlib.import_module("kuka_rl.training.evaluate")  # the package exports a function of that name
POLICIES = Path(__file__).resolve().parents[2] / "kuka_rl" / "assets"

SETS = ["--set", "learner_node.batch_size=4", "--set", "learner_node.warmup_steps=3",
        "--set", "learner_node.tensorboard=false", "--set", "learner_node.agent_params.hidden_sizes=[8]",
        "--set", "learner_node.snapshot_every=1", "--set", "sim_node.physics=fast"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sel") / "run"
    assert main(["train", "--config", "config/td3.yaml", "--episodes", "3", "--out", str(out), *SETS]) == 0
    return out


def test_snapshots_and_the_checkpoint_are_the_candidates(run):
    pool = selection.candidates(run)
    assert [c.episode for c in pool] == [1, 2, 3]
    assert [c.path.name for c in pool] == ["policy-0000001.json", "policy-0000002.json", "checkpoint"]


def scored(monkeypatch, scores):
    calls = []

    def fake(config, act, split, episodes, seed, *, physics, seed_offset, first_episode=0, **_):
        calls.append((split, physics, seed_offset) if not first_episode else (split, first_episode, episodes))
        return EvalResult(episodes, scores[len(calls) - 1])

    monkeypatch.setattr(selection, "evaluate_policy", fake)
    return calls


def test_the_best_candidate_wins_and_a_tie_goes_to_the_later(run, monkeypatch):
    calls = scored(monkeypatch, [2, 3, 3])
    best, _ = selection.select_policy(run, episodes=4, progress=False)
    assert best.episode == 3 and best.path.name == "checkpoint"
    assert set(calls) == {("default", "fast", selection.VALIDATION_SEED_OFFSET)}  # training objects and physics
    assert selection.VALIDATION_SEED_OFFSET not in (0, EVAL_SEED_OFFSET, 2 * EVAL_SEED_OFFSET)

    scored(monkeypatch, [3, 1, 2])
    best, _ = selection.select_policy(run, episodes=4, progress=False)
    assert best.episode == 1
    meta, agent = load_policy(run / "selected_policy.json")
    _, snapshot = load_policy(run / "snapshots" / "policy-0000001.json")
    chosen, source = agent.policy_state_dict(), snapshot.policy_state_dict()
    assert chosen.keys() == source.keys() and all(torch.equal(chosen[k], source[k]) for k in chosen)
    assert meta["counters"]["episode"] == 1 and meta["extra"]["selection"]["selected_episode"] == 1
    record = json.loads((run / "selection.json").read_text())
    assert [(c["episode"], c["successes"], c["episodes"]) for c in record["candidates"]] == [
        (1, 3, 4), (2, 1, 4), (3, 2, 4)]


def test_select_runs_for_real_and_its_policy_evaluates(run, tmp_path, capsys):
    out = tmp_path / "chosen"
    assert main(["select", str(run), "--episodes", "2", "--out", str(out)]) == 0
    assert "best of 3 candidates" in capsys.readouterr().out
    assert main(["select", str(run), "--episodes", "1", "--last", "2", "--out", str(out)]) == 0
    assert "best of 2 candidates" in capsys.readouterr().out
    assert [c["episode"] for c in json.loads((tmp_path / "selection.json").read_text())["candidates"]] == [2, 3]
    assert main(["evaluate", "--checkpoint", str(out.with_suffix(".json")), "--split", "default",
                 "--episodes", "1"]) == 0
    with pytest.raises(SystemExit) as exc:
        main(["select", str(tmp_path / "nothing")])
    assert exc.value.code == 2 and "not a run directory" in capsys.readouterr().err
    broken = tmp_path / "broken"
    (broken / "snapshots").mkdir(parents=True)
    (broken / "snapshots" / "policy-0000001.json").write_text("{not json")
    with pytest.raises(SystemExit) as exc:
        main(["select", str(broken)])
    assert exc.value.code == 2 and "policy-0000001.json' is unreadable" in capsys.readouterr().err


def test_export_of_a_run_ships_its_selected_snapshot_with_its_evaluations(run, tmp_path, monkeypatch, capsys):
    scored(monkeypatch, [3, 1, 2])  # snapshot 1 wins: the export must not ship the final checkpoint
    selection.select_policy(run, episodes=4, progress=False)
    monkeypatch.undo()
    record = run / "eval_default.json"
    assert main(["evaluate", "--checkpoint", str(run / "selected_policy.json"), "--split", "default",
                 "--episodes", "1", "--json", str(record)]) == 0
    try:
        out = tmp_path / "shipped"
        assert main(["export", "--checkpoint", str(run), "--out", str(out), "--note", "n"]) == 0
        meta, agent = load_policy(out.with_suffix(".json"))
        _, snapshot = load_policy(run / "snapshots" / "policy-0000001.json")
        shipped, chosen = agent.policy_state_dict(), snapshot.policy_state_dict()
        assert all(torch.equal(shipped[k], chosen[k]) for k in chosen)
        assert meta["counters"]["episode"] == 1 and meta["extra"]["selection"]["selected_episode"] == 1
        assert meta["extra"]["evaluations"]["default"]["trained_episodes"] == 1 and meta["extra"]["note"] == "n"
    finally:
        record.unlink()
        (run / "selected_policy.json").unlink()
        (run / "selected_policy.safetensors").unlink()


def test_validation_uses_the_runs_own_training_objects(tmp_path, monkeypatch):
    run = tmp_path / "train_split"
    assert main(["train", "--config", "config/td3.yaml", "--episodes", "1", "--out", str(run), *SETS,
                 "--set", "sim_node.objects=train"]) == 0
    calls = scored(monkeypatch, [1, 1])
    selection.select_policy(run, episodes=2, progress=False)
    assert {split for split, _, _ in calls} == {"train"}  # a 900-object run is validated on those objects
    assert json.loads((run / "selection.json").read_text())["split"] == "train"


def test_finalists_play_fresh_scenes_and_both_rounds_decide(run, monkeypatch):
    calls = scored(monkeypatch, [3, 2, 1, 0, 4])  # round 1: episodes 1, 2, 3; final: episodes 1, 2
    best, pool = selection.select_policy(run, episodes=4, finalists=2, final_episodes=5, progress=False)
    assert calls[3:] == [("default", 4, 5), ("default", 4, 5)]  # the final round starts after round 1's scenes
    assert best.episode == 2  # 2 + 4 beats 3 + 0: the round-1 leader drew easy scenes
    assert [(c.episode, c.final_successes, c.final_episodes) for c in pool] == [(1, 0, 5), (2, 4, 5), (3, 0, 0)]
    record = json.loads((run / "selection.json").read_text())
    assert record["selected_episode"] == 2 and record["finalists"] == 2 and record["final_episodes"] == 5
    with pytest.raises(ValueError, match="go together"):
        selection.select_policy(run, episodes=4, finalists=2, progress=False)


def test_a_tie_over_both_rounds_goes_to_the_later_snapshot(run, monkeypatch):
    scored(monkeypatch, [3, 3, 1, 2, 2])  # finalists: episodes 2 and 1, both 5 in all
    best, _ = selection.select_policy(run, episodes=4, finalists=2, final_episodes=4, progress=False)
    assert best.episode == 2


def test_the_final_round_plays_scenes_the_first_round_did_not(run, monkeypatch):
    seeds = []

    def fake_rollout(env, act, *, seed, reset_policy):
        seeds.append(seed)
        return SimpleNamespace(success=True, object_id=1), None

    monkeypatch.setattr(evaluate_module, "rollout", fake_rollout)
    selection.select_policy(run, episodes=3, finalists=1, final_episodes=2, progress=False)
    first, final = seeds[:9], seeds[9:]
    assert len(set(first)) == 3 and first == first[:3] * 3  # every candidate on the same three scenes
    assert final == [episode_seed(selection.VALIDATION_SEED_OFFSET, e) for e in (3, 4)]
    assert not set(final) & set(first)


def _mixed_run(run, directory):
    """An untrained snapshot (episode 1) and the shipped policy (episode 2)."""
    (directory / "snapshots").mkdir(parents=True)
    for episode, source in ((1, run / "snapshots" / "policy-0000001"), (2, POLICIES / "shipped_policy")):
        meta = json.loads(source.with_suffix(".json").read_text())
        meta["counters"]["episode"] = episode
        meta["file"]["name"] = f"policy-{episode:07d}.safetensors"
        (directory / "snapshots" / f"policy-{episode:07d}.json").write_text(json.dumps(meta))
        shutil.copy(source.with_suffix(".safetensors"), directory / "snapshots" / f"policy-{episode:07d}.safetensors")
    return directory


def test_worker_processes_score_as_one_process_does(run, tmp_path, capsys):
    mixed = _mixed_run(run, tmp_path / "mixed")
    records = []
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}" / "chosen"
        out.parent.mkdir()
        assert main(["select", str(mixed), "--episodes", "3", "--finalists", "1", "--final-episodes", "2",
                     "--workers", workers, "--out", str(out)]) == 0
        assert "(episode 2)" in capsys.readouterr().out
        records.append(json.loads((out.parent / "selection.json").read_text()))
    assert records[0]["candidates"] == records[1]["candidates"]
    assert [(c["episodes"], c["final_episodes"]) for c in records[0]["candidates"]] == [(3, 0), (3, 2)]
    assert records[0]["candidates"][1]["successes"] > records[0]["candidates"][0]["successes"]


def test_a_worker_that_cannot_load_its_snapshot_is_a_clear_error(run, tmp_path, capsys):
    broken = _mixed_run(run, tmp_path / "broken")
    (broken / "snapshots" / "policy-0000002.safetensors").write_bytes(b"not weights")
    with pytest.raises(SystemExit) as exc:
        main(["select", str(broken), "--episodes", "1", "--workers", "2"])
    assert exc.value.code == 2 and "kuka_rl select: error:" in capsys.readouterr().err


def test_split_validates_a_default_run_on_the_900_objects_and_never_on_the_held_out_ones(run, monkeypatch, capsys):
    calls = scored(monkeypatch, [1, 1, 1])
    selection.select_policy(run, episodes=2, split="train", progress=False)
    assert {split for split, _, _ in calls} == {"train"}
    assert json.loads((run / "selection.json").read_text())["split"] == "train"
    with pytest.raises(ValueError, match="held-out objects play no part"):
        selection.select_policy(run, episodes=2, split="test", progress=False)
    with pytest.raises(SystemExit) as exc:
        main(["select", str(run), "--split", "test"])
    assert exc.value.code == 2 and "invalid choice: 'test'" in capsys.readouterr().err


COPY_SNAPSHOTS = """
import os, shutil, sys, time, pathlib
source, run, marks = map(pathlib.Path, sys.argv[1:4])
(run / "snapshots").mkdir(parents=True)
for n in (1, 2):  # as the learner writes them: weights, then the sidecar, each by an atomic rename
    for suffix in (".safetensors", ".json"):
        name = f"policy-{n:07d}{suffix}"
        shutil.copy(source / name, run / name)
        os.replace(run / name, run / "snapshots" / name)
    deadline = time.monotonic() + 120
    while not (marks / f"scored-{n}").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
"""


def test_snapshots_are_scored_while_the_training_runs_and_not_again(run, tmp_path, monkeypatch):
    calls, marks = [], tmp_path / "marks"
    marks.mkdir()

    def fake_score(path, split, episodes, seed, first_episode):
        episode = json.loads(path.read_text())["counters"]["episode"]
        calls.append((path.name, first_episode))
        (marks / f"scored-{episode}").touch()  # the training goes on to its next snapshot once this one is scored
        return episode, episodes, "default", "fast"

    monkeypatch.setattr(selection, "_score", fake_score)
    target = tmp_path / "followed"
    command = [sys.executable, "-c", COPY_SNAPSHOTS, str(run / "snapshots"), str(target), str(marks)]
    code, known = selection.score_during(command, [target], None, 4, 0, progress=False, poll_s=0.05, nice=0)
    assert code == 0 and calls == [("policy-0000001.json", 0), ("policy-0000002.json", 0)]
    assert sorted(score[0] for score in known.values()) == [1, 2]
    best, pool = selection.select_policy(target, episodes=4, progress=False, known=known)
    assert len(calls) == 2 and best.episode == 2  # nothing scored twice
    assert [(c.episode, c.successes) for c in pool] == [(1, 1), (2, 2)]
    code, _ = selection.score_during([sys.executable, "-c", "raise SystemExit(3)"], [tmp_path / "none"], None, 4, 0,
                                     progress=False, poll_s=0.05, nice=0)
    assert code == 3


def test_select_during_a_training_selects_what_select_afterwards_does(tmp_path, capsys):
    followed = tmp_path / "followed"
    train = shlex.join([sys.executable, "-m", "kuka_rl.cli", "train", "--config", "config/td3.yaml", "--episodes",
                        "3", "--out", str(followed), *SETS])
    select = [sys.executable, "-m", "kuka_rl.cli", "select", str(followed), "--episodes", "2", "--finalists", "1",
              "--final-episodes", "1"]
    done = subprocess.run([*select, "--during", train], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr  # its own process: --during lowers its priority for good
    during = json.loads((followed / "selection.json").read_text())
    assert main(["select", str(followed), "--episodes", "2", "--finalists", "1", "--final-episodes", "1"]) == 0
    assert json.loads((followed / "selection.json").read_text()) == during
    assert [c["episode"] for c in during["candidates"]] == [1, 2, 3]
    capsys.readouterr()
    done = subprocess.run([*select, "--during", f"{shlex.quote(sys.executable)} -c 'exit(4)'"], capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 4 and "exited with 4; nothing selected" in done.stderr
    for bad, message in (("", "needs a command"), ("no-such-program-here x", "not a program"), ("'open", "quotation")):
        with pytest.raises(SystemExit) as exc:
            main(["select", str(tmp_path / "x"), "--during", bad])
        assert exc.value.code == 2 and message in capsys.readouterr().err
    marker = tmp_path / "trained"  # a selection that would fail afterwards fails before the training starts
    with pytest.raises(SystemExit) as exc:
        main(["select", str(tmp_path / "x"), "--finalists", "2", "--during", f"touch {marker}"])
    assert exc.value.code == 2 and "go together" in capsys.readouterr().err and not marker.exists()


@pytest.fixture()
def no_scoring(monkeypatch):
    def refuse(*_, **__):
        raise AssertionError("scored before its outputs were checked")

    monkeypatch.setattr(selection, "_score_all", refuse)


def test_every_output_is_checked_before_any_scoring_or_training(run, tmp_path, no_scoring, capsys):
    (tmp_path / "afile").touch()
    (tmp_path / "taken").mkdir()
    (tmp_path / "in_the_way" / "selection.json").mkdir(parents=True)
    cases = [("", "names no file"), (str(tmp_path), "is a folder; give a policy path without suffix"),
             (str(tmp_path / "afile" / "sel"), "is not a folder"),
             (str(tmp_path / "in_the_way" / "sel"), "selection.json' is a directory")]
    if Path("/proc/self").is_dir():  # root may write anywhere os.access can tell, but not make a folder in /proc
        cases.append(("/proc/qa/sel", "cannot write in '/proc'"))
    for out, message in cases:
        with pytest.raises(SystemExit) as exc:
            main(["select", str(run), "--episodes", "1", "--out", out])
        err = capsys.readouterr().err
        assert exc.value.code == 2 and "--out" in err and message in err, (out, err)
    marker = tmp_path / "trained"
    with pytest.raises(SystemExit) as exc:
        main(["select", str(tmp_path / "new"), "--out", str(tmp_path / "afile" / "sel"), "--during", f"touch {marker}"])
    assert exc.value.code == 2 and "is not a folder" in capsys.readouterr().err and not marker.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "in_the_way", "taken"]  # nothing left behind


def test_a_run_named_twice_is_refused(run, tmp_path, no_scoring, capsys):
    for again in (f"{run}/", str(run / "snapshots" / "..")):
        with pytest.raises(SystemExit) as exc:
            main(["select", str(run), again, "--episodes", "1", "--out", str(tmp_path / "sel")])
        assert exc.value.code == 2 and "names the same folder as" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
