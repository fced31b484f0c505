"""The architecture stays visible: the node and trainer shells stay thin (the logic lives in kuka_rl/)."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHELLS = ("learner_node/learner_node.py", "actor_node/actor_node.py", "sim_node/sim_node.py",
          "kuka_rl/training/trainer.py")


@pytest.mark.parametrize("path", SHELLS)
def test_shells_stay_thin(path):
    lines = len((ROOT / path).read_text().splitlines())
    assert lines <= 300, f"{path} has {lines} lines: move logic into kuka_rl/ (Learner, RemoteArm, ros/*)"
