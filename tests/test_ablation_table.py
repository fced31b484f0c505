"""bench/ablation_table.py: rows from runner results files, differences from the full recipe over seeds."""

import json

from tests.bench_scripts import load_bench

table = load_bench("ablation_table")


def _results(default: list[float], test: list[float], to_90: float | None, unfinished: int = 0) -> dict:
    runs = {str(i): {"complete": True, "eval": {"default": {"success_rate": d}, "test": {"success_rate": t}}}
            for i, (d, t) in enumerate(zip(default, test, strict=True))}
    runs.update({str(len(runs) + k): {"complete": False} for k in range(unfinished)})
    summary = {"seeds_complete": len(default), "episodes_to_50_mean": 100.0, "episodes_to_50_reached": len(default),
               "episodes_to_90_mean": to_90, "episodes_to_90_reached": 0 if to_90 is None else 1}
    return {"methods": {"recipe": {"summary": summary, "runs": runs}}}


def test_rows_show_means_and_differences_from_the_recipe(tmp_path, capsys, monkeypatch):
    full = _results([0.9, 0.92, 0.94], [0.8, 0.8, 0.8], 400.0)
    worse = _results([0.7, 0.72], [0.8, 0.82], None, unfinished=1)
    assert table.row("recipe", full, None) == "| recipe | 3 | 100 / 400 (1 of 3) | 0.920 ± 0.020 | 0.800 ± 0.000 |"
    line = table.row("no_x", worse, full)
    assert line.startswith("| no_x | 2 | 100 / never | 0.710 ± 0.014 (-0.210 [")
    assert "0.810 ± 0.014 (+0.010 [" in line
    lonely = _results([0.5], [0.5], None)
    assert "(" not in table.row("one_seed", lonely, full).split("|", 4)[4]  # one seed: no interval
    for name, data in (("recipe", full), ("no_x", worse)):
        (tmp_path / f"{name}.json").write_text(json.dumps(data))
    monkeypatch.setattr("sys.argv", ["ablation_table.py", str(tmp_path / "recipe.json"), str(tmp_path / "no_x.json")])
    assert table.main() == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("| variant |") and out[2].startswith("| recipe | 3") and out[3].startswith("| no_x | 2")
