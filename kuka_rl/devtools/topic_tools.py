"""Topic and node introspection on rclpy's graph API: the parts of `ros2 topic` / `ros2 node` this
project needs, for machines where ros2cli is not installable (the Jazzy PyPI wheels).

    kuka_rl topic list [-t]                  names (and types) of the topics on the graph
    kuka_rl topic echo TOPIC [TYPE] [--once] any message type, field by field, YAML-like
    kuka_rl topic hz TOPIC                   average rate, min/max/std dev of the period
    kuka_rl topic info TOPIC [-v]            type, publisher/subscription counts (-v: endpoints, QoS)
    kuka_rl node list                        fully qualified node names

Like ros2cli without its daemon, each command starts a (hidden) node, waits briefly for discovery
(until the topic appears, or until the graph stops changing, at most ``--wait`` seconds), and
fails with exit code 1 and a one-line message when the topic is not on the graph (exit 2 before any of
that for a ROS_DOMAIN_ID that is not an integer 0..232, as ``kuka_rl launch`` refuses it, or a topic name
ROS refuses; an explicit message type that does not import fails at once, exit 1).

The formatting helpers (``format_message``, ``format_endpoint``, ``RateStats``, ...) are plain
Python and do not need a running ROS context; rclpy is imported only by the code that talks to DDS.
"""

from __future__ import annotations

import array
import importlib
import math
import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any, TextIO

from kuka_rl.devtools.ros_domain import domain_id

# Discovery here (Fast DDS, localhost) usually completes in < 0.1 s, often takes ~2.5 s (a missed initial
# announcement waits for the next periodic one), and took over 5 s while a 5-node graph saturated both cores.
DEFAULT_WAIT_S = 10.0  # topic commands: at most this long for the topic to appear (they return once it does)
LIST_WAIT_S = 5.0  # list commands: at most this long ...
SETTLE_S = 1.0  # ... and done once something was discovered and the listing has not changed for this long
# (or for as long as the first discovery took, if longer: a slow graph is slow for every participant)
DEFAULT_TRUNCATE = 128  # ros2 topic echo --truncate-length default
NODE_NAME_PREFIX = "_kuka_rl_cli"  # a leading underscore hides the tool's own node (ros2cli does the same)


class ToolError(Exception):
    """A user-facing failure (unknown topic, no message in time, bad type name): exit code 1."""


class TopicNameError(ValueError):
    """A topic name ROS refuses: a usage error, exit 2 (a ValueError, as rclpy's own refusal of it was)."""


# ------------------------------------------------------------------------------------------ names


def normalize_topic(name: str) -> str:
    """``joint_states`` -> ``/joint_states``; trailing slashes dropped; empty names refused."""
    name = name.strip()
    if not name or name.strip("/") == "":
        raise ToolError(f"invalid topic name {name!r}")
    if not name.startswith("/"):
        name = "/" + name
    return name.rstrip("/")


