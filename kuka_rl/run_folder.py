"""What makes a folder a graph's run: a learner_node started on one without resuming would restart its counters
and its progress.csv from zero, so `kuka_rl launch` and learner_node (``Learner(only_new_runs=True)``) refuse
it: one rule. The node checkpoints as it starts, so even a progress.csv alone is a run it made. (`kuka_rl train`
checkpoints later: a progress.csv without a checkpoint is a run that crashed before it could be resumed, and a
rerun starts it again.) Also the one walk up to the nearest existing folder that every output check uses."""

from __future__ import annotations

from pathlib import Path

RUN_MARKERS = ("checkpoint", "progress.csv")  # written by kuka_rl.training.learner.Learner


def run_markers(out_dir: str | Path) -> list[str]:
    """The markers of a run that ``out_dir`` holds ([] for a new or empty folder)."""
    return [name for name in RUN_MARKERS if (Path(out_dir) / name).exists()]


def nearest_existing(path: str | Path) -> Path:
    """``path`` or its nearest parent that exists: where an output's missing folders would be made, so the one
    whose kind (a folder, not a file) and permissions decide whether the output can be written at all."""
    path = Path(path)
    return next((p for p in (path, *path.parents) if p.exists()), path)


def check_fresh(out_dir: str | Path, resume: bool) -> None:
    """``--out``: ValueError unless it may take a new run or ``resume`` continues it."""
    holds = run_markers(out_dir)
    if holds and not resume:
        raise ValueError(f"--out {str(out_dir)!r} already holds a run ({', '.join(holds)}); pass --resume to "
                         "continue it, or choose another --out")
