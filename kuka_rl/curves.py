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
import sys
from collections.abc import Sequence
from pathlib import Path

from kuka_rl.run_folder import nearest_existing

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
    _check_archive_folder(Path(out))
    return _write_archive(Path(run), Path(out), _archived_progress(Path(run)))


def _archived_progress(run: Path) -> bytes:
    """The run's plotted columns, rounded and gzipped; a run that has none to archive is a ValueError, raised
    before anything is written."""
    source = run / PROGRESS
    if not source.is_file():
        raise ValueError(f"{str(run)!r} has no {PROGRESS} to archive")
    fields, rows = read_progress_rows(source)
    missing = [c for c in COLUMNS if c not in fields and c != "wall_s"]
    if missing:
        raise ValueError(f"{str(source)!r} lacks columns {missing}")
    columns = [c for c in COLUMNS if c in fields]
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_rounded(c, row[c]) for c in columns])
    if not rows:
        raise ValueError(f"{str(source)!r} has no episodes to archive")
    return gzip.compress(text.getvalue().encode(), compresslevel=9, mtime=0)


def _check_archive_folder(out: Path) -> None:
    """``out`` is a folder or can be made one: the nearest of it and its parents that exists is a folder."""
    folder = nearest_existing(out)
    if not folder.is_dir():
        raise ValueError(f"cannot archive into {str(out)!r}: {str(folder)!r} is not a folder")


def _write_archive(run: Path, out: Path, progress: bytes) -> Path:
    """``progress`` (``_archived_progress``) and the run's records into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    target = out / ARCHIVED_PROGRESS
    partial = target.with_name(target.name + ".partial")
    partial.write_bytes(progress)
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
    ``kuka_rl plot --group`` groups by. All or nothing: every run and target is checked before the first write."""
    targets = [Path(out) / Path(run).resolve().parent.name / Path(run).resolve().name for run in runs]
    if len(set(targets)) != len(targets):
        raise ValueError("two runs share their method and seed folder names; archive them into different --out")
    for target in targets:
        _check_archive_folder(target)
    archives = [_archived_progress(Path(run)) for run in runs]
    return [_write_archive(Path(run), target, progress)
            for run, target, progress in zip(runs, targets, archives, strict=True)]


def progress_file(path: Path) -> Path:
    """A run directory's (or archive's) progress file: ``progress.csv``, else ``progress.csv.gz``; or the
    file ``path`` itself."""
    if path.is_dir():
        if not (path / PROGRESS).is_file() and not (path / ARCHIVED_PROGRESS).is_file():
            raise ValueError(f"no {PROGRESS} (or {ARCHIVED_PROGRESS}) in {str(path)!r}")
        return path / PROGRESS if (path / PROGRESS).is_file() else path / ARCHIVED_PROGRESS
    if not path.is_file():
        raise ValueError(f"no {PROGRESS} at {str(path)!r}")
    return path


def open_progress(path: Path) -> io.TextIOBase:
    """A run's progress (``progress_file``) as text, plain or gzipped."""
    path = progress_file(path)
    if path.suffix == ".gz":
        return gzip.open(path, "rt", newline="")
    return path.open(newline="")


def read_progress_rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """A run's progress (``progress_file``) as its header and rows, the ``COLUMNS`` it has checked as numbers.

    A learner killed mid-write leaves its last row cut short (no line end, a value like ``-``): that row is
    skipped with a warning on stderr, so the episodes before it still plot and archive. A bad row anywhere
    else is damage, not a cut: ValueError naming the file and line."""
    source = progress_file(Path(path))
    with open_progress(source) as f:
        text = f.read()
    reader = csv.DictReader(io.StringIO(text, newline=""))
    numbered = [(reader.line_num, row) for row in reader]
    fields = list(reader.fieldnames or [])
    numeric = [c for c in COLUMNS if c in fields]
    rows = []
    for index, (line, row) in enumerate(numbered):
        problem = _row_problem(row, numeric)
        if index == len(numbered) - 1 and (problem or not text.endswith(("\n", "\r"))):
            why = problem or "no line end"
            print(f"warning: {str(source)!r} line {line}: skipped its last row, cut short ({why}); "
                  "was its writer stopped?", file=sys.stderr)
            break
        if problem:
            raise ValueError(f"{str(source)!r} line {line}: {problem}")
        rows.append(row)
    return fields, rows


def _row_problem(row: dict[str | None, str | None], numeric: Sequence[str]) -> str | None:
    """What is wrong with one progress row, or None."""
    if None in row:
        return "more values than columns"
    if any(value is None for value in row.values()):
        return "fewer values than columns"
    for column in numeric:
        value = row[column]
        if value != "":
            try:
                float(value)
            except ValueError:
                return f"{column} {value!r} is not a number"
    return None
