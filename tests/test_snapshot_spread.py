"""bench/snapshot_spread.py: each snapshot evaluated on the same scenes, records reused, the spread against the
binomial one and the correlation with the selection's scores."""

import json
import math

import pytest

from kuka_rl.cli import main
from tests.bench_scripts import TINY_RUN_SETS, load_bench

bench = load_bench("snapshot_spread")


def test_the_spread_of_counts_is_set_against_the_binomial_one():
    s = bench.spread([180, 184, 182], 200)
    assert (s["min"], s["max"], s["mean"], s["sd"]) == (180, 184, 182, 2.0)
    assert s["pooled_rate"] == pytest.approx(0.91)
    assert s["binomial_sd"] == pytest.approx(math.sqrt(200 * 0.91 * 0.09))
    assert bench.correlation([1.0, 2.0, 3.0], [2.0, 4.0, 6.5]) > 0.99
    assert bench.correlation([1.0, 2.0, 3.0], [3.0, 2.0, 1.0]) == pytest.approx(-1.0)
    assert math.isnan(bench.correlation([1.0, 1.0], [2.0, 3.0]))


def test_a_run_s_last_snapshots_are_evaluated_once_and_their_records_reused(tmp_path, capsys):
    run, out = tmp_path / "run", tmp_path / "spread"
    assert main(["train", "--config", "config/td3.yaml", "--episodes", "3", "--out", str(run), *TINY_RUN_SETS]) == 0
    (run / "selection.json").write_text(json.dumps({"candidates": [
        {"episode": e, "successes": s} for e, s in ((1, 0), (2, 1), (3, 2))]}))
    argv = [str(run), "--split", "default", "--seed", "9", "--last", "2", "--episodes", "2", "--workers", "1",
            "--out", str(out)]
    assert bench.main(argv) == 0
    printed = capsys.readouterr().out
    assert "snapshot 1:" not in printed and "snapshot 2:" in printed and "snapshot 3:" in printed
    assert "2 snapshots, episodes 2-3, default objects, evaluation seed 9" in printed
    records = sorted(out.glob("*.json"))
    assert [r.name for r in records] == ["default_0000002_seed9.json", "default_0000003_seed9.json"]
    first = json.loads(records[0].read_text())
    assert (first["split"], first["seed"], first["episodes"]) == ("default", 9, 2)
    # a rerun reads the records: a doctored count shows that nothing was evaluated again
    first["successes"] = 2
    records[0].write_text(json.dumps(first))
    assert bench.main(argv) == 0
    assert "snapshot 2: 2/2" in capsys.readouterr().out
    # another snapshot's record under this name is not reused: it is evaluated again and overwritten
    first["checkpoint"] = "elsewhere/policy-0000002.json"
    records[0].write_text(json.dumps(first))
    assert bench.main(argv) == 0
    capsys.readouterr()
    assert json.loads(records[0].read_text())["checkpoint"].endswith("snapshots/policy-0000002.json")


def test_a_run_without_snapshots_is_refused(tmp_path):
    (tmp_path / "snapshots").mkdir()
    with pytest.raises(SystemExit, match="no snapshots"):
        bench.main([str(tmp_path), "--out", str(tmp_path / "out")])
