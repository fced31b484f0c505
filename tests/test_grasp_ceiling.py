"""bench/grasp_ceiling.py: the aimed controller, the search grid, and a search that rescues a missed scene."""

import math

import numpy as np
import pytest

from kuka_rl.envs.scripted import scripted_action
from kuka_rl.task import DA, feature_names
from kuka_rl.training.evaluate import evaluate
from tests.bench_scripts import load_bench

ceiling = load_bench("grasp_ceiling")

NAMES = feature_names(False, True)


def test_unaimed_it_is_the_footprint_controller_and_an_offset_or_a_turn_moves_its_target():
    rng = np.random.default_rng(0)
    for _ in range(50):
        features = rng.uniform(-0.1, 0.1, len(NAMES)).astype(np.float32)
        angle = rng.uniform(-math.pi, math.pi)
        features[NAMES.index("footprint_axis_sin2")], features[NAMES.index("footprint_axis_cos2")] = (
            math.sin(angle), math.cos(angle))
        plain = ceiling.aimed_controller(NAMES, (0.0, 0.0), 0.0)(features)
        np.testing.assert_allclose(plain, scripted_action(features, True, NAMES), atol=1e-6)
        moved = ceiling.aimed_controller(NAMES, (0.012, 0.0), 0.0)(features)
        assert moved[0] >= plain[0] and moved[1] == plain[1]
    features = np.zeros(len(NAMES), dtype=np.float32)
    features[NAMES.index("footprint_axis_cos2")] = -1.0  # gripper already square: no turn
    assert ceiling.aimed_controller(NAMES, (0.0, 0.0), 0.0)(features)[2] == 0.0
    turned = ceiling.aimed_controller(NAMES, (0.0, 0.0), 0.1)(features)[2]  # within one step's reach
    assert turned == pytest.approx(-0.1 / DA)


def test_the_grid_starts_at_the_centre_and_covers_offsets_times_yaws():
    grid = ceiling.search_grid(4, 0.01)
    assert len(grid) == 36 and grid[0] == ((0.0, 0.0), 0.0)
    assert {offset for offset, _ in grid} == {(a, b) for a in (0.0, -0.01, 0.01) for b in (0.0, -0.01, 0.01)}
    assert sorted({yaw for _, yaw in grid}) == pytest.approx([0.0, math.pi / 4, math.pi / 2, 3 * math.pi / 4])


def test_the_search_rescues_a_scene_the_shipped_policy_misses(capsys):
    """Scene 6 of the default objects' evaluation (seed 0): the shipped policy misses it, the search grasps it."""
    assert ceiling.main(["--episodes", "7", "--yaws", "2"]) == 0
    out = capsys.readouterr().out
    assert "6/7 = 0.857" in out and "scene    6:" in out
    assert "rescued by the search: 1 of 1 missed scenes" in out and "policy or search: 7/7 = 1.000" in out


def test_an_object_search_covers_exactly_its_scenes_grasped_or_not(capsys):
    """Default objects, seed 0: object 1 is in scenes 0, 1 and 5 of the first six (each found by its reset)."""
    checkpoint = str(ceiling.DEFAULT_CHECKPOINT)
    assert ceiling.scenes_of_object(checkpoint, "default", 6, 0, 1) == [0, 1, 5]
    assert evaluate(checkpoint, "default", 6, 0).per_object[1][1] == 3  # the scenes kuka_rl evaluate plays
    assert ceiling.main(["--object", "1", "--episodes", "6", "--yaws", "1"]) == 0
    out = capsys.readouterr().out
    assert "object 1 on default (seed 0, exact physics): 3 of 6 scenes, 9 grasps each" in out
    counts = [int(line.split(":")[1].split("/")[0]) for line in out.splitlines() if line.startswith("  scene ")]
    assert len(counts) == 3 and f"grasping poses: {sum(counts)}/27 = " in out
    assert f"scenes with a grasping pose: {sum(c > 0 for c in counts)} of 3" in out


def test_an_object_outside_the_split_is_refused():
    with pytest.raises(SystemExit) as stop:
        ceiling.main(["--object", "350", "--split", "default"])
    assert stop.value.code == 2