def checked_topic(name: str) -> str:
    """``normalize_topic``, then ROS's rules for a fully qualified name (rclpy's ``validate_full_topic_name``:
    alphanumerics and '_' in tokens none of which starts with a digit, no '//', at most 247 characters), so
    a name no topic can have is refused at once instead of waited for; ``TopicNameError`` in one line."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name

    try:
        topic = normalize_topic(name)
        validate_full_topic_name(topic)
    except ToolError as error:
        raise TopicNameError(str(error)) from None
    except InvalidTopicNameException as error:  # its text: "Invalid topic name: REASON:", then a caret diagram
        reason = str(error).splitlines()[0].removeprefix("Invalid topic name: ").rstrip(":")
        raise TopicNameError(f"invalid topic name {name!r}: {reason}") from None
    return topic


def is_hidden_name(name: str) -> bool:
    """ROS convention: a name with any token starting with ``_`` is hidden."""
    return any(token.startswith("_") for token in name.split("/") if token)


def import_message_type(type_name: str) -> type:
    """``sensor_msgs/msg/JointState`` (or ``sensor_msgs/JointState``) -> the message class."""
    parts = [p for p in type_name.strip().split("/") if p]
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(p.isidentifier() for p in parts):
        raise ToolError(f"invalid message type {type_name!r}; expected e.g. sensor_msgs/msg/JointState")
    package, kind, name = parts
    try:
        module = importlib.import_module(f"{package}.{kind}")
    except ImportError:
        raise ToolError(f"message package {package!r} is not installed (type {type_name!r})") from None
    cls = getattr(module, name, None)
    if cls is None or not hasattr(cls, "get_fields_and_field_types"):
        raise ToolError(f"no message type {name!r} in {package}.{kind} (type {type_name!r})")
    return cls


# ------------------------------------------------------------------------------------------ echo formatting


def _is_message(value: Any) -> bool:
    return hasattr(value, "get_fields_and_field_types") and not isinstance(value, type)


_YAML_WORDS = {"", "~", "null", "true", "false", "yes", "no", "on", "off", "y", "n", "..."}


def _format_string(text: str, truncate_length: int | None) -> str:
    if truncate_length is not None and len(text) > truncate_length:
        text = text[:truncate_length] + "..."
    plain = (
        text.lower() not in _YAML_WORDS
        and text == text.strip()
        and not any(c in text for c in ":#{}[],&*!|>'\"%@`\n\t\\")
        and text[0] not in "-?"
        and not _looks_numeric(text)
    )
    if plain:
        return text
    if "\n" in text or "\t" in text or "\\" in text:
        return '"' + text.encode("unicode_escape").decode("ascii").replace('"', '\\"') + '"'
    return "'" + text.replace("'", "''") + "'"


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _format_scalar(value: Any, truncate_length: int | None) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return _format_string(value, truncate_length)
    if isinstance(value, bytes):  # octet / byte fields arrive as length-1 bytes
        return str(value[0]) if len(value) == 1 else "[" + ", ".join(str(b) for b in value) + "]"
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        return repr(value)
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        return _format_scalar(value.item(), truncate_length)
    return str(value)


def _is_sequence(value: Any) -> bool:
    if isinstance(value, (list, tuple, array.array)):
        return True
    return type(value).__name__ == "ndarray" and type(value).__module__ == "numpy"


def _format_field(
    key: str, value: Any, indent: int, truncate_length: int | None, no_arr: bool, type_hint: str, out: list[str]
) -> None:
    pad = "  " * indent
    if _is_message(value):
        fields = value.get_fields_and_field_types()
        if not fields:
            out.append(f"{pad}{key}: {{}}")
            return
        out.append(f"{pad}{key}:")
        _format_fields(value, indent + 1, truncate_length, no_arr, out)
        return
    if isinstance(value, bytes) and len(value) != 1:
        value = list(value)
    if _is_sequence(value):
        n = len(value)
        if no_arr:
            element = type_hint.removeprefix("sequence<").rstrip(">") if type_hint else "?"
            out.append(f"{pad}{key}: '<sequence type: {element}, length: {n}>'")
            return
        if n == 0:
            out.append(f"{pad}{key}: []")
            return
        shown = n if truncate_length is None else min(n, truncate_length)
        head = value[:shown]
        if _is_message(head[0]):
            out.append(f"{pad}{key}:")
            for item in head:
                lines: list[str] = []
                _format_fields(item, indent + 1, truncate_length, no_arr, lines)
                if not lines:
                    out.append(f"{pad}- {{}}")
                    continue
                first = lines[0][len(pad) + 2 :]
                out.append(f"{pad}- {first}")
                out.extend(lines[1:])
            if shown < n:
                out.append(f"{pad}- '...'  # {n} items, {shown} shown")
            return
        items = head.tolist() if hasattr(head, "tolist") else list(head)
        text = ", ".join(_format_scalar(v, truncate_length) for v in items)
        if shown < n:
            out.append(f"{pad}{key}: [{text}, ...]  # {n} items, {shown} shown")
        else:
            out.append(f"{pad}{key}: [{text}]")
        return
    out.append(f"{pad}{key}: {_format_scalar(value, truncate_length)}")


def _format_fields(msg: Any, indent: int, truncate_length: int | None, no_arr: bool, out: list[str]) -> None:
    for name, type_hint in msg.get_fields_and_field_types().items():
        _format_field(name, getattr(msg, name), indent, truncate_length, no_arr, type_hint, out)


def format_message(msg: Any, truncate_length: int | None = DEFAULT_TRUNCATE, no_arr: bool = False) -> str:
    """A message as YAML-like text, one field per line, nested messages indented, like ``ros2 topic echo``.

    Sequences of numbers or strings print on one line (``position: [0.1, 0.2]``); sequences of messages
    as YAML block lists. Strings and sequences longer than ``truncate_length`` are cut and marked
    (``[1, 2, 3, ...]  # 1000 items, 3 shown``); ``None`` prints everything. ``no_arr`` replaces
    sequences by their type and length.
    """
    if not _is_message(msg):
        raise TypeError(f"not a ROS message: {type(msg).__name__}")
    lines: list[str] = []
    _format_fields(msg, 0, truncate_length, no_arr, lines)
    return "\n".join(lines) if lines else "{}"


# ------------------------------------------------------------------------------------------ QoS and endpoints


def _enum_name(value: Any) -> str:
    name = getattr(value, "name", None)
    return name if isinstance(name, str) else str(value)


def _duration_text(value: Any) -> str:
    text = str(value)
    if text == "Infinite":
        return text
    nanoseconds = getattr(value, "nanoseconds", None)
    if nanoseconds is not None:
        # rmw's "unspecified/infinite" sentinels are huge; print them as ros2cli does
        return "Infinite" if nanoseconds >= 0x7FFFFFFF * 10**9 else f"{nanoseconds} nanoseconds"
    return text


def qos_lines(qos: Any) -> list[str]:
    """The QoS block of ``ros2 topic info -v``."""
    history = _enum_name(qos.history)
    if history == "KEEP_LAST":
        history = f"KEEP_LAST ({qos.depth})"
    return [
        f"Reliability: {_enum_name(qos.reliability)}",
        f"History (Depth): {history}",
        f"Durability: {_enum_name(qos.durability)}",
        f"Lifespan: {_duration_text(qos.lifespan)}",
        f"Deadline: {_duration_text(qos.deadline)}",
        f"Liveliness: {_enum_name(qos.liveliness)}",
        f"Liveliness lease duration: {_duration_text(qos.liveliness_lease_duration)}",
    ]


def format_endpoint(info: Any) -> str:
    """One publisher or subscription (an rclpy ``TopicEndpointInfo``) as ``ros2 topic info -v`` prints it."""
    endpoint = _enum_name(info.endpoint_type).removeprefix("TopicEndpointTypeEnum.")
    gid = info.endpoint_gid
    gid_text = ".".join(f"{b:02x}" for b in gid) if isinstance(gid, (list, tuple, bytes)) else str(gid)
    lines = [
        f"Node name: {info.node_name}",
        f"Node namespace: {info.node_namespace}",
        f"Topic type: {info.topic_type}",
        f"Endpoint type: {endpoint}",
        f"GID: {gid_text}",
        "QoS profile:",
    ]
    lines.extend("  " + line for line in qos_lines(info.qos_profile))
    return "\n".join(lines)


def choose_qos(offered: Iterable[Any], depth: int = 10):
    """A subscription QoS that matches every publisher's offered QoS profile, as ros2cli's echo and rosbag2 pick
    it: reliable only if all publishers are reliable, transient_local only if all are (so latched topics replay
    their sample)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    offered = list(offered)
    reliability, durability = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE
    if offered:
        if not all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered):
            reliability = ReliabilityPolicy.BEST_EFFORT
        if all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered):
            durability = DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(depth=depth, reliability=reliability, durability=durability)


