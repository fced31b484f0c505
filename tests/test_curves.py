"""Curve archives: a run's plotted columns survive archiving (integers exactly, the rest rounded), the
evaluation records travel with them, and kuka_rl plot reads an archive as it reads the run."""

import csv
import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from kuka_rl.cli import main
from kuka_rl.curves import ARCHIVED_PROGRESS, archive_run, archive_runs
from kuka_rl.plots import read_progress
from tests.test_plots import _fake_run


@pytest.fixture()
def runs(tmp_path):
    for method, seed in (("ddpg", 0), ("ddpg", 1), ("td3", 0)):
        (tmp_path / "exp" / method).mkdir(parents=True, exist_ok=True)
        _fake_run(tmp_path / "exp" / method / f"seed{seed}", n=60, seed=seed)
    (tmp_path / "exp" / "ddpg" / "seed0" / "eval_test.json").write_text(json.dumps({"successes": 7}))
    (tmp_path / "exp" / "ddpg" / "seed0" / "selection.json").write_text(json.dumps({"selected_episode": 3}))
    return tmp_path / "exp"


def test_an_archive_keeps_the_curves_and_records(runs, tmp_path):
    run = runs / "ddpg" / "seed0"
    target = archive_run(run, tmp_path / "arch")
    assert target.name == ARCHIVED_PROGRESS and gzip.decompress(target.read_bytes()).startswith(b"episode,reward")
    original, archived = read_progress(run), read_progress(tmp_path / "arch")
    for column in ("episode", "success", "object_id"):
        np.testing.assert_array_equal(archived[column], original[column])
    np.testing.assert_allclose(archived["final_rel_x"], original["final_rel_x"], atol=5e-4)
    np.testing.assert_allclose(archived["extrinsic_reward"], original["extrinsic_reward"], rtol=1e-3)
    np.testing.assert_allclose(archived["wall_s"], original["wall_s"], atol=0.05)
    assert json.loads((tmp_path / "arch" / "eval_test.json").read_text()) == {"successes": 7}
    assert (tmp_path / "arch" / "selection.json").is_file()
    assert not (tmp_path / "arch" / "progress.csv").exists()
    assert target.read_bytes() == archive_run(run, tmp_path / "again").read_bytes()  # reproducible bytes


def test_archive_cli_keeps_the_method_layout_and_plot_reads_it(runs, tmp_path, capsys):
    paths = [str(runs / m / s) for m, s in (("ddpg", "seed0"), ("ddpg", "seed1"), ("td3", "seed0"))]
    assert main(["archive", *paths, "--out", str(tmp_path / "curves")]) == 0
    assert capsys.readouterr().out.count(ARCHIVED_PROGRESS) == 3
    archived = [str(tmp_path / "curves" / m / s) for m, s in (("ddpg", "seed0"), ("ddpg", "seed1"), ("td3", "seed0"))]
    assert main(["plot", *archived, "--group", "--figures", "curves,objects", "--out", str(tmp_path / "png")]) == 0
    assert sorted(p.name for p in (tmp_path / "png").iterdir()) == [
        "ddpg_objects.png", "td3_objects.png", "training_curves.png"]


def test_archive_refuses_what_it_cannot_keep(runs, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["archive", str(tmp_path / "nothing"), "--out", str(tmp_path / "a")])
    assert exc.value.code == 2 and "not a run directory" in capsys.readouterr().err
    empty = tmp_path / "empty" / "m" / "seed0"
    empty.mkdir(parents=True)
    with pytest.raises(ValueError, match="no progress.csv to archive"):
        archive_run(empty, tmp_path / "b")
    with (empty / "progress.csv").open("w", newline="") as f:
        csv.writer(f).writerow(["episode", "reward"])
    with pytest.raises(ValueError, match="lacks columns"):
        archive_run(empty, tmp_path / "b")
    other = tmp_path / "other" / "ddpg" / "seed0"
    other.mkdir(parents=True)
    with pytest.raises(ValueError, match="share their method and seed folder"):
        archive_runs([runs / "ddpg" / "seed0", other], tmp_path / "c")


def test_rearchiving_drops_records_the_run_no_longer_has_and_a_broken_archive_is_a_clear_error(runs, tmp_path):
    run = runs / "ddpg" / "seed0"
    (run / "wallclock.json").write_text(json.dumps({"seconds": 12.5}))
    archive_run(run, tmp_path / "arch")
    assert json.loads((tmp_path / "arch" / "wallclock.json").read_text()) == {"seconds": 12.5}
    (run / "eval_test.json").unlink()  # evaluated again later, say: the old record must not linger
    archive_run(run, tmp_path / "arch")
    assert not (tmp_path / "arch" / "eval_test.json").exists()
    assert not list((tmp_path / "arch").glob("*.partial"))
    target = tmp_path / "arch" / ARCHIVED_PROGRESS
    target.write_bytes(target.read_bytes()[:40])  # truncated
    with pytest.raises(ValueError, match="is unreadable"):
        read_progress(tmp_path / "arch")
    target.write_bytes(b"garbage, not gzip")
    with pytest.raises(ValueError, match="is unreadable"):
        read_progress(tmp_path / "arch")


def test_archiving_a_run_whose_writer_was_killed_mid_row_keeps_the_complete_rows(runs, tmp_path, capsys):
    run = runs / "ddpg" / "seed0"
    with (run / "progress.csv").open("a") as f:
        f.write("61,0,0,1,0.01,-")  # what a learner killed mid-write leaves
    archive_run(run, tmp_path / "arch")
    assert "line 62: skipped its last row" in capsys.readouterr().err
    np.testing.assert_array_equal(read_progress(tmp_path / "arch")["episode"], np.arange(1, 61))


def test_archive_checks_every_run_and_target_before_it_writes_any(runs, tmp_path, capsys, monkeypatch):
    good, empty = runs / "ddpg" / "seed0", tmp_path / "empty" / "m" / "seed0"
    empty.mkdir(parents=True)
    arch, taken = tmp_path / "arch", tmp_path / "taken"
    taken.mkdir()
    (taken / "td3").touch()  # where the second run's <method> folder goes
    for argv, out, message in (([good, empty], arch, "no progress.csv to archive"),
                               ([good, runs / "td3" / "seed0"], taken, "td3' is not a folder"),
                               ([good, f"{good}/"], arch, "names the same folder as")):
        with pytest.raises(SystemExit) as exc:
            main(["archive", *map(str, argv), "--out", str(out)])
        assert exc.value.code == 2 and message in capsys.readouterr().err
        assert not arch.exists() and [p.name for p in taken.iterdir()] == ["td3"]  # nothing written
    monkeypatch.chdir(tmp_path / "empty")
    with pytest.raises(SystemExit) as exc:
        main(["archive", str(good), "--out", ""])
    assert exc.value.code == 2 and "--out '' names no folder" in capsys.readouterr().err
    assert sorted(p.name for p in Path().iterdir()) == ["m"]
