"""The report's figures from run directories' ``progress.csv`` (matplotlib, Agg backend: no display needed).

- ``training_curves.png`` (report Fig. 1 / 3): average reward per episode (moving average) in linear and log
  scale, cumulative reward in linear and log scale; one line per run.
- ``<run>_objects.png`` (report Fig. 2): success rate per object, and mean final relative x, y per object
  over successful episodes.
- ``<run>_rewards.png`` (report Fig. 5): intrinsic vs extrinsic reward per episode (moving averages).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

NUMERIC = ("episode", "reward", "success", "object_id", "final_rel_x", "final_rel_y", "intrinsic_reward",
           "extrinsic_reward")


def read_progress(run: str | Path) -> dict[str, np.ndarray]:
    """Columns of ``run/progress.csv`` as float arrays; ValueError for a missing or empty file."""
    path = Path(run)
    path = path / "progress.csv" if path.is_dir() else path
    if not path.is_file():
        raise ValueError(f"no progress.csv at {str(path)!r}")
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{str(path)!r} has no episodes yet")
    missing = [c for c in NUMERIC if c not in rows[0]]
    if missing:
        raise ValueError(f"{str(path)!r} lacks columns {missing}")
    return {c: np.array([float(r[c]) if r[c] != "" else np.nan for r in rows]) for c in NUMERIC}


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` episodes (shorter at the start)."""
    c = np.cumsum(np.insert(np.asarray(x, dtype=np.float64), 0, 0.0))
    n = np.arange(1, len(x) + 1)
    lo = np.maximum(0, n - window)
    return (c[n] - c[lo]) / (n - lo)


def _label(run: str | Path) -> str:
    p = Path(run)
    return p.name if p.is_dir() else p.parent.name


def plot_training_curves(runs: dict[str, dict[str, np.ndarray]], out: Path, window: int) -> Path:
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    for label, d in runs.items():
        ep, r = d["episode"], d["reward"]
        avg, cum = moving_average(r, window), np.cumsum(r)
        axes[0, 0].plot(ep, avg, label=label)
        axes[0, 1].plot(ep, np.maximum(avg, 1e-4), label=label)
        axes[1, 0].plot(ep, cum, label=label)
        axes[1, 1].plot(ep, np.maximum(cum, 1e-1), label=label)
    titles = [f"(a) average reward ({window}-episode mean)", "(b) average reward, log scale",
              "(c) cumulative reward", "(d) cumulative reward, log scale"]
    for ax, title in zip(axes.flat, titles, strict=True):
        ax.set_title(title)
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
    axes[0, 1].set_yscale("log")
    axes[1, 1].set_yscale("log")
    axes[0, 0].legend()
    fig.tight_layout()
    path = out / "training_curves.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_objects(label: str, d: dict[str, np.ndarray], out: Path) -> Path:
    ids = np.unique(d["object_id"]).astype(int)
    rate = [d["success"][d["object_id"] == i].mean() for i in ids]
    mean_x, mean_y = [], []
    for i in ids:
        ok = (d["object_id"] == i) & (d["success"] > 0)
        mean_x.append(d["final_rel_x"][ok].mean() if ok.any() else np.nan)
        mean_y.append(d["final_rel_y"][ok].mean() if ok.any() else np.nan)
    pos = np.arange(len(ids))
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    a.bar(pos, rate)
    a.set_title(f"(a) success rate per object: {label}")
    a.set_ylim(0, 1)
    b.bar(pos - 0.2, mean_x, width=0.4, label="mean final rel. x")
    b.bar(pos + 0.2, mean_y, width=0.4, label="mean final rel. y")
    b.set_title("(b) mean relative x, y at the last state (successes)")
    b.set_ylabel("m")
    b.legend()
    for ax in (a, b):
        ax.set_xticks(pos, [str(i) for i in ids])
        ax.set_xlabel("object id")
    fig.tight_layout()
    path = out / f"{label}_objects.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_rewards(label: str, d: dict[str, np.ndarray], out: Path, window: int) -> Path:
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(d["episode"], moving_average(d["intrinsic_reward"], window), label="intrinsic (grasp) reward")
    ax.plot(d["episode"], moving_average(np.nan_to_num(d["extrinsic_reward"]), window),
            label="extrinsic (GER) reward")
    ax.set_title(f"intrinsic vs extrinsic reward per episode: {label}")
    ax.set_xlabel("episode")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = out / f"{label}_rewards.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_runs(runs: Sequence[str | Path], out: str | Path = "plots", window: int = 100) -> list[Path]:
    """Writes all figures for ``runs`` into ``out``; returns the PNG paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data: dict[str, dict[str, np.ndarray]] = {}
    for run in runs:
        label = _label(run)
        if label in data:
            raise ValueError(f"two runs are both named {label!r}; give run directories distinct names")
        data[label] = read_progress(run)
    paths = [plot_training_curves(data, out, window)]
    for label, d in data.items():
        paths.append(plot_objects(label, d, out))
        paths.append(plot_rewards(label, d, out, window))
    return paths