# ------------------------------------------------------------------------------------------ rate statistics


class RateStats:
    """Arrival times over a sliding window of ``window`` periods: rate and period statistics (``topic hz``)."""

    def __init__(self, window: int = 10_000):
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.window = window
        self._times: deque[float] = deque(maxlen=window + 1)
        self.count = 0

    def add(self, t: float) -> None:
        self._times.append(t)
        self.count += 1

    def periods(self) -> list[float]:
        times = list(self._times)
        return [b - a for a, b in zip(times, times[1:], strict=False)]

    def stats(self) -> dict[str, float] | None:
        """``None`` until two messages arrived; else rate (Hz), min/max/std of the period (s), window size."""
        periods = self.periods()
        if not periods:
            return None
        mean = sum(periods) / len(periods)
        std = math.sqrt(sum((p - mean) ** 2 for p in periods) / len(periods))
        rate = 1.0 / mean if mean > 0 else math.inf
        return {"rate": rate, "min": min(periods), "max": max(periods), "std": std, "window": len(periods)}


def format_rate(stats: dict[str, float]) -> str:
    return (
        f"average rate: {stats['rate']:.3f}\n"
        f"\tmin: {stats['min']:.3f}s max: {stats['max']:.3f}s std dev: {stats['std']:.5f}s window: {stats['window']}"
    )


# ------------------------------------------------------------------------------------------ the graph client


