"""Exactly-once delivery without a graph: the actor's Outbox, the learner's AckSender, the acks message."""

import numpy as np
import pytest
from std_msgs.msg import MultiArrayDimension

from kuka_rl.ros.delivery import AckSender, Outbox
from kuka_rl.ros.messages import ALL_STREAMS, MAX_ACK_RANGES, Acks, MessageRejected, acks_msg, parse_acks
from kuka_rl.ros.streams import EpisodeStreams
from kuka_rl.training.episode import Episode


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def episode(seq: int, actor: str = "arm0", session: str = "ab") -> Episode:
    z = np.zeros((2, 3), dtype=np.float32)
    return Episode(obs=z, action=np.zeros((2, 3), np.float32), reward=np.zeros(2, np.float32), next_obs=z,
                   done=np.array([0, 1], np.float32), object_id=0, final_rel=np.zeros(3), actor_id=actor, seq=seq,
                   session=session)


def acks(ranges, learner="l1", done=False, stream="arm0/ab"):
    return Acks(learner, stream, done, 0, tuple(ranges))


def test_outbox_resends_only_what_stays_unacknowledged():
    clock = Clock()
    box = Outbox(capacity=10, resend_after_s=5.0, clock=clock)
    for seq in range(4):
        box.add(episode(seq))
    first = box.due(limit=3)
    assert [e.seq for e in first] == [0, 1, 2]  # oldest first, at most the limit
    for e in first:
        box.sent(e)
    assert [e.seq for e in box.due(10)] == [3]  # sent ones wait for their ack
    box.sent(box.due(10)[0])
    assert box.acknowledge(acks([(0, 2)])) == 2  # seqs 0 and 1 stored
    clock.t = 4.9
    assert box.due(10) == []
    clock.t = 5.0  # unacknowledged for resend_after_s: 2 and 3 go again
    again = box.due(10)
    assert [e.seq for e in again] == [2, 3]
    for e in again:
        box.sent(e)
    box.acknowledge(acks([(0, 4)]))
    assert len(box) == 0
    assert box.counts() == {"episodes_sent": 4, "episodes_resent": 2, "episodes_acked": 4, "episodes_unacked": 0,
                            "episodes_lost": {}}


def test_outbox_rematch_and_a_new_learner_session_make_everything_due_at_once():
    clock = Clock()
    box = Outbox(capacity=10, resend_after_s=60.0, clock=clock)
    for seq in range(3):
        box.add(episode(seq))
        box.sent(episode(seq))
    assert box.due(10) == []
    box.rematch()  # the learner is matched again after a cut
    assert [e.seq for e in box.due(10)] == [0, 1, 2]
    for seq in range(3):
        box.sent(episode(seq))
    box.acknowledge(acks([(0, 1)], learner="l1"))
    assert box.due(10) == []
    box.acknowledge(acks([(0, 1)], learner="l2"))  # a restarted learner: resend the rest now
    assert [e.seq for e in box.due(10)] == [1, 2]


def test_outbox_counts_what_it_loses_and_why():
    box = Outbox(capacity=2, resend_after_s=1.0, clock=Clock())
    for seq in range(3):
        box.add(episode(seq))  # the third pushes the oldest out
    assert [e.seq for e in box.due(10)] == [1, 2] and box.lost == {"outbox_full": 1}
    box.acknowledge(acks([], stream=ALL_STREAMS, done=True))
    assert box.learner_done and len(box) == 0 and box.lost == {"outbox_full": 1, "learner_done": 2}


def test_ack_sender_sends_noted_streams_then_all_every_refresh_and_done_at_the_end():
    clock, sent = Clock(), []
    sender = AckSender("l1", sent.append, now_ns=lambda: 7, refresh_s=5.0, clock=clock)
    ranges = {"arm0/ab": [[0, 3]], "arm1/cd": [[0, 1], [2, 4]]}
    assert sender.tick(ranges) == 2  # the first tick is a refresh: every stream
    clock.t = 0.5
    assert sender.tick(ranges) == 0  # nothing new
    sender.note("arm1/cd")
    clock.t = 1.0
    assert sender.tick(ranges) == 1 and sent[-1] == Acks("l1", "arm1/cd", False, 7, ((0, 1), (2, 4)))
    clock.t = 5.0
    assert sender.tick(ranges) == 2
    sender.finish(ranges)
    assert [(a.stream, a.done) for a in sent[-3:]] == [("arm0/ab", True), ("arm1/cd", True), (ALL_STREAMS, True)]
    count = len(sent)
    clock.t = 6.0
    assert sender.tick(ranges) == 0 and len(sent) == count  # nothing new, no refresh due
    clock.t = 10.0  # every refresh repeats done, "*" included: an actor that starts late stops too
    sender.tick(ranges)
    assert [(a.stream, a.done) for a in sent[count:]] == [("arm0/ab", True), ("arm1/cd", True), (ALL_STREAMS, True)]


def test_learner_streams_and_outbox_agree_on_exactly_once():
    """Loss, reordering and duplicates between a real EpisodeStreams and an Outbox: every episode stored
    once, duplicates refused, and the outbox empty once the acks arrive."""
    clock, stored, refused = Clock(), [], []
    streams, box = EpisodeStreams(), Outbox(capacity=100, resend_after_s=1.0, clock=clock)
    for seq in range(10):
        box.add(episode(seq))
    rng = np.random.default_rng(0)
    for _ in range(6):
        for e in box.due(100):
            box.sent(e)
            if rng.random() < 0.4:  # lost in the network
                continue
            for _ in range(1 + int(rng.random() < 0.3)):  # sometimes delivered twice
                reason = streams.admit(e)
                if reason is None:
                    streams.accept(e)
                    stored.append(e.seq)
                else:
                    refused.append(reason)
        box.acknowledge(acks([tuple(r) for r in streams.ranges()["arm0/ab"]]))
        clock.t += 1.0
    assert sorted(stored) == list(range(10)) and len(box) == 0 and set(refused) <= {"duplicate"}
    assert streams.missing == 0


def test_acks_message_round_trip_tag_and_rejections():
    key = b"k" * 32
    a = Acks("0123abcd", "arm0/ab", False, 123, ((0, 5), (7, 9)))
    assert parse_acks(acks_msg(a)) == a
    assert parse_acks(acks_msg(a, key), key) == a
    with pytest.raises(MessageRejected, match="untagged"):
        parse_acks(acks_msg(a), key)
    forged = acks_msg(a, b"x" * 32)
    with pytest.raises(MessageRejected, match="bad_tag"):
        parse_acks(forged, key)
    for ranges in (((5, 3),), ((0, 5), (4, 9)), ((-1, 2),)):
        with pytest.raises(MessageRejected, match="ranges"):
            parse_acks(acks_msg(Acks("0123abcd", "arm0/ab", False, 1, ranges)))
    too_many = tuple((2 * i, 2 * i + 1) for i in range(MAX_ACK_RANGES + 1))
    with pytest.raises(MessageRejected, match="length"):
        parse_acks(acks_msg(Acks("0123abcd", "arm0/ab", False, 1, too_many)))
    msg = acks_msg(a)
    msg.layout.dim = [MultiArrayDimension(label="acks learner=xyz stream=arm0/ab done=0 stamp=1", size=32, stride=32)]
    with pytest.raises(MessageRejected, match="layout"):
        parse_acks(msg)
