"""kuka_rl.ros.node_main: a node whose teardown hangs after its work is done still exits, with its own code,
and says where it hung."""

import subprocess
import sys
import time
from pathlib import Path

from tests.ros.graph import REPO, new_domain_id, ros_env

HANGING = Path(__file__).resolve().parent / "fixtures" / "hanging_teardown.py"


def test_a_hung_teardown_exits_with_the_nodes_code_after_the_grace_and_prints_the_stacks():
    start = time.monotonic()
    proc = subprocess.run([sys.executable, str(HANGING), "1.0"], env=ros_env(new_domain_id()), cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    took = time.monotonic() - start
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert "destroying" in proc.stdout and took < 30
    assert "hanging_teardown: teardown took over 1 s; exiting with 3" in proc.stderr
    assert "in destroy_node" in proc.stderr  # the hung frame, from faulthandler
