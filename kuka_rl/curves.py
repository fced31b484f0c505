"""Curve archives: a finished run's learning curves, small enough to commit beside the results they back.

A run directory holds megabytes (checkpoint, replay buffer, snapshots) that ``runs/`` keeps out of git; a
long study's runs can outlive the machine they ran on only as records. ``archive_run`` keeps what the figures
(kuka_rl.plots) read and the columns the study's metrics use: the plotted columns of ``progress.csv``
(episode, success and object id exact; positions rounded to the millimetre, rewards to 4 significant digits,
wall-clock to 0.1 s), gzipped (about 11 bytes per episode), and the run's evaluation, selection and
wall-clock records as they are. ``kuka_rl plot`` reads an archive as it reads a run directory.
"""

from __future__ import annotations

import csv
import gzip
import io
import shutil
from collections.abc import Sequence
from pathlib import Path

PROGRESS = "progress.csv"
ARCHIVED_PROGRESS = "progress.csv.gz"
COLUMNS = ("episode", "reward", "success", "object_id", "final_rel_x", "final_rel_y", "intrinsic_reward",
           "extrinsic_reward", "wall_s")
INTEGERS = ("episode", "success", "object_id")
RECORDS = ("eval_*.json", "selection.json", "wallclock.json")


def _rounded(column: str, text: str | None) -> str:
    if text in ("", None):
        return ""
    value = float(text)
    if column in INTEGERS:
        return str(int(value))
    if column == "wall_s":
        return f"{value:.1f}"
    if column.startswith("final_rel_"):
        return f"{value:.3f}"
    return f"{value:.4g}"


def archive_run(run: str | Path, out: str | Path) -> Path:
    """Writes ``out/progress.csv.gz`` and copies the run's ``eval_*.json`` / ``selection.json`` into ``out``."""
    run, out = Path(run), Path(out)
    source = run / PROGRESS
    if not source.is_file():
        raise ValueError(f"{str(run)!r} has no {PROGRESS} to archive")
    with source.open(newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in COLUMNS if c not in (reader.fieldnames or []) and c != "wall_s"]
        if missing:
            raise ValueError(f"{str(source)!r} lacks columns {missing}")
        columns = [c for c in COLUMNS if c in (reader.fieldnames or [])]
        text = io.StringIO()
        writer = csv.writer(text, lineterminator="\n")
        writer.writerow(columns)
        rows = 0
        for row in reader:
            writer.writerow([_rounded(c, row[c]) for c in columns])
            rows += 1
    if not rows:
        raise ValueError(f"{str(source)!r} has no episodes to archive")
    out.mkdir(parents=True, exist_ok=True)
    target = out / ARCHIVED_PROGRESS
    partial = target.with_name(target.name + ".partial")
    partial.write_bytes(gzip.compress(text.getvalue().encode(), compresslevel=9, mtime=0))
    partial.replace(target)
    for pattern in RECORDS:
        for stale in out.glob(pattern):  # a record the run no longer has (an evaluation since removed)
            if not (run / stale.name).is_file():
                stale.unlink()
        for record in sorted(run.glob(pattern)):
            partial = out / (record.name + ".partial")
            shutil.copyfile(record, partial)
            partial.replace(out / record.name)
    return target


def archive_runs(runs: Sequence[str | Path], out: str | Path) -> list[Path]:
    """Each run ``.../<method>/<seed folder>`` into ``out/<method>/<seed folder>``, the layout
    ``kuka_rl plot --group`` groups by."""
    targets = [Path(out) / Path(run).resolve().parent.name / Path(run).resolve().name for run in runs]
    if len(set(targets)) != len(targets):
        raise ValueError("two runs share their method and seed folder names; archive them into different --out")
    return [archive_run(run, target) for run, target in zip(runs, targets, strict=True)]


def open_progress(path: Path) -> io.TextIOBase:
    """A run directory's (or archive's) progress as text: ``progress.csv``, else ``progress.csv.gz``; or the
    file ``path`` itself (plain or gzipped)."""
    if path.is_dir():
        if not (path / PROGRESS).is_file() and not (path / ARCHIVED_PROGRESS).is_file():
            raise ValueError(f"no {PROGRESS} (or {ARCHIVED_PROGRESS}) in {str(path)!r}")
        path = path / PROGRESS if (path / PROGRESS).is_file() else path / ARCHIVED_PROGRESS
    elif not path.is_file():
        raise ValueError(f"no {PROGRESS} at {str(path)!r}")
    if path.suffix == ".gz":
        return gzip.open(path, "rt", newline="")
    return path.open(newline="")
