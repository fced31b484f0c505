"""Temp files of atomic writes: a writer killed before its rename leaves the old file intact (summary.json,
checkpoints) and a temp file that the next save removes; live writers' temp files are left alone."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import torch

from kuka_rl.checkpoint import SIDECAR, atomic_write_bytes, remove_stale_temp_files, save_checkpoint

REPO = Path(__file__).resolve().parents[1]


def die_while_writing(path: Path, data: bytes) -> None:
    """Runs atomic_write_bytes in a child that dies (exit 9, no cleanup) after writing the temp file, before
    the rename: what kill -9 during a save does."""
    code = ("import os\nfrom kuka_rl import checkpoint\n"
            "os.replace = lambda *args: os._exit(9)\n"
            f"checkpoint.atomic_write_bytes({str(path)!r}, {data!r})\n")
    child = subprocess.run([sys.executable, "-c", code], cwd=REPO, timeout=120)
    assert child.returncode == 9


def temp_files(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.glob(".*.tmp"))


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_writer_killed_before_the_rename_keeps_the_old_summary(tmp_path):
    summary = tmp_path / "summary.json"
    atomic_write_bytes(summary, json.dumps({"episodes_received": 3}).encode())
    die_while_writing(summary, json.dumps({"episodes_received": 4}).encode())
    assert json.loads(summary.read_text()) == {"episodes_received": 3}  # never half-written
    [left] = temp_files(tmp_path)
    assert left.startswith(".summary.json.") and json.loads((tmp_path / left).read_text()) == {"episodes_received": 4}
    assert remove_stale_temp_files(tmp_path) == [tmp_path / left]
    assert temp_files(tmp_path) == [] and summary.exists()


def test_the_next_save_removes_what_a_killed_save_left(tmp_path):
    ckpt = tmp_path / "checkpoint"
    save_checkpoint(ckpt, {"w": torch.zeros(3)}, config={}, counters={"episode": 1})
    die_while_writing(ckpt / "replay-000000002-1.safetensors", b"x" * 100_000)
    old_format = ckpt / ".checkpoint.json.k2j4_x9a.tmp"  # before temp names carried the pid
    old_format.write_bytes(b"{}")
    live = ckpt / f".checkpoint.json.{os.getppid()}.abcdefgh.tmp"  # a live process's write in progress
    live.write_bytes(b"{}")
    own = ckpt / f".agent.safetensors.{os.getpid()}.abcdefgh.tmp"  # another thread of this process
    own.write_bytes(b"")
    other = ckpt / ".notes.tmp"  # not an atomic_write_bytes temp name
    other.write_bytes(b"")
    assert len(temp_files(ckpt)) == 5
    save_checkpoint(ckpt, {"w": torch.ones(3)}, config={}, counters={"episode": 2})
    assert temp_files(ckpt) == sorted([live.name, own.name, other.name])
    names = {p.name for p in ckpt.iterdir() if not p.name.startswith(".")}
    assert SIDECAR in names and len(names) == 2  # sidecar + the new agent file


def test_temp_file_names_carry_the_writers_pid(tmp_path, monkeypatch):
    seen = []
    real_replace = os.replace
    monkeypatch.setattr(os, "replace", lambda src, dst: (seen.append(Path(src).name), real_replace(src, dst)))
    atomic_write_bytes(tmp_path / "a.json", b"{}")
    assert seen and seen[0].startswith(f".a.json.{os.getpid()}.") and seen[0].endswith(".tmp")
    stale = tmp_path / f".a.json.{dead_pid()}.zzzzzzzz.tmp"
    stale.write_bytes(b"{}")
    assert remove_stale_temp_files(tmp_path) == [stale]


def test_a_write_that_cannot_happen_names_the_target_not_its_temp_file(tmp_path, monkeypatch):
    folder = tmp_path / "in_the_way.json"
    folder.mkdir()
    with pytest.raises(IsADirectoryError) as exc:
        atomic_write_bytes(folder, b"{}")
    assert exc.value.filename == str(folder) and temp_files(tmp_path) == []
    (tmp_path / "a_file").write_bytes(b"")
    with pytest.raises(OSError) as exc:  # its parent cannot be made: a file is in the way
        atomic_write_bytes(tmp_path / "a_file" / "x.json", b"{}")
    assert ".tmp" not in str(exc.value.filename)
    target = tmp_path / "x.json"

    def unwritable(*, dir, prefix, suffix):  # what mkstemp raises in a folder without write permission
        raise PermissionError(errno.EACCES, "Permission denied", f"{dir}/{prefix}abcdefgh{suffix}")

    monkeypatch.setattr(tempfile, "mkstemp", unwritable)
    with pytest.raises(PermissionError) as exc:
        atomic_write_bytes(target, b"{}")
    assert exc.value.filename == str(target)
    monkeypatch.undo()

    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device", src)

    monkeypatch.setattr(os, "replace", full)
    with pytest.raises(OSError) as exc:
        atomic_write_bytes(target, b"{}")
    assert exc.value.errno == errno.ENOSPC and exc.value.filename == str(target) and temp_files(tmp_path) == []
