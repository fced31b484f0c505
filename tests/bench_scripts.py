"""Helpers for the tests of bench/ scripts: import one as a module, train a tiny run for it to read."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]
#: `kuka_rl train --set` overrides for a run of a few episodes that writes a snapshot after each
TINY_RUN_SETS = ["--set", "learner_node.batch_size=4", "--set", "learner_node.warmup_steps=3",
                 "--set", "learner_node.tensorboard=false", "--set", "learner_node.agent_params.hidden_sizes=[8]",
                 "--set", "learner_node.snapshot_every=1", "--set", "sim_node.physics=fast"]


def load_bench(name: str) -> ModuleType:
    """bench/<name>.py as a module (bench/ is scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(name, REPO / "bench" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
