"""bench/baseline_table.py: per-run rows and group means from archived run folders."""

import gzip
import json
from pathlib import Path

import pytest

from tests.bench_scripts import load_bench

table = load_bench("baseline_table")


def _run(folder: Path, successes: list[int], default: float, test: float, packed: bool = False) -> Path:
    folder.mkdir(parents=True)
    text = "episode,success,wall_s\n" + "".join(f"{i + 1},{s},{0.5 * (i + 1)}\n" for i, s in enumerate(successes))
    if packed:
        (folder / "progress.csv.gz").write_bytes(gzip.compress(text.encode()))
    else:
        (folder / "progress.csv").write_text(text)
    for split, rate in (("default", default), ("test", test)):
        (folder / f"eval_{split}.json").write_text(json.dumps({"success_rate": rate, "interval_95": [rate - 0.05,
                                                                                                     rate + 0.05]}))
    return folder


def test_rows_and_means_compare_the_first_group_with_the_others(tmp_path, capsys):
    learns = [0] * 100 + [1] * 100  # running 100-episode mean: 0.5 at episode 150, 0.9 at 190
    flat = [0, 1] * 100  # 0.5 from episode 100 on, never 0.9
    a = [_run(tmp_path / "a" / f"seed{k}", learns, 0.90 + 0.01 * k, 0.85, packed=k == 1) for k in range(3)]
    b = [_run(tmp_path / "b" / f"seed{k}", flat, 0.50 + 0.02 * k, 0.40 + 0.01 * k) for k in range(2)]
    args = ["--group", "mine", *map(str, a), "--group", "theirs", *map(str, b)]
    assert table.main(args) == 0
    lines = capsys.readouterr().out.splitlines()
    mine = [line for line in lines if line.startswith("| mine | seed")]
    assert len(mine) == 3 and all("| 150 / 190 |" in line for line in mine)
    assert "0.00 0.00" not in mine[0] and mine[0].split("|")[3].split() == ["0.00", "1.00"]
    assert "| 0.910 [0.860, 0.960] | 0.850 [0.800, 0.900] | 100 s |" in mine[1]
    theirs = [line for line in lines if line.startswith("| theirs | seed")]
    assert len(theirs) == 2 and all("| 100 / never |" in line for line in theirs)
    summary = {line.split("|")[1].strip(): line for line in lines if line.startswith(("| mine |", "| theirs |"))
               and "seed" not in line.split("|")[2]}
    assert summary["mine"].startswith("| mine | 0.910 ± 0.010 | 0.850 ± 0.000 | 190 (3 of 3) |")
    assert "| 0.510 ± 0.014 (+0.400 [" in summary["theirs"] and "never (0 of 2)" in summary["theirs"]


def test_bad_arguments_are_refused_with_a_message(tmp_path, capsys):
    with pytest.raises(SystemExit):
        table.main(["--group", "mine", str(tmp_path / "absent")])
    assert "not a folder" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        table.main(["--group", "alone"])
    assert "no run folders" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit, match="no progress.csv"):
        table.main(["--group", "mine", str(tmp_path / "empty")])