class GraphClient:
    """A hidden rclpy node on its own context with one executor; use as a context manager.

    ROS_DOMAIN_ID is checked first (``ros_domain.domain_id``, a ValueError: exit 2 with one line) and the
    domain it names is handed to rclpy, so the tools join the graph ``kuka_rl launch`` starts for it."""

    def __init__(self, name: str | None = None):
        import os

        domain = domain_id()

        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(args=[], context=self.context, domain_id=domain)
        try:
            self.node = Node(name or f"{NODE_NAME_PREFIX}_{os.getpid()}", context=self.context,
                             start_parameter_services=False, enable_rosout=False)
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise

    def __enter__(self) -> GraphClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            self._rclpy.try_shutdown(context=self.context)

    def wait_until(self, predicate: Callable[[], bool], timeout: float, poll: float = 0.05) -> bool:
        """Spins until ``predicate()`` is true (-> True) or ``timeout`` passes (-> False)."""
        deadline = time.monotonic() + timeout
        while True:
            if predicate():
                return True
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self.executor.spin_once(timeout_sec=min(left, poll))

    def settled(self, snapshot: Callable[[], Any], max_wait: float, settle: float = SETTLE_S,
                require_change: bool = True) -> Any:
        """The value of ``snapshot()`` once it has not changed for ``settle`` seconds (and, with
        ``require_change``, differs from its first value: what this node sees of itself); at most ``max_wait``."""
        start = time.monotonic()
        value = first = snapshot()
        since = start
        while (now := time.monotonic()) - start < max_wait:
            if now - since >= settle and (value != first or not require_change):
                break
            self.executor.spin_once(timeout_sec=0.05)
            current = snapshot()
            if current != value:
                if value == first:  # the first discovery: later ones may take about as long
                    settle = max(settle, time.monotonic() - start)
                value, since = current, time.monotonic()
        return value

    def topics(self, include_hidden: bool = False) -> list[tuple[str, list[str]]]:
        return sorted(
            (name, list(types))
            for name, types in self.node.get_topic_names_and_types()
            if include_hidden or not is_hidden_name(name)
        )

    def nodes(self, include_hidden: bool = False) -> list[str]:
        names = []
        for name, namespace in self.node.get_node_names_and_namespaces():
            full = namespace.rstrip("/") + "/" + name
            if include_hidden or not is_hidden_name(full):
                names.append(full)
        return sorted(names)

    def topic_types(self, topic: str) -> list[str]:
        for name, types in self.node.get_topic_names_and_types():
            if name == topic:
                return list(types)
        return []

    def wait_for_topic(self, topic: str, wait: float) -> list[str]:
        """The topic's types once it is on the graph; ``ToolError`` if it does not appear within ``wait``."""
        found: list[str] = []

        def appeared() -> bool:
            found[:] = self.topic_types(topic)
            return bool(found)

        if not self.wait_until(appeared, wait):
            raise ToolError(f"topic {topic!r} does not appear on the graph (waited {wait:g} s; "
                            "check the name with 'kuka_rl topic list' and that ROS_DOMAIN_ID matches)")
        return found


def _single_type(topic: str, types: list[str], err: TextIO) -> str:
    if len(types) > 1:
        print(f"warning: topic {topic!r} has several types {types}; using {types[0]}", file=err)
    return types[0]


# ------------------------------------------------------------------------------------------ commands


def topic_list(show_types: bool = False, include_hidden: bool = False, wait: float = LIST_WAIT_S,
               out: TextIO | None = None) -> int:
    with GraphClient() as client:
        topics = client.settled(lambda: client.topics(include_hidden), wait)
    for name, types in topics:
        print(f"{name} [{', '.join(types)}]" if show_types else name, file=out)
    return 0


def node_list(include_hidden: bool = False, wait: float = LIST_WAIT_S, out: TextIO | None = None) -> int:
    with GraphClient() as client:
        nodes = client.settled(lambda: client.nodes(include_hidden), wait)
    for name in nodes:
        print(name, file=out)
    return 0


def topic_info(topic: str, verbose: bool = False, wait: float = DEFAULT_WAIT_S, out: TextIO | None = None,
               err: TextIO | None = None) -> int:
    topic = checked_topic(topic)
    with GraphClient() as client:
        start = time.monotonic()
        client.wait_for_topic(topic, wait)
        # endpoints of one topic arrive one by one (the topic appears with the first one): wait until the
        # counts have been still for 0.5 s, or as long as the first took, within what is left of ``wait``
        first_seen = time.monotonic() - start
        client.settled(lambda: (len(client.node.get_publishers_info_by_topic(topic)),
                                len(client.node.get_subscriptions_info_by_topic(topic))),
                       max(wait - first_seen, 0.5), settle=max(0.5, first_seen), require_change=False)
        pubs = client.node.get_publishers_info_by_topic(topic)
        subs = client.node.get_subscriptions_info_by_topic(topic)
        types = client.topic_types(topic)
    print(f"Type: {', '.join(types)}", file=out)
    print(file=out)
    print(f"Publisher count: {len(pubs)}", file=out)
    print(file=out)
    if verbose:
        for info in pubs:
            print(format_endpoint(info), file=out)
            print(file=out)
    print(f"Subscription count: {len(subs)}", file=out)
    if verbose:
        for info in subs:
            print(file=out)
            print(format_endpoint(info), file=out)
    return 0


