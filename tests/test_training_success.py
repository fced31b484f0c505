"""bench/training_success.py: success over episode ranges, split by object group, from a progress log."""

import csv

import pytest

from tests.bench_scripts import load_bench

bench = load_bench("training_success")


def _write_progress(path, rows):
    with (path / "progress.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["episode", "success", "object_id"])
        writer.writeheader()
        writer.writerows({"episode": e, "success": s, "object_id": o} for e, s, o in rows)


def test_ranges_count_each_group_and_the_whole(tmp_path, capsys):
    # objects 1 and 4: default; 578: a flat stick of the training split; 13: a 9 cm block of it
    assert bench.object_group(1) == "default" and bench.object_group(578) == "other flat"
    assert bench.object_group(13) == "other"
    rows = [(1, 1, 1), (2, 0, 578), (3, 1, 578), (4, 1, 4), (5, 0, 1), (6, 1, 578), (7, 1, 13)]
    _write_progress(tmp_path, rows)
    counts = bench.range_success(bench.read_progress(tmp_path), 2, 5)
    assert counts == {"all": (2, 4), "default": (1, 2), "other flat": (1, 2), "other": (0, 0)}
    assert bench.main([str(tmp_path), "--ranges", "1-6", "--ranges", "1-7"]) == 0
    out = capsys.readouterr().out
    assert "episodes 1-6: all 0.667 (4/6), default 0.667 (2/3), other flat 0.667 (2/3), other -" in out
    assert "episodes 1-7: all 0.714 (5/7), default 0.667 (2/3), other flat 0.667 (2/3), other 1.000 (1/1)" in out
    for bad in ("3000-501", "0-10", "501"):
        with pytest.raises(SystemExit):
            bench.main([str(tmp_path), "--ranges", bad])
    with pytest.raises(SystemExit):
        bench.main([str(tmp_path / "missing"), "--ranges", "1-2"])


def test_a_damaged_log_is_a_clear_error_and_a_cut_off_last_row_is_skipped(tmp_path, capsys):
    (tmp_path / "progress.csv").write_text("episode,success\n1,1\n")  # no object_id column
    with pytest.raises(SystemExit):
        bench.main([str(tmp_path), "--ranges", "1-1"])
    assert "unreadable progress log (KeyError" in capsys.readouterr().err
    (tmp_path / "progress.csv").write_text("episode,success,object_id\n1,1,4\n2,1\n")  # the last row cut off
    assert bench.main([str(tmp_path), "--ranges", "1-2"]) == 0  # skipped, as a killed learner leaves it
    captured = capsys.readouterr()
    assert "line 3: skipped its last row, cut short" in captured.err and "all 1.000 (1/1)" in captured.out
    (tmp_path / "progress.csv").write_text("episode,success,object_id\n1,x,4\n2,1,4\n")  # damage mid-log
    with pytest.raises(SystemExit):
        bench.main([str(tmp_path), "--ranges", "1-2"])
    err = capsys.readouterr().err
    assert "unreadable progress log (ValueError" in err and "line 2" in err
