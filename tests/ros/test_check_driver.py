"""`kuka_rl check-driver` against live drivers on an isolated domain: sim_node and the stand-in driver keep
every MUST; the deliberately wrong stand-in (tests/ros/faulty_arm_driver.py) fails exactly the rules it
breaks, and the report names them."""

import re
import subprocess
import sys

from kuka_rl.ros.driver_rules import MUST, RULES
from tests.ros.graph import REPO, Graph

#: Per answer. Generous: on a loaded machine discovery and the first service response can take seconds;
#: a passing probe does not wait for it (each wait ends when the answer arrives).
PROBE_TIMEOUT_S = 30


def probe(g: Graph, ns: str) -> tuple[int, dict[str, str], str]:
    """Runs the probe as a user would; (exit code, rule id -> PASS/FAIL/WARN/SKIP, stdout)."""
    result = subprocess.run([sys.executable, "-m", "kuka_rl.cli", "check-driver", "--ns", ns, "--timeout",
                             str(PROBE_TIMEOUT_S)], env=g.env, cwd=str(REPO), capture_output=True, text=True,
                            timeout=300)
    outcomes = {rule: label for label, rule in re.findall(r"^(PASS|FAIL|WARN|SKIP)\s+(R\d+)\b", result.stdout,
                                                          re.MULTILINE)}
    assert set(outcomes) == {r.id for r in RULES}, result.stdout + result.stderr
    return result.returncode, outcomes, result.stdout + result.stderr


def test_sim_node_keeps_every_rule():
    ns = "/arm5"
    with Graph() as g:
        sim = g.start("sim_node.sim_node", namespace=ns, params={"seed": 2})
        sim.wait_for_log("ready", timeout=60)
        code, outcomes, text = probe(g, ns)
        log = sim.log()
    assert code == 0, text
    assert {rule for rule, label in outcomes.items() if label != "PASS"} == set(), text
    # the probe's bad commands reached sim_node and were refused there, each for its own reason
    assert "stale or duplicate stamp" in log and "malformed ee_cmd rejected" in log and "future_stamp" in log, log


def test_the_stand_in_driver_keeps_every_must():
    ns = "/arm6"
    with Graph() as g:
        driver = g.start("tests.ros.kinematic_arm_driver", namespace=ns)
        driver.wait_for_log("ready", timeout=60)
        code, outcomes, text = probe(g, ns)
    assert code == 0, text
    assert all(outcomes[r.id] == "PASS" for r in RULES if r.level == MUST), text


def test_a_wrong_driver_fails_the_rules_it_breaks():
    ns = "/arm4"
    with Graph() as g:
        driver = g.start("tests.ros.faulty_arm_driver", namespace=ns)
        driver.wait_for_log("ready", timeout=60)
        code, outcomes, text = probe(g, ns)
    assert code == 1, text
    # object 10 (held out), reset stamps of 1970, pi about x at the start, the world-z yaw sign, stale commands run
    assert {rule for rule, label in outcomes.items() if label == "FAIL"} == {"R3", "R5", "R8", "R17", "R18"}, text
    assert re.search(r"^FAIL\s+R8\s+MUST\s+start yaw: gripper yaw 0\.000 rad", text, re.MULTILINE), text
    assert re.search(r"^FAIL\s+R18\s+.*duplicate of a command was answered", text, re.MULTILINE), text
    # SHOULDs are warnings: a 1970 clock, booleans 'False', hardware_id 'bogus', 2 joint names
    assert {"R7", "R23", "R25", "R27"} <= {rule for rule, label in outcomes.items() if label == "WARN"}, text
    # accepted variants: answers published after the reset response (R4), pi about x does point down (R10)
    assert outcomes["R4"] == outcomes["R10"] == outcomes["R12"] == "PASS", text
