"""Weights far larger than Fast DDS's default 512 KiB shared-memory segment still arrive, latched."""

from std_msgs.msg import UInt8MultiArray

from kuka_rl.ros import qos
from tests.ros.graph import Graph

SIZE = 2_500_000  # about a [1000, 600] DDPG policy; 5x the default shared-memory segment


def test_a_latched_message_five_times_the_shm_segment_reaches_a_late_subscriber():
    with Graph() as g:
        publisher = g.start("tests.ros.fixtures.big_latched", params={"size": SIZE})
        publisher.wait_for_log("published", timeout=30)
        with g.client() as c:  # subscribes after the message was published
            got = c.collect(UInt8MultiArray, "/policy_weights", qos.LATCHED)
            assert c.spin_until(lambda: bool(got), timeout=30), "latched weights never arrived"
    data = bytes(got[0].data)
    assert len(data) == SIZE
    assert data[:5] == bytes([0, 1, 2, 3, 4]) and data[-1] == (SIZE - 1) % 251
    assert got[0].layout.dim[0].label == "version=1"
