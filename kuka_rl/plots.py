"""The report's figures from run directories' ``progress.csv`` (matplotlib, Agg backend: no display needed).

- ``training_curves.png`` (report Fig. 1 / 3): average reward per episode (moving average) in linear and log
  scale, cumulative reward in linear and log scale; one line per run.
- ``<run>_objects.png`` (report Fig. 2): success rate per object, and mean final relative x, y per object
  over successful episodes.
- ``<run>_rewards.png`` (report Fig. 5): intrinsic vs extrinsic reward per episode (moving averages).

With ``group=True`` the runs are grouped by their parent folder (an experiment's ``<method>/seed<S>``
layout): one line per method, the mean over its seeds with a min-max band, per-object statistics pooled.
``prefix`` is prepended to every file name, so several figure sets can share one folder (docs/figures/).
"""

from __future__ import annotations

import csv
import zlib
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from kuka_rl.curves import read_progress_rows  # noqa: E402

NUMERIC = ("episode", "reward", "success", "object_id", "final_rel_x", "final_rel_y", "intrinsic_reward",
           "extrinsic_reward")
OPTIONAL = ("wall_s",)  # read when present (older runs lack it)


def read_progress(run: str | Path) -> dict[str, np.ndarray]:
    """Columns of a run's ``progress.csv`` (a run directory, a curve archive of kuka_rl.curves, or the CSV
    file itself) as float arrays; ValueError for a missing, empty or damaged file. A last row cut short by a
    killed writer is skipped with a warning (``read_progress_rows``)."""
    path = Path(run)
    try:
        fields, rows = read_progress_rows(path)
    except (EOFError, OSError, zlib.error, UnicodeDecodeError, csv.Error) as error:  # a truncated or foreign file
        raise ValueError(f"the progress of {str(path)!r} is unreadable ({error})") from None
    if not rows:
        raise ValueError(f"{str(path)!r} has no episodes yet")
    missing = [c for c in NUMERIC if c not in fields]
    if missing:
        raise ValueError(f"{str(path)!r} lacks columns {missing}")
    columns = [*NUMERIC, *(c for c in OPTIONAL if c in fields)]
    return {c: np.array([float(r[c]) if r[c] != "" else np.nan for r in rows]) for c in columns}


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` episodes (shorter at the start)."""
    c = np.cumsum(np.insert(np.asarray(x, dtype=np.float64), 0, 0.0))
    n = np.arange(1, len(x) + 1)
    lo = np.maximum(0, n - window)
    return (c[n] - c[lo]) / (n - lo)


FIGURES = ("curves", "objects", "rewards", "success")


def run_labels(runs: Sequence[str | Path]) -> list[str]:
    """Each run's folder name, or ``parent/name`` for all if names repeat (``ddpg/seed0``, ``td3/seed0``)."""
    paths = [Path(r) if Path(r).is_dir() or not str(r).endswith(".csv") else Path(r).parent for r in runs]
    names = [p.name for p in paths]
    repeated = len(set(names)) != len(names)
    labels = [f"{p.parent.name}/{p.name}" if repeated else p.name for p in paths]
    if len(set(labels)) != len(labels):
        raise ValueError("two runs have the same name and parent folder; give run directories distinct names")
    return labels


def group_labels(runs: Sequence[str | Path]) -> list[str]:
    """Each run's parent folder (its method), with as many more levels as keep distinct parents apart
    (``results/ddpg_per_ger_3d`` vs ``ger3d_demo/ddpg_per_ger_3d``)."""
    parents = [Path(r).resolve().parent for r in runs]
    distinct = list(dict.fromkeys(parents))
    for depth in range(1, max(len(p.parts) for p in distinct) + 1):
        names = {p: "/".join(p.parts[-depth:]) for p in distinct}
        if len(set(names.values())) == len(distinct):
            return [names[p] for p in parents]
    return [str(p) for p in parents]  # pragma: no cover - distinct paths always differ at some depth


def _stack(seeds: list[np.ndarray]) -> np.ndarray:
    """Seeds' per-episode series, cut to the shortest run, as rows."""
    n = min(len(x) for x in seeds)
    return np.stack([x[:n] for x in seeds])


def _band(ax, ep: np.ndarray, rows: np.ndarray, label: str, floor: float | None = None) -> None:
    mean, lo, hi = rows.mean(0), rows.min(0), rows.max(0)
    if floor is not None:
        mean, lo, hi = (np.maximum(a, floor) for a in (mean, lo, hi))
    (line,) = ax.plot(ep, mean, label=label)
    if len(rows) > 1:
        ax.fill_between(ep, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)


def plot_training_curves(groups: dict[str, list[dict[str, np.ndarray]]], out: Path, window: int,
                         name: str = "training_curves.png") -> Path:
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    for label, seeds in groups.items():
        avg = _stack([moving_average(d["reward"], window) for d in seeds])
        cum = _stack([np.cumsum(d["reward"]) for d in seeds])
        ep = seeds[0]["episode"][: avg.shape[1]]
        _band(axes[0, 0], ep, avg, label)
        _band(axes[0, 1], ep, avg, label, floor=1e-4)
        _band(axes[1, 0], ep, cum, label)
        _band(axes[1, 1], ep, cum, label, floor=1e-1)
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
    path = out / name
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_success(groups: dict[str, list[dict[str, np.ndarray]]], out: Path, window: int,
                 name: str = "success_curves.png") -> Path:
    """Training success (``window``-episode mean, band over seeds) against episodes and against training
    wall-clock (``wall_s``, the seeds' mean at each episode): what a method costs, not only what it learns."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for label, seeds in groups.items():
        avg = _stack([moving_average(d["success"], window) for d in seeds])
        _band(axes[0], seeds[0]["episode"][: avg.shape[1]], avg, label)
        if all("wall_s" in d and not np.isnan(d["wall_s"]).any() for d in seeds):
            _band(axes[1], _stack([d["wall_s"] for d in seeds]).mean(0)[: avg.shape[1]], avg, label)
    for ax, xlabel in zip(axes, ("episode", "training wall-clock (s)"), strict=True):
        ax.set_title(f"training success ({window}-episode mean, with exploration)")
        ax.set_xlabel(xlabel)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    path = out / name
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_objects(label: str, d: dict[str, np.ndarray], out: Path, prefix: str = "") -> Path:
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
    path = out / f"{prefix}{label.replace('/', '_')}_objects.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_rewards(label: str, seeds: list[dict[str, np.ndarray]], out: Path, window: int, prefix: str = "") -> Path:
    fig, ax = plt.subplots(figsize=(7, 4))
    intrinsic = _stack([moving_average(d["intrinsic_reward"], window) for d in seeds])
    extrinsic = _stack([moving_average(np.nan_to_num(d["extrinsic_reward"]), window) for d in seeds])
    ep = seeds[0]["episode"][: intrinsic.shape[1]]
    _band(ax, ep, intrinsic, "intrinsic (grasp) reward")
    _band(ax, ep, extrinsic, "extrinsic (GER) reward")
    ax.set_title(f"intrinsic vs extrinsic reward per episode: {label}")
    ax.set_xlabel("episode")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = out / f"{prefix}{label.replace('/', '_')}_rewards.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_runs(runs: Sequence[str | Path], out: str | Path = "plots", window: int = 100, *, group: bool = False,
              figures: Sequence[str] = FIGURES, prefix: str = "") -> list[Path]:
    """Writes the chosen figures for ``runs`` into ``out``; returns the PNG paths."""
    if not figures:
        raise ValueError(f"no figure named; choose from {', '.join(FIGURES)}")
    unknown = [f for f in figures if f not in FIGURES]
    if unknown:
        raise ValueError(f"unknown figure(s) {unknown}; choose from {', '.join(FIGURES)}")
    if "/" in prefix or "\\" in prefix:
        raise ValueError(f"prefix {prefix!r} must be a file-name prefix, without folders")
    groups: dict[str, list[dict[str, np.ndarray]]] = {}
    labels = group_labels(runs) if group else run_labels(runs)
    for run, label in zip(runs, labels, strict=True):
        groups.setdefault(label, []).append(read_progress(run))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)  # only now: a run that cannot be read leaves no empty folder behind
    paths = []
    if "curves" in figures:
        paths.append(plot_training_curves(groups, out, window, f"{prefix}training_curves.png"))
    if "success" in figures:
        paths.append(plot_success(groups, out, window, f"{prefix}success_curves.png"))
    for label, seeds in groups.items():
        if "objects" in figures:
            pooled = {c: np.concatenate([d[c] for d in seeds]) for c in NUMERIC}
            paths.append(plot_objects(label, pooled, out, prefix))
        if "rewards" in figures:
            paths.append(plot_rewards(label, seeds, out, window, prefix))
    return paths
