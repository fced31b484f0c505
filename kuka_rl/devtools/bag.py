"""Bags: `kuka_rl bag record|info|play`, rosbag2's folder format written with the MCAP project's Python
library (rosbag2 itself is not installable from the Jazzy PyPI wheels).

A bag is a folder, as ``ros2 bag record -s mcap`` leaves it::

    <name>/metadata.yaml    rosbag2_bagfile_information, version 9 (Jazzy's): topics with their type,
                            serialization format, offered QoS profiles, type hash and message count;
                            start, duration, message count, files
    <name>/<name>_0.mcap    profile "ros2"; one schema per type, encoding "ros2msg": the .msg text with
                            every nested definition after a "====...=" / "MSG: pkg/Type" line, built as
                            rosbag2 builds it from the installed .msg files; one channel per topic,
                            message encoding "cdr", with rosbag2's ``offered_qos_profiles`` and
                            ``topic_type_hash`` metadata; a "rosbag2" metadata record at the end

so ``ros2 bag info/play`` on a full ROS install, Foxglove and the ``mcap`` / ``mcap-ros2-support``
readers open it. Messages are stored as the CDR bytes that arrived (rclpy raw subscriptions; what
``rclpy.serialization.serialize_message`` makes of the message, ``BagWriter.write``), with log time =
receive time and publish time = the publisher's source time, as rosbag2 stores them.

The recorder subscribes to each topic once it is on the graph (or at once, given ``TOPIC:TYPE``), with
the publishers' reliability and durability (rosbag2's rule), and closes the file chunk every
``FLUSH_PERIOD_S``: a recorder stopped by Ctrl-C or SIGTERM writes a complete file and metadata.yaml; one
killed outright leaves an MCAP file without its summary that ``bag info`` and ``bag play`` still read up to
the last whole chunk (``_McapScan``, the one reader that needs no summary).
Like ``ros2 bag record``, it hears what is published after its subscription matched the publisher.

rclpy is imported only where the code talks to DDS or serializes; the definitions, the writer's
bookkeeping and ``bag info`` need no ROS context.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import struct
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, BinaryIO, TextIO

import yaml

from kuka_rl.devtools.ros_domain import domain_id
from kuka_rl.stop_signals import stop_on_signals

STORAGE_ID = "mcap"
METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9  # rosbag2 Jazzy's BagMetadata version (structured QoS profiles)
ROS_DISTRO = "jazzy"
PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
DELIMITER = "=" * 80
FLUSH_PERIOD_S = 1.0  # the open MCAP chunk is closed and written at least this often while recording
SCAN_PERIOD_S = 0.5  # the recorder looks for new topics on the graph this often
# A subscription that has matched fewer publishers than the graph shows for this long is made again, once (under
# heavy load a launched run's bag once held none of the sim's topics, the cause not found; the line said then is
# what tells the next time).
UNMATCHED_GRACE_S = 10.0
# History of the recorder's subscriptions and the player's publishers (DDS does not tell a publisher's
# depth: rosbag2 records it as 0): room for bursts, e.g. an actor's outbox sent at once when a learner appears.
QUEUE_DEPTH = 1000
COMPRESSIONS = ("zstd", "lz4", "none")
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
               "uint32", "int64", "uint64", "string", "wstring"}
# rosbag2's LocalMessageDefinitionSource: the field types of a .msg text ("pkg/Bar" in "pkg/Bar[] bar")
_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_TYPE_NAME_RE = re.compile(r"^([a-zA-Z0-9_]+)/(?:msg/)?([a-zA-Z0-9_]+)$")


#: printed once the typed topics are subscribed: `kuka_rl launch --record` starts the nodes after it
READY_LINE = "[bag] subscribed"

class BagError(ValueError):
    """A bag that cannot be written or read as asked (an existing folder, not a bag, an unknown type, ...)."""


# ------------------------------------------------------------------------------ message definitions


def share_dirs() -> list[Path]:
    """Where ROS packages' share/<pkg>/msg folders are: AMENT_PREFIX_PATH (a sourced ROS install), then the
    environment's prefix, where the ROS wheels put them (``<venv>/share``), and those beside site-packages."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    for entry in sys.path:
        parts = Path(entry).parts
        if "site-packages" in parts:  # <prefix>/lib/pythonX.Y/site-packages
            prefixes.append(Path(*parts[:parts.index("site-packages") - 2]))
    seen: list[Path] = []
    for share in (p / "share" for p in prefixes):
        if share.is_dir() and share not in seen:
            seen.append(share)
    return seen


def type_name_of(message: Any) -> str:
    """``pkg/msg/Type`` of a message object or class (rosidl puts them in ``pkg.msg._module``)."""
    cls = message if isinstance(message, type) else type(message)
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def _split_type(type_name: str) -> tuple[str, str]:
    match = _TYPE_NAME_RE.match(type_name.strip())
    if match is None:
        raise BagError(f"invalid message type {type_name!r}; expected e.g. std_msgs/msg/Float32MultiArray")
    return match.group(1), match.group(2)


