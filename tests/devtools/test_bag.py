"""Bags without a ROS graph: rosbag2's message-definition and metadata.yaml formats, the MCAP file read back
with the MCAP project's own reader and ROS 2 decoder, a truncated file, and the CLI's errors."""

from __future__ import annotations

import re
import shutil
import threading
import time

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float32MultiArray, MultiArrayDimension, MultiArrayLayout

from kuka_rl.cli import main as cli_main
from kuka_rl.devtools import bag

EPISODES_TYPE = "std_msgs/msg/Float32MultiArray"
STATUS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"


def _episode(seq: int) -> Float32MultiArray:
    label = f"transitions actor=arm0 session=ab12 seq={seq}"
    return Float32MultiArray(layout=MultiArrayLayout(dim=[MultiArrayDimension(label=label, size=2, stride=6)]),
                             data=[0.5 * seq, 1.0, -2.0, 3.25, 4.0, 5.0])


def _status(k: int) -> DiagnosticArray:
    return DiagnosticArray(status=[DiagnosticStatus(name="actor", values=[KeyValue(key="episodes", value=str(k))])])


def _write_bag(directory, episodes: int = 3, statuses: int = 2) -> bag.BagWriter:
    qos = bag.qos_dict(QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    writer = bag.BagWriter(directory)
    writer.add_topic("/episodes", EPISODES_TYPE, [qos])
    writer.add_topic("/arm0/actor_status", STATUS_TYPE)
    t0 = 1_700_000_000_000_000_000
    for k in range(episodes):
        writer.write("/episodes", _episode(k), log_time_ns=t0 + k * 1_000_000)
    for k in range(statuses):
        writer.write("/arm0/actor_status", _status(k), log_time_ns=t0 + 500_000 + k * 10_000_000)
    return writer


def _msg_lines(text: str) -> list[str]:
    return re.findall(r"^MSG: (\S+)$", text, re.M)


def test_message_definitions_follow_rosbag2s_concatenated_format():
    text = bag.message_definition(EPISODES_TYPE)
    own = (bag._interface_file(EPISODES_TYPE, ".msg")).read_text()
    assert text.startswith(own)  # the type's own .msg first, with no delimiter
    assert _msg_lines(text) == ["std_msgs/MultiArrayLayout", "std_msgs/MultiArrayDimension"]
    assert f"\n{'=' * 80}\nMSG: std_msgs/MultiArrayLayout\n" in text
    # nested types once each, depth first in sorted order (rosbag2's LocalMessageDefinitionSource)
    assert _msg_lines(bag.message_definition(STATUS_TYPE)) == [
        "diagnostic_msgs/DiagnosticStatus", "diagnostic_msgs/KeyValue", "std_msgs/Header", "builtin_interfaces/Time"]
    assert bag.type_hash(EPISODES_TYPE).startswith("RIHS01_") and len(bag.type_hash(EPISODES_TYPE)) == 71
    with pytest.raises(bag.BagError, match="no_such_msgs"):
        bag.message_definition("no_such_msgs/msg/Thing")
    with pytest.raises(bag.BagError, match="invalid message type"):
        bag.message_definition("not a type")


def test_the_mcap_file_reads_back_with_the_mcap_ros2_decoder(tmp_path):
    writer = _write_bag(tmp_path / "run_bag")
    writer.close()
    assert writer.path == tmp_path / "run_bag" / "run_bag_0.mcap"
    with writer.path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        decoded = list(reader.iter_decoded_messages(log_time_order=True))
        summary = reader.get_summary()
    assert summary is not None and summary.statistics.message_count == 5  # a complete file: footer, summary
    episodes = [(m, d) for s, c, m, d in decoded if c.topic == "/episodes"]
    assert [d.layout.dim[0].label for _, d in episodes] == [
        f"transitions actor=arm0 session=ab12 seq={k}" for k in range(3)]
    assert list(episodes[2][1].data) == [1.0, 1.0, -2.0, 3.25, 4.0, 5.0]
    # the stored bytes are serialize_message's CDR (compared decoded: CDR's alignment padding is not zeroed)
    assert [deserialize_message(m.data, Float32MultiArray) for m, _ in episodes] == [_episode(k) for k in range(3)]
    assert [len(m.data) for m, _ in episodes] == [len(serialize_message(_episode(k))) for k in range(3)]
    for schema, channel, _, _ in decoded:
        assert (schema.encoding, channel.message_encoding) == ("ros2msg", "cdr")
        assert schema.data.decode() == bag.message_definition(schema.name)
        assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
    channels = {c.topic: c for _, c, _, _ in decoded}
    offered = yaml.safe_load(channels["/episodes"].metadata["offered_qos_profiles"])
    assert offered[0]["reliability"] == "reliable" and offered[0]["depth"] == 1000
    assert channels["/episodes"].metadata["topic_type_hash"] == bag.type_hash(EPISODES_TYPE)


def test_metadata_yaml_is_rosbag2s_version_9_and_matches_the_file(tmp_path):
    writer = _write_bag(tmp_path / "b")
    writer.close()
    text = (tmp_path / "b" / "metadata.yaml").read_text()
    info = yaml.safe_load(text)["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == ["b_0.mcap"] and info["message_count"] == 5
    t0 = 1_700_000_000_000_000_000
    last = t0 + 500_000 + 10_000_000
    assert info["starting_time"] == {"nanoseconds_since_epoch": t0}
    assert info["duration"] == {"nanoseconds": last - t0}
    assert info["files"] == [{"path": "b_0.mcap", "starting_time": {"nanoseconds_since_epoch": t0},
                              "duration": {"nanoseconds": last - t0}, "message_count": 5}]
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics["/episodes"]["message_count"] == 3 and topics["/arm0/actor_status"]["message_count"] == 2
    meta = topics["/episodes"]["topic_metadata"]
    assert meta["type"] == EPISODES_TYPE and meta["serialization_format"] == "cdr"
    assert meta["type_description_hash"] == bag.type_hash(EPISODES_TYPE)
    assert meta["offered_qos_profiles"][0]["history"] == "keep_last"
    with writer.path.open("rb") as f:  # the same metadata inside the MCAP file, as rosbag2's plugin writes it
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert records == {"rosbag2": {"serialized_metadata": text}}
    assert bag.bag_info(tmp_path / "b").notes == []  # metadata.yaml and the file agree


def test_bag_info_prints_topics_types_counts_and_duration(tmp_path, capsys):
    _write_bag(tmp_path / "b").close()
    assert cli_main(["bag", "info", str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^Messages: +5$", out, re.M)
    assert re.search(r"^Duration: +0\.010500000s$", out, re.M)
    assert re.search(r"Topic: /episodes +\| Type: std_msgs/msg/Float32MultiArray \| Count: 3 \| "
                     r"Serialization Format: cdr", out)
    assert re.search(r"Topic: /arm0/actor_status \| Type: diagnostic_msgs/msg/DiagnosticArray \| Count: 2", out)
    assert "Note:" not in out


def test_a_file_left_without_its_summary_is_read_up_to_its_last_chunk(tmp_path):
    writer = _write_bag(tmp_path / "b", episodes=4, statuses=0)
    writer.flush()  # what the recorder does every FLUSH_PERIOD_S: the chunk so far is on disk
    shutil.copy(writer.path, tmp_path / "copy.mcap")  # the file as a SIGKILL would leave it
    writer.close()
    killed = tmp_path / "killed"
    killed.mkdir()
    shutil.copy(tmp_path / "copy.mcap", killed / "killed_0.mcap")
    info = bag.bag_info(killed)
    assert {t.name: (t.type, t.message_count) for t in info.topics} == {
        "/episodes": (EPISODES_TYPE, 4), "/arm0/actor_status": (STATUS_TYPE, 0)}
    assert any("no metadata.yaml" in n for n in info.notes) and any("truncated" in n for n in info.notes)
    # with a metadata.yaml, the file is checked against it: what disagrees is reported, not trusted silently
    meta = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text().replace("b_0.mcap", "killed_0.mcap"))
    (killed / "metadata.yaml").write_text(yaml.safe_dump(meta))
    assert bag.bag_info(killed).notes == ["killed_0.mcap is truncated (no footer)"]  # the counts agree
    meta["rosbag2_bagfile_information"]["topics_with_message_count"][0]["message_count"] = 5
    (killed / "metadata.yaml").write_text(yaml.safe_dump(meta))
    assert bag.bag_info(killed).notes[1] == (f"/episodes: metadata.yaml says 5 x {EPISODES_TYPE}, "
                                             f"the file holds 4 x {EPISODES_TYPE}")


def _killed_mid_chunk(tmp_path):
    """A bag folder as a recorder SIGKILLed while writing its second chunk leaves it: no metadata.yaml, the
    first chunk whole (its messages written out of log-time order), the second cut short, no summary."""
    writer = bag.BagWriter(tmp_path / "b")
    writer.add_topic("/episodes", EPISODES_TYPE)
    writer.add_topic("/arm0/actor_status", STATUS_TYPE)
    t0 = 1_700_000_000_000_000_000
    for k in range(4):
        writer.write("/episodes", _episode(k), log_time_ns=t0 + k * 1_000_000)
    for k in range(2):  # received after the episodes, stamped between them
        writer.write("/arm0/actor_status", _status(k), log_time_ns=t0 + 500_000 + k * 10_000_000)
    writer.flush()
    first_chunk_end = writer.path.stat().st_size
    for k in range(4, 7):
        writer.write("/episodes", _episode(k), log_time_ns=t0 + k * 1_000_000)
    writer.flush()
    data = writer.path.read_bytes()
    writer.close()
    killed = tmp_path / "killed"
    killed.mkdir()
    (killed / "killed_0.mcap").write_bytes(data[:(first_chunk_end + len(data)) // 2])
    return killed


def test_read_messages_reads_every_whole_chunk_of_a_truncated_file_in_log_time_order(tmp_path, capsys):
    killed = _killed_mid_chunk(tmp_path)
    messages = list(bag.read_messages(killed))
    assert [(topic, log_time % 10**9) for topic, _, log_time, _ in messages] == [
        ("/episodes", 0), ("/arm0/actor_status", 500_000), ("/episodes", 1_000_000), ("/episodes", 2_000_000),
        ("/episodes", 3_000_000), ("/arm0/actor_status", 10_500_000)]
    episodes = [deserialize_message(data, Float32MultiArray) for topic, _, _, data in messages if topic == "/episodes"]
    assert episodes == [_episode(k) for k in range(4)]
    assert {type_name for _, type_name, _, _ in messages} == {EPISODES_TYPE, STATUS_TYPE}
    err = capsys.readouterr().err
    assert err == "[bag] killed_0.mcap is truncated (no footer): read up to its last whole chunk (6 messages)\n"
    assert bag.bag_info(killed).message_count == 6 and bag._truncated_note(killed / "killed_0.mcap") in err
    # one topic: still the file's count said, as bag info gives it
    assert [t for t, _, _, _ in bag.read_messages(killed, ["/arm0/actor_status"])] == ["/arm0/actor_status"] * 2
    assert "(6 messages)" in capsys.readouterr().err


def test_bag_play_plays_a_truncated_bag_and_says_so_once(tmp_path, monkeypatch, capsys):
    from tests.ros.graph import new_domain_id

    monkeypatch.setenv("ROS_DOMAIN_ID", str(new_domain_id()))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    assert cli_main(["bag", "play", str(_killed_mid_chunk(tmp_path)), "--wait", "0.1", "--rate", "1000"]) == 0
    captured = capsys.readouterr()
    assert "[bag] played 6 messages (/episodes 4, /arm0/actor_status 2)" in captured.out
    assert captured.err.count("killed_0.mcap is truncated (no footer): read up to its last whole chunk") == 1


def test_a_file_that_is_not_an_mcap_is_refused_with_a_clear_message(tmp_path, capsys):
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "junk_0.mcap").write_bytes(bytes(range(256)) * 20)
    for argv in (["bag", "info", str(junk)], ["bag", "play", str(junk), "--wait", "0.1"]):
        with pytest.raises(SystemExit) as excinfo:
            cli_main(argv)
        assert excinfo.value.code == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("kuka_rl bag: error: ") and "junk_0.mcap' is not an MCAP file" in err, argv
    # cut within its first 8 bytes, a file is a killed recorder's, empty, not something else
    (junk / "junk_0.mcap").write_bytes(bag.MCAP_MAGIC[:5])
    assert bag.bag_info(junk).message_count == 0 and list(bag.read_messages(junk)) == []


def test_qos_profiles_round_trip_through_the_metadata_form():
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    entry = bag.qos_dict(latched)
    assert entry["durability"] == "transient_local" and entry["reliability"] == "reliable"
    back = bag.qos_profile(entry)
    assert (back.reliability, back.durability, back.depth) == (latched.reliability, latched.durability, 1)
    plain = bag.qos_profile({"history": "unknown", "depth": 0, "reliability": "best_effort"})
    assert plain.reliability == ReliabilityPolicy.BEST_EFFORT and plain.depth == bag.QUEUE_DEPTH


def test_bad_arguments_fail_with_a_clear_message(tmp_path, capsys):
    _write_bag(tmp_path / "b").close()
    cases = [
        (["bag", "record", "-o", str(tmp_path / "b"), "/episodes"], "already exists and is not empty"),
        (["bag", "record", "-o", str(tmp_path / "new")], "name the topics to record, or --all"),
        (["bag", "record", "-o", str(tmp_path / "new"), "--all", "/x"], "name the topics to record, or --all"),
        (["bag", "record", "-o", str(tmp_path / "new"), "/x:not/a/type/at/all"], "invalid message type"),
        (["bag", "info", str(tmp_path / "missing")], "is not a bag folder"),
        (["bag", "info", str(tmp_path)], "is not a bag"),
        (["bag", "play", str(tmp_path / "b"), "--topics", "/nope"], "/nope not in the bag"),
        (["bag", "play", str(tmp_path / "b"), "--rate", "0"], "--rate: must be a finite speed factor >= 0.001, got 0"),
        (["bag", "play", str(tmp_path / "b"), "--rate", "1e-9", "--wait", "0.1"],
         "--rate: must be a finite speed factor >= 0.001, got 1e-09"),
        (["bag", "play", str(tmp_path / "b"), "--rate", "inf", "--wait", "0.1"], "got inf"),
    ]
    for argv, fragment in cases:
        with pytest.raises(SystemExit) as excinfo:
            cli_main(argv)
        assert excinfo.value.code == 2, argv
        assert fragment in capsys.readouterr().err, argv
    assert not (tmp_path / "new").exists()  # refused before anything was written


@pytest.mark.parametrize(("topic", "fragment"), [
    ("/foo:std_msgs/msg/Nope", "cannot record /foo: no message type 'Nope' in std_msgs.msg"),
    ("/foo:no_such_msgs/msg/Thing", "cannot record /foo: message package 'no_such_msgs' is not installed"),
    ("bad topic", "invalid topic name 'bad topic': topic name must not contain characters other than"),
    ("/9bad:std_msgs/msg/String", "invalid topic name '/9bad': topic name must not have a token that starts with a"),
    ("/a//b", "invalid topic name '/a//b': topic name must not contain repeated '/'"),
])
def test_record_refuses_a_bad_topic_or_type_before_making_the_folder(tmp_path, monkeypatch, capsys, topic, fragment):
    monkeypatch.setenv("ROS_DOMAIN_ID", "91")
    monkeypatch.setattr(bag, "_record_into", lambda *a: pytest.fail("recorded despite a bad argument"))
    out = tmp_path / "x" / "b1"
    # every argument is checked: not only the first, nor only the last of one name (/foo:TYPE then /foo)
    with pytest.raises(SystemExit) as excinfo:
        cli_main(["bag", "record", "-o", str(out), "/episodes:std_msgs/msg/Float32MultiArray", topic, "/foo"])
    assert excinfo.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("kuka_rl bag: error: ") and fragment in err and err.count("\n") == 1, err
    assert not (tmp_path / "x").exists()  # the corrected command is not refused for a folder left behind


def test_play_waits_any_recorded_gap_at_the_slowest_rate_without_overflowing(tmp_path, monkeypatch, capsys):
    """Two messages 1e7 s apart at --rate 0.001: a wait of 1e10 s, which one Event.wait raises OverflowError for;
    the play is stopped (as Ctrl-C stops it) during that wait, after the first message."""
    from tests.ros.graph import new_domain_id

    monkeypatch.setenv("ROS_DOMAIN_ID", str(new_domain_id()))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with bag.BagWriter(tmp_path / "gap") as writer:
        writer.add_topic("/episodes", EPISODES_TYPE)
        for k in range(2):
            writer.write("/episodes", _episode(k), log_time_ns=1_700_000_000_000_000_000 + k * 10**16)
    stop = threading.Event()
    timer = threading.Timer(1.0, stop.set)
    timer.start()
    try:
        published = bag.play(tmp_path / "gap", rate=0.001, wait_s=0.1, stop=stop)  # bag.MIN_RATE
    finally:
        timer.cancel()
    assert published == {"/episodes": 1}
    assert "[bag] played 1 messages (/episodes 1)" in capsys.readouterr().out


def test_the_players_wait_is_sliced_and_ends_at_its_deadline_or_stop():
    stop = threading.Event()
    start = time.monotonic()
    assert bag._wait_until(stop, start + 0.2) is False and time.monotonic() - start >= 0.2
    threading.Timer(0.2, stop.set).start()
    assert bag._wait_until(stop, time.monotonic() + 1e12) is True  # past threading.TIMEOUT_MAX
    assert time.monotonic() - start < 0.2 + 0.2 + bag.WAIT_SLICE_S


class _FakeSubscription:
    def __init__(self, msg_type, qos: QoSProfile, matched: list[int]) -> None:
        self.msg_type, self.qos_profile, self._matched = msg_type, qos, matched

    def get_publisher_count(self) -> int:
        return self._matched[0]


class _FakeNode:
    """A graph with one publisher on /episodes whose subscription matches ``matched[0]`` publishers."""

    def __init__(self, offered: QoSProfile, matched: list[int]) -> None:
        self.offered, self.matched = offered, matched
        self.created: list[QoSProfile] = []
        self.destroyed = 0

    def get_topic_names_and_types(self):
        return [("/episodes", [EPISODES_TYPE])]

    def get_publishers_info_by_topic(self, topic):
        return [type("Info", (), {"qos_profile": self.offered})()]

    def create_subscription(self, msg_type, topic, callback, qos, raw):
        self.created.append(qos)
        return _FakeSubscription(msg_type, qos, self.matched)

    def destroy_subscription(self, subscription) -> None:
        self.destroyed += 1


def test_the_recorder_subscribes_again_when_its_subscription_cannot_hear_the_publishers(tmp_path, monkeypatch):
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    out = tmp_path / "log"
    with bag.BagWriter(tmp_path / "qos") as writer, out.open("w") as log:
        node = _FakeNode(best_effort, [0])  # a typed topic subscribed before its best-effort publisher appeared
        recorder = bag.Recorder(node, writer, {"/episodes": EPISODES_TYPE}, out=log)
        assert [q.reliability for q in node.created] == [ReliabilityPolicy.RELIABLE]
        recorder.scan()
        node.matched[0] = 1
        recorder.scan()
        assert [q.reliability for q in node.created] == [ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT]
        assert node.destroyed == recorder.resubscriptions == 1
        assert writer.topics["/episodes"].type == EPISODES_TYPE

    with bag.BagWriter(tmp_path / "unmatched") as writer, out.open("a") as log:
        node = _FakeNode(reliable, [1])  # matched: left alone however long
        recorder = bag.Recorder(node, writer, {"/episodes": EPISODES_TYPE}, out=log)
        monkeypatch.setattr(bag, "UNMATCHED_GRACE_S", 0.0)
        recorder.scan()
        assert len(node.created) == 1 and recorder.resubscriptions == 0
        node.matched[0] = 0  # a publisher on the graph, none matched: made again once the grace is over
        monkeypatch.setattr(bag, "UNMATCHED_GRACE_S", 3600.0)
        recorder.scan()
        assert recorder.resubscriptions == 0
        monkeypatch.setattr(bag, "UNMATCHED_GRACE_S", 0.0)
        recorder.scan()
        assert recorder.resubscriptions == node.destroyed == 1 and len(node.created) == 2
        assert node.created[1].reliability == ReliabilityPolicy.RELIABLE
        recorder.scan()
        recorder.scan()  # still unmatched (e.g. another type under the name): said once, not made again
        assert recorder.resubscriptions == 1 and len(node.created) == 2
    text = out.read_text()
    assert text.count("after subscribing again: not trying further") == 1
    assert "/episodes: a best-effort publisher: subscribing best-effort" in text
    assert "/episodes: 1 publisher(s) on the graph, 0 matched for 0 s: subscribing again" in text
