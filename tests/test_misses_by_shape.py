"""bench/misses_by_shape.py: per-object misses pooled over evaluation records and grouped by mesh size."""

import json

import pytest

from tests.bench_scripts import load_bench

bench = load_bench("misses_by_shape")


def _record(tmp_path, name: str, per_object: dict) -> str:
    path = tmp_path / name
    path.write_text(json.dumps({"successes": 0, "episodes": 0, "per_object": per_object}))
    return str(path)


def test_misses_pool_over_records_and_flat_objects_land_in_the_lowest_quartile(tmp_path, capsys):
    # held-out objects: 350 is a 1 cm stick, 100 a 9 cm block (their meshes, as the env loads them)
    assert bench.sorted_extents(350)[0] < 0.015 and bench.sorted_extents(100)[0] > 0.09
    first = _record(tmp_path, "a.json", {"350": [0, 3], "100": [4, 4], "200": [1, 2]})
    second = _record(tmp_path, "b.json", {"350": [1, 2], "100": [3, 4], "460": [2, 2]})
    episodes, misses = bench.pooled_counts([first, second])
    assert episodes == {350: 5, 100: 8, 200: 2, 460: 2} and misses == {350: 4, 100: 1, 200: 1, 460: 0}
    assert bench.main([first, second, "--top", "2"]) == 0
    out = capsys.readouterr().out
    assert "4 objects, 6/17 episodes missed" in out
    assert out.index("object  350: missed 4/5") < out.index("object  100: missed 1/8")
    smallest = next(line for line in out.splitlines() if line.startswith("smallest side"))
    assert smallest.split(";")[0].endswith("4/5 = 0.800")  # the stick alone in the flattest quartile
    assert len(smallest.split(";")) == 4


@pytest.mark.parametrize(("content", "message"), [
    ('{"methods": {}}', "not an evaluation record"),
    ("not json", "cannot read an evaluation record"),
    ('{"per_object": {"350": [1]}}', "expected \\[successes, episodes\\]"),
    ('{"per_object": {"x": [1, 2]}}', "expected \\[successes, episodes\\]"),
    ('{"per_object": {"350": [3, 2]}}', "3 successes of 2 episodes"),
])
def test_a_malformed_record_is_refused_by_name(tmp_path, content, message):
    path = tmp_path / "record.json"
    path.write_text(content)
    with pytest.raises(SystemExit, match=message):
        bench.pooled_counts([str(path)])


def test_a_missing_file_an_unknown_object_and_a_bad_flag_are_refused(tmp_path):
    with pytest.raises(SystemExit, match="cannot read an evaluation record"):
        bench.pooled_counts([str(tmp_path / "absent.json")])
    with pytest.raises(SystemExit, match="no random_urdfs mesh"):
        bench.main([_record(tmp_path, "a.json", {"99999": [0, 1]})])
    with pytest.raises(SystemExit, match="no episodes"):
        bench.main([_record(tmp_path, "b.json", {})])
    with pytest.raises(SystemExit):
        bench.main([_record(tmp_path, "c.json", {"350": [0, 1]}), "--top", "-1"])