def topic_echo(topic: str, msg_type: str | None = None, once: bool = False, timeout: float | None = None,
               truncate_length: int | None = DEFAULT_TRUNCATE, no_arr: bool = False, wait: float = DEFAULT_WAIT_S,
               out: TextIO | None = None, err: TextIO | None = None) -> int:
    """Prints each message on ``topic`` followed by ``---``. ``timeout``: exit 1 if no message arrives in
    that many seconds after subscribing (with ``once``: the one message)."""
    from rclpy.executors import ExternalShutdownException

    topic = checked_topic(topic)
    cls = import_message_type(msg_type) if msg_type is not None else None  # a bad type fails before any wait
    with GraphClient() as client:
        if cls is None:
            cls = import_message_type(_single_type(topic, client.wait_for_topic(topic, wait), err))
        else:  # the type is known: still give publishers a moment, to match their QoS
            client.wait_until(lambda: bool(client.node.get_publishers_info_by_topic(topic)), wait)
        qos = choose_qos(info.qos_profile for info in client.node.get_publishers_info_by_topic(topic))
        received = [0]

        def on_message(msg: Any) -> None:
            if once and received[0]:
                return
            received[0] += 1
            print(format_message(msg, truncate_length, no_arr), file=out)
            print("---", file=out, flush=True)

        client.node.create_subscription(cls, topic, on_message, qos)
        try:
            last_count, last_time = 0, time.monotonic()
            while not (once and received[0]):
                client.executor.spin_once(timeout_sec=0.1)
                if received[0] != last_count:
                    last_count, last_time = received[0], time.monotonic()
                elif timeout is not None and time.monotonic() - last_time > timeout:
                    if received[0] == 0:
                        raise ToolError(f"no message received on {topic!r} within {timeout:g} s")
                    return 0
        except (KeyboardInterrupt, ExternalShutdownException):
            return 0
    return 0


def topic_hz(topic: str, window: int = 10_000, duration: float | None = None, wait: float = DEFAULT_WAIT_S,
             out: TextIO | None = None, err: TextIO | None = None) -> int:
    """Prints the receive rate about once a second. With ``duration``: measures for that many seconds from
    the first message, then prints the final figures. Exit 1 if no message arrives within ``wait`` seconds
    of subscribing (a publisher can take that long to discover a new subscriber), or if fewer than two came."""
    from rclpy.executors import ExternalShutdownException

    topic = checked_topic(topic)
    stats = RateStats(window)
    with GraphClient() as client:
        cls = import_message_type(_single_type(topic, client.wait_for_topic(topic, wait), err))
        qos = choose_qos(info.qos_profile for info in client.node.get_publishers_info_by_topic(topic))
        # raw: the period is all we need, so skip deserialisation (as ros2 topic hz does)
        client.node.create_subscription(cls, topic, lambda _: stats.add(time.monotonic()), qos, raw=True)
        subscribed = time.monotonic()
        first: float | None = None
        last_print, printed_count = subscribed, 0
        try:
            while True:
                client.executor.spin_once(timeout_sec=0.05)
                now = time.monotonic()
                if first is None:
                    if stats.count:
                        first = now
                    elif now - subscribed > wait:
                        raise ToolError(f"no message received on {topic!r} within {wait:g} s")
                if duration is not None and first is not None and now - first >= duration:
                    break
                if now - last_print >= 1.0:
                    last_print = now
                    current = stats.stats()
                    if current is not None and stats.count != printed_count:
                        printed_count = stats.count
                        print(format_rate(current), file=out, flush=True)
        except (KeyboardInterrupt, ExternalShutdownException):
            return 0
    final = stats.stats()
    if final is None:
        raise ToolError(f"fewer than two messages on {topic!r} in {duration:g} s: no rate")
    print(format_rate(final), file=out, flush=True)
    return 0
