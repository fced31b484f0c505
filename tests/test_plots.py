"""Plots: report figures are written as PNG files from progress.csv."""

import csv

import numpy as np
import pytest

from kuka_rl.plots import moving_average, plot_runs, read_progress
from kuka_rl.training import CSV_COLUMNS


def _fake_run(directory, n=50, seed=0):
    directory.mkdir()
    rng = np.random.default_rng(seed)
    with (directory / "progress.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        w.writeheader()
        for e in range(1, n + 1):
            s = int(rng.random() < e / n)
            w.writerow({"episode": e, "reward": s, "success": s, "object_id": e % 4, "final_rel_x": rng.normal(0, .01),
                        "final_rel_y": rng.normal(0, .01), "final_rel_z": -0.2, "intrinsic_reward": s,
                        "extrinsic_reward": rng.random() * 3, "critic_loss": "", "actor_loss": "", "exploration": 1.0,
                        "steps": 7, "env_steps": 7 * e, "updates": 0, "wall_s": 0.5 * e * (seed + 1)})


def test_plot_writes_pngs(tmp_path):
    _fake_run(tmp_path / "ddpg")
    _fake_run(tmp_path / "ddpg_per_ger", seed=1)
    paths = plot_runs([tmp_path / "ddpg", tmp_path / "ddpg_per_ger"], tmp_path / "out", window=10)
    names = sorted(p.name for p in paths)
    assert names == sorted(["training_curves.png", "success_curves.png", "ddpg_objects.png", "ddpg_rewards.png",
                            "ddpg_per_ger_objects.png", "ddpg_per_ger_rewards.png"])
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_errors(tmp_path):
    with pytest.raises(ValueError, match="no progress.csv"):
        plot_runs([tmp_path / "missing"], tmp_path / "out")
    assert not (tmp_path / "out").exists()  # made only once there is something to write


@pytest.mark.parametrize("tail", ["51,0,0,1,0.01,-", "51,0,0,1,0.01,0.02,-0.2,0,1.5,,,1.0,7,357,0,25.5"])
def test_a_last_row_cut_short_by_a_killed_writer_is_skipped_with_a_warning(tail, tmp_path, capsys):
    _fake_run(tmp_path / "run")
    csv_path = tmp_path / "run" / "progress.csv"
    with csv_path.open("a") as f:
        f.write(tail)  # no line end: the writer died mid-row (the second even parses, but may be cut short)
    assert len(read_progress(tmp_path / "run")["episode"]) == 50
    err = capsys.readouterr().err
    assert err.count("warning") == 1 and f"{str(csv_path)!r} line 52" in err
    assert [p.name for p in plot_runs([tmp_path / "run"], tmp_path / "out", figures=["curves"])] == [
        "training_curves.png"]


def test_a_bad_row_before_the_last_is_an_error_naming_file_and_line(tmp_path):
    _fake_run(tmp_path / "run")
    csv_path = tmp_path / "run" / "progress.csv"
    lines = csv_path.read_text().splitlines(keepends=True)
    fields = lines[9].split(",")
    lines[9] = ",".join([fields[0], "-", *fields[2:]])  # episode 9's reward, on line 10
    csv_path.write_text("".join(lines))
    with pytest.raises(ValueError, match=r"progress.csv' line 10: reward '-' is not a number"):
        read_progress(tmp_path / "run")
    csv_path.write_text("".join(lines[:5] + ["5,1\n"] + lines[6:]))  # a short row mid-file
    with pytest.raises(ValueError, match="line 6: fewer values than columns"):
        read_progress(tmp_path / "run")


def test_moving_average():
    np.testing.assert_allclose(moving_average(np.array([1.0, 0.0, 1.0, 1.0]), 2), [1.0, 0.5, 0.5, 1.0])


def test_group_plots_one_line_per_method_and_pools_objects(tmp_path):
    for method, seeds in (("ddpg", (0, 1)), ("td3", (0,))):
        (tmp_path / method).mkdir()
        for seed in seeds:
            _fake_run(tmp_path / method / f"seed{seed}", n=40 + 10 * seed, seed=seed)
    runs = [tmp_path / "ddpg" / "seed0", tmp_path / "ddpg" / "seed1", tmp_path / "td3" / "seed0"]
    paths = plot_runs(runs, tmp_path / "out", window=5, group=True, figures=["curves", "objects"], prefix="fig3_")
    assert sorted(p.name for p in paths) == ["fig3_ddpg_objects.png", "fig3_td3_objects.png",
                                             "fig3_training_curves.png"]
    # without grouping, repeated folder names get their parent: one file per run, no overwrites
    paths = plot_runs(runs, tmp_path / "ungrouped", window=5, figures=["rewards"])
    assert sorted(p.name for p in paths) == ["ddpg_seed0_rewards.png", "ddpg_seed1_rewards.png",
                                             "td3_seed0_rewards.png"]


def test_group_band_spans_the_seeds(tmp_path):
    import matplotlib.pyplot as plt

    from kuka_rl.plots import _band

    fig, ax = plt.subplots()
    rows = np.array([[0.0, 1.0, 2.0], [2.0, 3.0, 4.0]])
    _band(ax, np.arange(1, 4), rows, "m")
    np.testing.assert_allclose(ax.lines[0].get_ydata(), [1.0, 2.0, 3.0])  # the seed mean
    band = ax.collections[0].get_paths()[0].vertices
    assert band[:, 1].min() == 0.0 and band[:, 1].max() == 4.0  # min-max over seeds
    plt.close(fig)


def test_plot_option_errors(tmp_path):
    _fake_run(tmp_path / "ddpg")
    with pytest.raises(ValueError, match="unknown figure"):
        plot_runs([tmp_path / "ddpg"], tmp_path / "out", figures=["pie"])
    with pytest.raises(ValueError, match="no figure named"):
        plot_runs([tmp_path / "ddpg"], tmp_path / "out", figures=[])
    with pytest.raises(ValueError, match="prefix"):
        plot_runs([tmp_path / "ddpg"], tmp_path / "out", prefix="a/b")


def test_group_labels_keep_same_named_methods_of_two_experiments_apart(tmp_path):
    from kuka_rl.plots import group_labels

    runs = [tmp_path / "results" / "ddpg_per_ger_3d" / "seed0", tmp_path / "results" / "ddpg_per_ger_3d" / "seed1",
            tmp_path / "ger3d_demo" / "ddpg_per_ger_3d" / "seed0"]
    assert group_labels(runs) == ["results/ddpg_per_ger_3d", "results/ddpg_per_ger_3d", "ger3d_demo/ddpg_per_ger_3d"]
    assert group_labels(runs[:2]) == ["ddpg_per_ger_3d", "ddpg_per_ger_3d"]


def test_success_curves_go_against_episodes_and_the_seeds_mean_wall_clock(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from kuka_rl import plots

    for seed in (0, 1):
        _fake_run(tmp_path / f"seed{seed}", n=20, seed=seed)
    seen = {}
    monkeypatch.setattr(plt, "close", lambda fig: seen.setdefault("fig", fig))
    [path] = plot_runs([tmp_path / "seed0", tmp_path / "seed1"], tmp_path / "out", window=5, group=True,
                       figures=["success"])
    assert path.name == "success_curves.png" and path.read_bytes()[:4] == b"\x89PNG"
    by_episode, by_wall = seen["fig"].axes
    np.testing.assert_allclose(by_episode.lines[0].get_xdata(), np.arange(1, 21))
    np.testing.assert_allclose(by_wall.lines[0].get_xdata(), 0.75 * np.arange(1, 21))  # mean of 0.5e and 1.0e
    runs = [plots.read_progress(tmp_path / f"seed{s}") for s in (0, 1)]
    want = np.mean([plots.moving_average(r["success"], 5) for r in runs], axis=0)
    np.testing.assert_allclose(by_wall.lines[0].get_ydata(), want)