def _interface_file(type_name: str, suffix: str) -> Path:
    package, name = _split_type(type_name)
    for share in share_dirs():
        path = share / package / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    raise BagError(f"no {name}{suffix} of package {package!r} under {', '.join(map(str, share_dirs()))} "
                   f"(type {type_name!r}: is its interface package installed?)")


def _dependencies(text: str, package: str) -> set[str]:
    found = set()
    for match in _FIELD_TYPE_RE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        found.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return found


def message_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text of a message type, exactly as rosbag2 stores it: the type's .msg file,
    then each nested type (sorted, depth first, once) after ``"\\n" + 80 "=" + "\\nMSG: pkg/Type\\n"``."""
    seen: set[str] = set()

    def text_of(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"message definition of {type_name!r} nests too deep")
        text = _interface_file(name, ".msg").read_text()
        package, _ = _split_type(name)
        for dependency in sorted(_dependencies(text, package)):
            if dependency not in seen:
                seen.add(dependency)
                text += f"\n{DELIMITER}\nMSG: {dependency}\n" + text_of(dependency, depth - 1)
        return text

    return text_of(type_name, 50)


def type_hash(type_name: str) -> str:
    """The type's RIHS01 hash from its installed type description (share/<pkg>/msg/<Type>.json); '' if none."""
    package, name = _split_type(type_name)
    try:
        description = json.loads(_interface_file(type_name, ".json").read_text())
    except (BagError, OSError, ValueError):
        return ""
    for entry in description.get("type_hashes", []):
        if entry.get("type_name") == f"{package}/msg/{name}":
            return str(entry.get("hash_string", ""))
    return ""


# ------------------------------------------------------------------------------ QoS as rosbag2 writes it


