"""bench/physics_fidelity.py end to end on two scenes: a learnt policy plays the env its config describes (the
shipped policy needs the footprint features), and the JSON holds each policy's outcomes in every profile."""

import importlib
import json
import sys
from pathlib import Path

import pytest

from kuka_rl.checkpoint import SHIPPED_POLICY
from kuka_rl.training.evaluate import load_acting_policy

REPO = Path(__file__).resolve().parents[1]


def _bench_module():
    """Imported by name from bench/, so the bench's worker processes find its functions."""
    if str(REPO / "bench") not in sys.path:
        sys.path.insert(0, str(REPO / "bench"))
    return importlib.import_module("physics_fidelity")


def test_the_shipped_policy_plays_both_profiles_on_the_same_scenes(tmp_path):
    config, _, _ = load_acting_policy(SHIPPED_POLICY)
    assert config.sim.include_object_footprint, "the check needs a policy with features beyond the default ones"
    out = tmp_path / "fidelity.json"
    assert _bench_module().main(["--scenes", "2", "--policies", "shipped,scripted", "--workers", "1",
                          "--baseline-shift", "0", "--json", str(out)]) == 0
    summaries = {s["policy"]: s for s in json.loads(out.read_text())["policies"]}
    assert set(summaries) == {"shipped", "scripted"}
    for summary in summaries.values():
        assert summary["scenes"] == 2
        assert [v["variant"] for v in summary["variants"]] == ["exact", "fast"]
        assert all(len(v["outcomes"]) == 2 for v in summary["variants"])


def test_candidates_take_profile_names_and_scale_ranges():
    bench = _bench_module()
    from kuka_rl.envs.physics import PROFILES

    assert bench.parse_candidate("fast_randomized") == PROFILES["fast_randomized"]
    profile = bench.parse_candidate("solver_iterations=30,object_mass_scale=0.5:3")
    assert profile.solver_iterations == 30 and profile.object_mass_scale == (0.5, 3.0)
    assert profile.object_friction_scale == (1.0, 1.0) and profile.randomizes_objects
    assert bench.profile_label(profile) == "solver_iterations=30,object_mass_scale=(0.5, 3.0)"
    for bad, message in (("object_mass_scale=0.5", "must be LOW:HIGH"), ("object_mass_scale=3:0.5", "low <= high")):
        with pytest.raises(ValueError, match=message):
            bench.parse_candidate(bad)


def test_policy_objects_moves_a_learnt_policy_to_another_object_set():
    """`--policy-objects test`: the shipped policy plays the held-out objects with its own features, the
    scripted policy keeps `--objects`."""
    bench = _bench_module()
    from kuka_rl.envs.objects import resolve_object_ids
    from kuka_rl.envs.physics import PROFILES

    config, agent, _ = load_acting_policy(SHIPPED_POLICY)
    bench._WORKER["agents"] = {"shipped": (config, agent)}
    try:
        envs = {"own": bench._make_env("shipped", "default", PROFILES["fast"]),
                "held-out": bench._make_env("shipped", "default", PROFILES["fast"], "test"),
                "scripted": bench._make_env("scripted", "default", PROFILES["fast"], "test")}
    finally:
        bench._WORKER.pop("agents")
    try:
        assert envs["own"].object_ids == resolve_object_ids(config.sim.objects)
        assert envs["held-out"].object_ids == resolve_object_ids("test")
        assert envs["held-out"].include_object_silhouette == config.sim.include_object_silhouette
        assert envs["scripted"].object_ids == resolve_object_ids("default")
    finally:
        for env in envs.values():
            env.close()


def test_a_bad_policy_object_set_is_refused_before_any_scene(capsys):
    with pytest.raises(SystemExit) as stop:
        _bench_module().main(["--scenes", "2", "--policies", "shipped", "--policy-objects", "nothing"])
    assert stop.value.code == 2
    assert "unknown object set 'nothing'" in capsys.readouterr().err
