"""The Makefile's figure targets: `make study-figures` draws each of the report's figures from the archived
runs that exist and names the methods it skipped, so the study's figures can be drawn while it runs."""

import shlex
import subprocess
import sys
from pathlib import Path

from tests.test_plots import _fake_run

REPO = Path(__file__).resolve().parents[1]


def _make(target: str, tmp_path: Path, curves: Path, figures: Path) -> str:
    stamp = tmp_path / "stamp"  # newer than the requirements: make installs nothing
    stamp.touch()
    kuka = f"{shlex.quote(sys.executable)} -m kuka_rl.cli"
    done = subprocess.run(["make", "-s", "-C", str(REPO), target, f"STAMP={stamp}", f"KUKA={kuka}",
                           f"CURVES={curves}", f"FIGURES={figures}"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


def test_study_figures_draws_what_has_finished_and_names_what_has_not(tmp_path):
    curves, figures = tmp_path / "curves", tmp_path / "figures"
    for method in ("ddqn", "ddqn_per"):
        (curves / "report10k" / method).mkdir(parents=True)
        _fake_run(curves / "report10k" / method / "seed0", n=60, seed=1)
    out = _make("study-figures", tmp_path, curves, figures)
    assert sorted(p.name for p in figures.iterdir()) == ["study10k_all_success_curves.png",
                                                         "study10k_fig1_ddqn_training_curves.png"]
    skipped = [line for line in out.splitlines() if line.startswith("figures: no finished run of")]
    assert len(skipped) == 5, out  # Fig. 2-5 and the beyond-report figure
    assert "no finished run of ddpg ddpg_her yet" in out