def _duration(ns: int) -> dict[str, int]:
    return {"sec": int(ns) // 1_000_000_000, "nsec": int(ns) % 1_000_000_000}


def qos_dict(profile: Any) -> dict[str, Any]:
    """An rclpy ``QoSProfile`` as one entry of rosbag2's (version 9) ``offered_qos_profiles``."""
    return {
        "history": profile.history.name.lower(),
        "depth": int(profile.depth),
        "reliability": profile.reliability.name.lower(),
        "durability": profile.durability.name.lower(),
        "deadline": _duration(profile.deadline.nanoseconds),
        "lifespan": _duration(profile.lifespan.nanoseconds),
        "liveliness": profile.liveliness.name.lower(),
        "liveliness_lease_duration": _duration(profile.liveliness_lease_duration.nanoseconds),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def qos_profile(entry: dict[str, Any]) -> Any:
    """An rclpy ``QoSProfile`` from a recorded ``offered_qos_profiles`` entry (for playing it back)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    def policy(enum: Any, key: str, default: Any) -> Any:
        return enum.__members__.get(str(entry.get(key, "")).upper(), default)

    durability = policy(DurabilityPolicy, "durability", DurabilityPolicy.VOLATILE)
    # a latched topic keeps its last message for late joiners (one, as /policy_weights' publisher does)
    depth = 1 if durability == DurabilityPolicy.TRANSIENT_LOCAL else QUEUE_DEPTH
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=policy(ReliabilityPolicy, "reliability", ReliabilityPolicy.RELIABLE),
                      durability=durability)


# ------------------------------------------------------------------------------ writing


@dataclasses.dataclass
class TopicRecord:
    """One recorded topic: metadata.yaml's ``topic_metadata`` plus its message count."""

    name: str
    type: str
    offered_qos_profiles: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    type_description_hash: str = ""
    serialization_format: str = MESSAGE_ENCODING
    message_count: int = 0

    def metadata(self) -> dict[str, Any]:
        return {"topic_metadata": {"name": self.name, "type": self.type,
                                   "serialization_format": self.serialization_format,
                                   "offered_qos_profiles": self.offered_qos_profiles,
                                   "type_description_hash": self.type_description_hash},
                "message_count": self.message_count}


def _write_atomically(path: Path, text: str) -> None:
    """Temp file in the same folder, fsync, rename: a reader sees the old file or the new one (torch-free,
    unlike kuka_rl.checkpoint's, so the recorder starts fast)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def bag_file_name(directory: str | Path) -> str:
    """rosbag2's name for a bag's first (here: only) storage file: ``<folder name>_0.mcap``."""
    return f"{Path(directory).resolve().name}_0.{STORAGE_ID}"


class BagWriter:
    """Writes one bag folder; ``add_topic`` each topic, then ``write`` / ``write_serialized``, then ``close``.

    The folder must not exist or be empty (ros2 bag record refuses an existing one too). Not thread-safe:
    call it from one thread (the recorder's executor thread).
    """

    def __init__(self, directory: str | Path, compression: str = "zstd", chunk_size: int = 1024 * 1024) -> None:
        from mcap import __version__ as mcap_version
        from mcap.writer import CompressionType, Writer

        if compression not in COMPRESSIONS:
            raise BagError(f"--compression must be one of {', '.join(COMPRESSIONS)}, got {compression!r}")
        self.directory = Path(directory)
        if self.directory.exists() and not self.directory.is_dir():
            raise BagError(f"bag folder {str(self.directory)!r} is a file")
        if self.directory.is_dir() and any(self.directory.iterdir()):
            raise BagError(f"bag folder {str(self.directory)!r} already exists and is not empty; "
                           "choose another -o or remove it")
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = self.directory / bag_file_name(self.directory)
        self._file = self.path.open("wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType[compression.upper()])
        self._writer.start(profile=PROFILE, library=f"kuka_rl bag (mcap python {mcap_version})")
        self.topics: dict[str, TopicRecord] = {}
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.message_count = 0
        self._last_flush = time.monotonic()
        self.closed = False

    def add_topic(self, name: str, type_name: str, offered_qos: Sequence[dict[str, Any]] = ()) -> TopicRecord:
        """Registers a topic (its schema once per type, its channel); ``BagError`` if the type is unknown here."""
        if name in self.topics:
            raise BagError(f"topic {name!r} is already in the bag")
        if type_name not in self._schemas:
            definition = message_definition(type_name)
            self._schemas[type_name] = self._writer.register_schema(type_name, SCHEMA_ENCODING, definition.encode())
        record = TopicRecord(name, type_name, list(offered_qos), type_hash(type_name))
        # rosbag2's channel metadata (its reader takes the QoS from here when metadata.yaml is missing)
        channel_metadata = {"offered_qos_profiles": _qos_yaml(record.offered_qos_profiles),
                            "topic_type_hash": record.type_description_hash}
        self._channels[name] = self._writer.register_channel(name, MESSAGE_ENCODING, self._schemas[type_name],
                                                             channel_metadata)
        self.topics[name] = record
        return record

    def add_offered_qos(self, name: str, profiles: Iterable[dict[str, Any]]) -> None:
        """Adds QoS profiles of publishers seen after the topic was added (kept for metadata.yaml)."""
        known = self.topics[name].offered_qos_profiles
        known.extend(p for p in profiles if p not in known)

    def write_serialized(self, topic: str, data: bytes, log_time_ns: int | None = None,
                         publish_time_ns: int | None = None) -> None:
        """One message as CDR bytes (a raw subscription's); times in ns since the epoch (default: now)."""
        log_time = time.time_ns() if log_time_ns is None else int(log_time_ns)
        publish_time = log_time if not publish_time_ns else int(publish_time_ns)
        self._writer.add_message(self._channels[topic], log_time=log_time, data=bytes(data),
                                 publish_time=publish_time, sequence=self.topics[topic].message_count)
        self.topics[topic].message_count += 1
        self.message_count += 1
        self.first_ns = log_time if self.first_ns is None else min(self.first_ns, log_time)
        self.last_ns = log_time if self.last_ns is None else max(self.last_ns, log_time)
        if time.monotonic() - self._last_flush >= FLUSH_PERIOD_S:
            self.flush()

    def write(self, topic: str, message: Any, log_time_ns: int | None = None) -> None:
        """One message object, serialized with ``rclpy.serialization.serialize_message``."""
        from rclpy.serialization import serialize_message

        self.write_serialized(topic, serialize_message(message), log_time_ns)

    def flush(self) -> None:
        """Closes the open chunk and writes it out: what a killed recorder leaves is readable up to here."""
        self._writer.flush()
        self._last_flush = time.monotonic()

    def metadata(self) -> dict[str, Any]:
        """metadata.yaml's content (rosbag2_bagfile_information, version 9)."""
        start = self.first_ns or 0
        duration = (self.last_ns - self.first_ns) if self.first_ns is not None else 0
        file_name = self.path.name
        return {"rosbag2_bagfile_information": {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE_ID,
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": [t.metadata() for t in self.topics.values()],
            "compression_format": "",  # rosbag2's file/message compression: none (MCAP chunks may be compressed)
            "compression_mode": "",
            "relative_file_paths": [file_name],
            "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": self.message_count}],
            "custom_data": None,
            "ros_distro": ROS_DISTRO,
        }}

    def close(self) -> None:
        """Finishes the MCAP file (summary, indexes, rosbag2's metadata record) and writes metadata.yaml."""
        if self.closed:
            return
        self.closed = True
        text = yaml.safe_dump(self.metadata(), sort_keys=False)
        try:
            self._writer.add_metadata("rosbag2", {"serialized_metadata": text})
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()
        _write_atomically(self.directory / METADATA_FILE, text)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _qos_yaml(profiles: list[dict[str, Any]]) -> str:
    return yaml.safe_dump(profiles, sort_keys=False) if profiles else ""


# ------------------------------------------------------------------------------ recording


def parse_topic_argument(text: str) -> tuple[str, str | None]:
    """``/episodes`` or ``/episodes:std_msgs/msg/Float32MultiArray`` (a topic name holds no ':'); the name
    checked as the topic tools check it, since one ROS refuses would be waited for forever."""
    from kuka_rl.devtools.topic_tools import TopicNameError, checked_topic

    name, _, type_name = text.partition(":")
    try:
        topic = checked_topic(name)
    except TopicNameError as error:
        raise BagError(str(error)) from None
    if type_name:
        _split_type(type_name)
    return topic, type_name or None


def check_record_type(topic: str, type_name: str) -> None:
    """``BagError`` unless ``type_name`` imports and its .msg definitions are installed: what the recorder
    needs to subscribe and write the schema, checked before the bag folder exists (else it records nothing)."""
    from kuka_rl.devtools.topic_tools import ToolError, import_message_type

    try:
        import_message_type(type_name)
        message_definition(type_name)
    except (ToolError, BagError) as error:
        raise BagError(f"cannot record {topic}: {error}") from None


class Recorder:
    """Subscribes to the requested topics (or all) as they appear and writes what arrives to a ``BagWriter``."""

    def __init__(self, node: Any, writer: BagWriter, topics: dict[str, str | None] | None,
                 include_hidden: bool = False, out: TextIO | None = None) -> None:
        self.node, self.writer = node, writer
        self.wanted = topics  # None: every topic on the graph
        self.include_hidden = include_hidden
        self.out = out if out is not None else sys.stdout
        self.subscriptions: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._unmatched_since: dict[str, float] = {}
        self._unmatched_tries: dict[str, int] = {}  # 1: made again for being unmatched; 2: given up
        self.resubscriptions = 0
        for topic, type_name in (topics or {}).items():
            if type_name is not None:
                self._subscribe(topic, type_name, [])

    def _say(self, text: str) -> None:
        print(f"[bag] {text}", file=self.out, flush=True)

    def scan(self) -> None:
        """Subscribes to wanted topics that are now on the graph; notes publishers' QoS for metadata.yaml."""
        from kuka_rl.devtools.topic_tools import is_hidden_name

        for topic, types in self.node.get_topic_names_and_types():
            if self.wanted is not None and topic not in self.wanted:
                continue
            if self.wanted is None and is_hidden_name(topic) and not self.include_hidden:
                continue
            offered = [info.qos_profile for info in self.node.get_publishers_info_by_topic(topic)]
            if topic in self.subscriptions:
                self.writer.add_offered_qos(topic, [qos_dict(q) for q in offered])
                self._keep_matched(topic, offered)
            elif offered and topic not in self._skipped:
                if len(types) > 1:
                    self._say(f"{topic} has several types ({', '.join(types)}): recording {types[0]}")
                self._subscribe(topic, types[0], offered)

    def _keep_matched(self, topic: str, offered: list[Any]) -> None:
        """Makes a subscription again when it cannot hear the topic's publishers: a typed topic is subscribed
        reliable before any publisher is known, which a best-effort publisher (a driver's sensor-data QoS)
        never matches; and, once, one left unmatched by discovery for ``UNMATCHED_GRACE_S``."""
        from rclpy.qos import ReliabilityPolicy

        subscription = self.subscriptions[topic]
        reliable = subscription.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        if reliable and any(q.reliability == ReliabilityPolicy.BEST_EFFORT for q in offered):
            self._resubscribe(topic, offered, "a best-effort publisher: subscribing best-effort")
            return
        if not offered or subscription.get_publisher_count() >= len(offered):
            self._unmatched_since.pop(topic, None)
            return
        since = self._unmatched_since.setdefault(topic, time.monotonic())
        tries = self._unmatched_tries.get(topic, 0)
        if time.monotonic() - since < UNMATCHED_GRACE_S or tries > 1:
            return
        self._unmatched_tries[topic] = tries + 1
        unmatched = (f"{len(offered)} publisher(s) on the graph, {subscription.get_publisher_count()} matched for "
                     f"{UNMATCHED_GRACE_S:.0f} s")
        if tries == 1:  # once only: a publisher of another type under the name never matches
            self._say(f"{topic}: {unmatched} after subscribing again: not trying further")
        else:
            self._resubscribe(topic, offered, f"{unmatched}: subscribing again")

    def _resubscribe(self, topic: str, offered: list[Any], why: str) -> None:
        subscription = self.subscriptions.pop(topic)
        self.node.destroy_subscription(subscription)
        self._unmatched_since.pop(topic, None)
        self.resubscriptions += 1
        self._say(f"{topic}: {why}")
        self._create_subscription(topic, subscription.msg_type, offered)

    def _subscribe(self, topic: str, type_name: str, offered: list[Any]) -> None:
        from kuka_rl.devtools.topic_tools import ToolError, import_message_type

        try:
            msg_type = import_message_type(type_name)
            self.writer.add_topic(topic, type_name, [qos_dict(q) for q in offered])
        except (ToolError, BagError) as error:
            self._skipped.add(topic)
            self._say(f"not recording {topic}: {error}")
            return
        self._create_subscription(topic, msg_type, offered)
        self._say(f"recording {topic} ({type_name})")

    def _create_subscription(self, topic: str, msg_type: Any, offered: list[Any]) -> None:
        from kuka_rl.devtools.topic_tools import choose_qos

        def on_message(data: bytes, info: Any) -> None:
            received, source = _timestamps(info)
            self.writer.write_serialized(topic, data, received, source)

        self.subscriptions[topic] = self.node.create_subscription(
            msg_type, topic, on_message, choose_qos(offered, QUEUE_DEPTH), raw=True)


def _timestamps(info: Any) -> tuple[int | None, int | None]:
    """(receive, source) times in ns from rclpy's message info; None where the middleware gives none."""
    if not isinstance(info, dict):
        return None, None
    received, source = info.get("received_timestamp") or None, info.get("source_timestamp") or None
    return received, source


def record(directory: str | Path, topics: Sequence[str] = (), all_topics: bool = False,
           include_hidden: bool = False, compression: str = "zstd", out: TextIO | None = None,
           stop: threading.Event | None = None) -> BagWriter:
    """``kuka_rl bag record``: records until Ctrl-C / SIGTERM (or ``stop`` is set), then closes the bag."""
    if bool(topics) == bool(all_topics):
        raise BagError("name the topics to record, or --all (not both)")
    parsed = [parse_topic_argument(t) for t in topics]
    for topic, type_name in parsed:  # each argument, before the folder exists
        if type_name is not None:
            check_record_type(topic, type_name)
    wanted = None if all_topics else dict(parsed)
    out = out if out is not None else sys.stdout
    stop = stop if stop is not None else threading.Event()
    domain_id()  # a bad ROS_DOMAIN_ID fails here, before the folder is made
    with stop_on_signals(stop, second_forces=False):
        writer = BagWriter(directory, compression=compression)  # an existing bag fails here, before DDS
        try:
            _record_into(writer, wanted, include_hidden, out, stop)
        finally:
            writer.close()
    counts = ", ".join(f"{t.name} {t.message_count}" for t in writer.topics.values()) or "no topic"
    print(f"[bag] wrote {writer.directory}: {writer.message_count} messages ({counts})", file=out, flush=True)
    return writer


def _record_into(writer: BagWriter, wanted: dict[str, str | None] | None, include_hidden: bool, out: TextIO,
                 stop: threading.Event) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from kuka_rl.devtools.topic_tools import NODE_NAME_PREFIX

    context = Context()
    rclpy.init(args=[], context=context, domain_id=domain_id(), signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node(f"{NODE_NAME_PREFIX}_bag_record_{os.getpid()}", context=context,
                                 start_parameter_services=False, enable_rosout=False)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        what = "every topic" if wanted is None else ", ".join(wanted)
        print(f"[bag] recording {what} to {writer.path}", file=out, flush=True)
        recorder = Recorder(node, writer, wanted, include_hidden, out)
        print(f"{READY_LINE} ({len(recorder.subscriptions)} topics)", file=out, flush=True)
        next_scan = 0.0
        while not stop.is_set():
            if time.monotonic() >= next_scan:
                recorder.scan()
                next_scan = time.monotonic() + SCAN_PERIOD_S
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() - writer._last_flush >= FLUSH_PERIOD_S:
                writer.flush()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


# ------------------------------------------------------------------------------ reading


@dataclasses.dataclass
class BagInfo:
    """What ``kuka_rl bag info`` prints; ``notes`` say where metadata.yaml and the file disagree."""

    directory: Path
    files: list[Path]
    topics: list[TopicRecord]
    start_ns: int
    duration_ns: int
    message_count: int
    ros_distro: str = ""
    notes: list[str] = dataclasses.field(default_factory=list)

    @property
    def size(self) -> int:
        return sum(f.stat().st_size for f in self.files if f.is_file())


def read_metadata(directory: str | Path) -> dict[str, Any]:
    """metadata.yaml's rosbag2_bagfile_information; ``BagError`` naming what is missing or wrong."""
    path = Path(directory) / METADATA_FILE
    if not Path(directory).is_dir():
        raise BagError(f"{str(directory)!r} is not a bag folder (no such directory)")
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise BagError(f"{str(path)!r} does not exist") from None
    except (OSError, yaml.YAMLError) as error:
        raise BagError(f"{str(path)!r} cannot be read: {error}") from None
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{str(path)!r} has no rosbag2_bagfile_information")
    for key in ("version", "storage_identifier", "relative_file_paths", "topics_with_message_count"):
        if key not in info:
            raise BagError(f"{str(path)!r} lacks rosbag2_bagfile_information.{key}")
    if info["storage_identifier"] != STORAGE_ID:
        raise BagError(f"{str(path)!r}: storage {info['storage_identifier']!r}; kuka_rl reads only {STORAGE_ID}")
    return info


def _topic_from_metadata(entry: dict[str, Any]) -> TopicRecord:
    meta = entry["topic_metadata"]
    profiles = meta.get("offered_qos_profiles") or []
    if isinstance(profiles, str):  # metadata versions < 9: a YAML string
        profiles = yaml.safe_load(profiles) or []
    return TopicRecord(meta["name"], meta["type"], profiles, meta.get("type_description_hash", ""),
                       meta.get("serialization_format", MESSAGE_ENCODING), int(entry.get("message_count", 0)))


def _mcap_files(directory: Path) -> list[Path]:
    return sorted(directory.glob(f"*.{STORAGE_ID}"))


MCAP_MAGIC = b"\x89MCAP0\r\n"  # the first (and, in a finished file, the last) 8 bytes of every MCAP file


def _check_magic(f: BinaryIO, path: str | Path) -> None:
    """``BagError`` unless the file begins as an MCAP file does (or is cut short within its magic): a file of
    something else is not a bag, where a killed recorder's is one read up to where it stops."""
    head = f.read(len(MCAP_MAGIC))
    f.seek(0)
    if head != MCAP_MAGIC[:len(head)]:
        raise BagError(f"{str(path)!r} is not an MCAP file (it does not begin with the MCAP magic)")


class _McapScan:
    """One MCAP file read record by record (no summary needed), the one reader of files that may be truncated:
    ``messages()`` stops quietly after the last whole record, so a killed recorder's file is read up to its last
    whole chunk; ``channels`` (id: (topic, type)) and ``complete`` (the footer was read) fill in as it goes."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.channels: dict[int, tuple[str, str]] = {}
        self.complete = False

    def messages(self) -> Iterator[tuple[str, str, Any]]:
        """(topic, type, mcap Message record) in file order."""
        from mcap.exceptions import McapError
        from mcap.records import Channel, Footer, Message, Schema
        from mcap.stream_reader import StreamReader

        schemas: dict[int, str] = {}
        with open(self.path, "rb") as f:
            _check_magic(f, self.path)
            try:
                for rec in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                    if isinstance(rec, Schema):
                        schemas[rec.id] = rec.name
                    elif isinstance(rec, Channel):
                        self.channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
                    elif isinstance(rec, Message) and rec.channel_id in self.channels:
                        yield (*self.channels[rec.channel_id], rec)
                    elif isinstance(rec, Footer):
                        self.complete = True
            except (McapError, EOFError, struct.error):  # truncated: keep what was read
                pass


def scan_mcap(path: str | Path) -> tuple[dict[str, tuple[str, int]], int | None, int | None, bool]:
    """({topic: (type, count)}, first log time, last log time, complete) of an MCAP file, read record by
    record, so a file a killed recorder left without its summary is read up to its last whole chunk;
    ``BagError`` if it is not an MCAP file."""
    scan = _McapScan(path)
    counts: dict[str, int] = {}
    first = last = None
    for topic, _, message in scan.messages():
        counts[topic] = counts.get(topic, 0) + 1
        first = message.log_time if first is None else min(first, message.log_time)
        last = message.log_time if last is None else max(last, message.log_time)
    types = {topic: type_name for topic, type_name in scan.channels.values()}
    return {t: (type_name, counts.get(t, 0)) for t, type_name in types.items()}, first, last, scan.complete


def _truncated_note(path: Path) -> str:
    return f"{path.name} is truncated (no footer): read up to its last whole chunk"


def bag_info(directory: str | Path) -> BagInfo:
    """A bag's topics, types, counts and duration: metadata.yaml checked against its MCAP file(s); without
    metadata.yaml (a recorder that was killed) everything is read from the MCAP file, with a note."""
    directory = Path(directory)
    if not directory.is_dir():
        raise BagError(f"{str(directory)!r} is not a bag folder (no such directory)")
    notes: list[str] = []
    if (directory / METADATA_FILE).exists():
        meta = read_metadata(directory)
        files = [directory / p for p in meta["relative_file_paths"]]
        topics = [_topic_from_metadata(e) for e in meta["topics_with_message_count"]]
        info = BagInfo(directory, files, topics, int(meta.get("starting_time", {}).get("nanoseconds_since_epoch", 0)),
                       int(meta.get("duration", {}).get("nanoseconds", 0)), int(meta.get("message_count", 0)),
                       str(meta.get("ros_distro", "")), notes)
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise BagError(f"{str(directory / METADATA_FILE)!r} names {', '.join(missing)}, which does not exist")
        _check_against_files(info)
        return info
    files = _mcap_files(directory)
    if not files:
        raise BagError(f"{str(directory)!r} is not a bag: no {METADATA_FILE} and no .{STORAGE_ID} file")
    notes.append(f"no {METADATA_FILE} (the recorder did not finish): read from the {STORAGE_ID} file")
    topics, first, last = [], None, None
    for f in files:
        found, f_first, f_last, complete = scan_mcap(f)
        if not complete:
            notes.append(_truncated_note(f))
        topics += [TopicRecord(name, type_name, message_count=n) for name, (type_name, n) in found.items()]
        first = f_first if first is None or (f_first is not None and f_first < first) else first
        last = f_last if last is None or (f_last is not None and f_last > last) else last
    return BagInfo(directory, files, topics, first or 0, (last - first) if first is not None else 0,
                   sum(t.message_count for t in topics), "", notes)


def _check_against_files(info: BagInfo) -> None:
    found: dict[str, tuple[str, int]] = {}
    for f in info.files:
        counts, _, _, complete = scan_mcap(f)
        if not complete:
            info.notes.append(f"{f.name} is truncated (no footer)")
        for topic, (type_name, n) in counts.items():
            found[topic] = (type_name, found.get(topic, (type_name, 0))[1] + n)
    for topic in info.topics:
        type_name, n = found.get(topic.name, (topic.type, 0))
        if n != topic.message_count or type_name != topic.type:
            info.notes.append(f"{topic.name}: {METADATA_FILE} says {topic.message_count} x {topic.type}, "
                              f"the file holds {n} x {type_name}")


def _format_time(ns: int) -> str:
    seconds, fraction = divmod(int(ns), 10**9)
    return time.strftime("%b %d %Y %H:%M:%S", time.localtime(seconds)) + f".{fraction:09d} ({seconds}.{fraction:09d})"


def _format_size(size: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if size < 1024 or unit == "GiB":
            return f"{size:.1f} {unit}" if unit != "B" else f"{size} B"
        size /= 1024
    return f"{size} B"  # pragma: no cover


def format_info(info: BagInfo) -> str:
    """``ros2 bag info``'s layout."""
    lines = [
        f"Files:             {', '.join(f.name for f in info.files)}",
        f"Bag size:          {_format_size(info.size)}",
        f"Storage id:        {STORAGE_ID}",
        f"ROS Distro:        {info.ros_distro or 'unknown'}",
        f"Duration:          {info.duration_ns / 1e9:.9f}s",
        f"Start:             {_format_time(info.start_ns)}",
        f"End:               {_format_time(info.start_ns + info.duration_ns)}",
        f"Messages:          {info.message_count}",
    ]
    width = max((len(t.name) for t in info.topics), default=0)
    for k, t in enumerate(info.topics):
        head = "Topic information: " if k == 0 else " " * 19
        lines.append(f"{head}Topic: {t.name:<{width}} | Type: {t.type} | Count: {t.message_count} | "
                     f"Serialization Format: {t.serialization_format}")
    if not info.topics:
        lines.append("Topic information: ")
    lines += [f"Note:              {note}" for note in info.notes]
    return "\n".join(lines)


def read_messages(directory: str | Path, topics: Sequence[str] | None = None,
                  err: TextIO | None = None) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, type, log time ns, CDR bytes) of a bag's messages in log-time order, every whole one of a file
    a killed recorder left without its summary too (said once on ``err``, default stderr, as ``bag info``
    says it)."""
    info = bag_info(directory)
    wanted = set(topics) if topics else None
    for path in info.files:
        messages = _indexed_messages(path, wanted)
        if messages is None:
            messages = _scanned_messages(path, wanted, err if err is not None else sys.stderr)
        yield from messages


def _indexed_messages(path: Path, wanted: set[str] | None) -> Iterator[tuple[str, str, int, bytes]] | None:
    """The messages through the file's summary and chunk indexes (the chunks read one at a time, in log-time
    order), or None where it has no readable summary (a truncated file) or no chunk index."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        _check_magic(f, path)
        try:
            summary = make_reader(f).get_summary()
        except (McapError, EOFError, OSError, struct.error):
            return None
    if summary is None or not summary.chunk_indexes:
        return None

    def messages() -> Iterator[tuple[str, str, int, bytes]]:
        with open(path, "rb") as f:
            chosen = list(wanted) if wanted is not None else None
            for schema, channel, message in make_reader(f).iter_messages(topics=chosen, log_time_order=True):
                yield channel.topic, schema.name if schema else "", message.log_time, message.data

    return messages()


def _scanned_messages(path: Path, wanted: set[str] | None, err: TextIO) -> Iterator[tuple[str, str, int, bytes]]:
    """The messages of a file read record by record, sorted by log time in memory (there is no index to
    merge chunks by; mcap's own non-seeking reader does the same)."""
    scan = _McapScan(path)
    found = [(topic, type_name, m.log_time, m.data) for topic, type_name, m in scan.messages()]
    if not scan.complete:  # the file's count, as bag info gives it, whichever topics are played
        print(f"[bag] {_truncated_note(path)} ({len(found)} messages)", file=err, flush=True)
    found.sort(key=lambda m: m[2])  # stable: file order among equal log times
    yield from (m for m in found if wanted is None or m[0] in wanted)


# ------------------------------------------------------------------------------ playing


ACK_WAIT_S = 10.0  # bag play: how long reliable subscribers get to acknowledge the last messages
MIN_RATE = 0.001  # bag play --rate: at most 1000 times slower than recorded (a typo such as 1e-9 is refused)
WAIT_SLICE_S = 1.0  # bag play waits for the next message in slices: Event.wait(1e10) raises OverflowError


def check_rate(rate: float) -> float:
    """``rate`` if it is a finite speed factor >= ``MIN_RATE``, else ``BagError`` (exit 2, before the bag is read)."""
    if not (math.isfinite(rate) and rate >= MIN_RATE):
        raise BagError(f"--rate must be a finite speed factor >= {MIN_RATE:g}, got {rate:g}")
    return rate


def _wait_until(stop: threading.Event, deadline: float) -> bool:
    """Waits until the monotonic ``deadline`` or ``stop``, whichever first (True: stopped), in slices of at most
    ``WAIT_SLICE_S``, so no delay is too long for ``Event.wait`` (an OverflowError past ``threading.TIMEOUT_MAX``)."""
    while (left := deadline - time.monotonic()) > 0:
        if stop.wait(min(left, WAIT_SLICE_S)):
            return True
    return stop.is_set()


def play(directory: str | Path, topics: Sequence[str] | None = None, rate: float = 1.0, wait_s: float = 10.0,
         out: TextIO | None = None, stop: threading.Event | None = None) -> dict[str, int]:
    """``kuka_rl bag play``: republishes the recorded messages with their recorded spacing (divided by ``rate``)
    and each topic's recorded QoS, after waiting up to ``wait_s`` for a subscriber on every played topic
    (a volatile topic reaches only those already listening: a learner, for offline training from a bag).
    Returns the messages published per topic."""
    check_rate(rate)
    out = out if out is not None else sys.stdout
    stop = stop if stop is not None else threading.Event()
    info = bag_info(directory)
    recorded = {t.name: t for t in info.topics}
    chosen = [parse_topic_argument(t)[0] for t in topics] if topics else list(recorded)
    unknown = [t for t in chosen if t not in recorded]
    if unknown:
        raise BagError(f"--topics: {', '.join(unknown)} not in the bag (it holds {', '.join(recorded) or 'none'})")
    with stop_on_signals(stop, second_forces=False):
        return _play(directory, [recorded[t] for t in chosen], rate, wait_s, out, stop)


def _play(directory: str | Path, topics: list[TopicRecord], rate: float, wait_s: float, out: TextIO,
          stop: threading.Event) -> dict[str, int]:
    import rclpy
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rclpy.signals import SignalHandlerOptions

    from kuka_rl.devtools.topic_tools import NODE_NAME_PREFIX, import_message_type

    context = Context()
    rclpy.init(args=[], context=context, domain_id=domain_id(), signal_handler_options=SignalHandlerOptions.NO)
    published = {t.name: 0 for t in topics}
    try:
        node = rclpy.create_node(f"{NODE_NAME_PREFIX}_bag_play_{os.getpid()}", context=context,
                                 start_parameter_services=False, enable_rosout=False)
        pubs = {t.name: node.create_publisher(import_message_type(t.type), t.name,
                                              qos_profile(t.offered_qos_profiles[0] if t.offered_qos_profiles
                                                          else {}))
                for t in topics}
        deadline = time.monotonic() + wait_s
        while not stop.is_set() and time.monotonic() < deadline and not all(
                p.get_subscription_count() for p in pubs.values()):
            time.sleep(0.05)
        for name, pub in pubs.items():
            count = pub.get_subscription_count()
            print(f"[bag] {name}: {count} subscriber(s)" if count else
                  f"[bag] no subscriber on {name} after {wait_s:g} s: playing anyway", file=out, flush=True)
        start_wall, start_log = time.monotonic(), None
        for topic, _, log_time, data in read_messages(directory, list(pubs)):
            if stop.is_set():
                break
            start_log = log_time if start_log is None else start_log
            if _wait_until(stop, start_wall + (log_time - start_log) / 1e9 / rate):
                break
            pubs[topic].publish(data)  # rclpy publishes serialized bytes as they are
            published[topic] += 1
        print(f"[bag] published {sum(published.values())} messages; waiting up to {ACK_WAIT_S:g} s for their "
              "acknowledgements", file=out, flush=True)
        for pub in pubs.values():
            pub.wait_for_all_acked(Duration(seconds=ACK_WAIT_S))
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    total = sum(published.values())
    print(f"[bag] played {total} messages ({', '.join(f'{t} {n}' for t, n in published.items())})",
          file=out, flush=True)
    return published
