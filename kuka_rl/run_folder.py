"""What makes a folder a run: a learner started on one without resuming would restart its counters and its
progress.csv from zero, so `kuka_rl train`, `kuka_rl launch` and learner_node all refuse it (one rule)."""

from __future__ import annotations

from pathlib import Path

RUN_MARKERS = ("checkpoint", "progress.csv")  # written by kuka_rl.training.learner.Learner


def run_markers(out_dir: str | Path) -> list[str]:
    """The markers of a run that ``out_dir`` holds ([] for a new or empty folder)."""
    return [name for name in RUN_MARKERS if (Path(out_dir) / name).exists()]
