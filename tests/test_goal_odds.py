"""bench/goal_odds.py: the chance that fresh evaluations all meet a per-seed goal."""

import json

import pytest

from tests.bench_scripts import load_bench

bench = load_bench("goal_odds")


def _evaluations(tmp_path, counts, episodes=200):
    paths = []
    for i, successes in enumerate(counts):
        path = tmp_path / f"eval_{i}.json"
        path.write_text(json.dumps({"successes": successes, "episodes": episodes}))
        paths.append(path)
    return paths


def test_pooled_counts_sum_and_refuse_mixed_sizes(tmp_path):
    assert bench.pooled_counts(_evaluations(tmp_path, [188, 192, 182])) == (562, 600, 200)
    (tmp_path / "small").mkdir()
    mixed = _evaluations(tmp_path / "small", [1], 2) + _evaluations(tmp_path, [5], 10)
    with pytest.raises(ValueError, match="differ in size"):
        bench.pooled_counts(mixed)


def test_the_binomial_chances_are_exact_on_a_small_case():
    # two episodes, both needed, rate 1/2: one evaluation 1/4, two of them 1/16
    assert bench.chance_all_meet(0.5, 2, 2, 1) == pytest.approx(0.25)
    assert bench.chance_all_meet(0.5, 2, 2, 2) == pytest.approx(0.0625)
    rate = bench.rate_for_chance(0.25, 2, 2, 2)  # rate**4 >= 1/4 from rate = 1/sqrt(2)
    assert rate == pytest.approx(2 ** -0.5, abs=1e-4)


def test_the_posterior_chance_tends_to_the_point_chance_with_many_episodes():
    point = bench.chance_all_meet(0.94, 186, 200, 3)
    assert bench.predictive_chance(940_000, 1_000_000, 186, 200, 3) == pytest.approx(point, abs=2e-3)
    # few episodes: the unknown rate pulls a likely goal down
    assert bench.predictive_chance(19, 20, 186, 200, 3) < bench.chance_all_meet(0.95, 186, 200, 3)


def test_main_prints_the_odds_and_refuses_a_goal_past_the_evaluation(tmp_path, capsys):
    paths = [str(p) for p in _evaluations(tmp_path, [188, 192, 182])]
    assert bench.main([*paths, "--need", "186"]) == 0
    out = capsys.readouterr().out
    assert "pooled: 562/600 = 0.937; goal: >= 186/200 on each of 3" in out
    assert "all 3 with p = 0.36" in out and "true rate needed for all 3: 0.941 (even odds)" in out
    with pytest.raises(SystemExit):
        bench.main([*paths, "--need", "201"])
    assert "--need must be in 1..200" in capsys.readouterr().err
