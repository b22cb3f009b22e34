"""`transport=cyclonedds`: one Cyclone DDS participant per (process, ROS domain), shared by the ros2:
source and sink, the QoS that ROS 2 uses (rmw's mapping: topic "rt" + the ROS name, XCDR1), and the
`transport.Transport` over it (`CycloneTransport`)."""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable
from typing import Any

from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication, BuiltinTopicDcpsSubscription
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic.ros2")

# Fast DDS 3.x (ROS 2 Kilted) announces type objects that Cyclone refuses for types with sequences or
# arrays, so their endpoints would never match; 1.15 tells Cyclone to ignore type information.
COMPAT_XML = (
    '<CycloneDDS><Domain Id="any"><Compatibility><IgnoreTypeInformation>1.15'
    "</IgnoreTypeInformation></Compatibility></Domain></CycloneDDS>"
)

_lock = threading.Lock()
_participants: dict[int, list] = {}  # domain -> [participant, Domain, users]


def ros_topic(name: str) -> str:
    return "rt" + (name if name.startswith("/") else "/" + name)


def _config(extra: str) -> str:
    parts = [os.environ.get("CYCLONEDDS_URI", ""), COMPAT_XML]
    if extra:
        parts.append(extra if extra.lstrip().startswith("<") or "://" in extra else "file://" + os.path.abspath(extra))
    return ",".join(p for p in parts if p)


def acquire(domain: int, config: str = "") -> DomainParticipant:
    with _lock:
        entry = _participants.get(domain)
        if entry is None:
            try:
                dom = Domain(domain, _config(config))
                dp = DomainParticipant(domain)
            except Exception as exc:  # noqa: BLE001 - cyclonedds.core.DDSException and friends
                raise GazemimicError(
                    f"ros2: cannot join DDS domain {domain}: {exc} (check CYCLONEDDS_URI / config=)"
                ) from None
            entry = _participants[domain] = [dp, dom, 0]
            log.info("joined ROS 2 domain %d (Cyclone DDS)", domain)
        entry[2] += 1
        return entry[0]


def release(domain: int) -> None:
    with _lock:
        entry = _participants.get(domain)
        if entry is None:
            return
        entry[2] -= 1
        if entry[2] <= 0:
            del _participants[domain]
            # entities go with their Python objects; dropping the last references deletes them


XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)


def reader_qos(depth: int, *, latched: bool = False) -> Qos:
    """Best effort matches both reliable and best-effort (sensor data) publishers; /tf_static and
    other latched topics need reliable + transient local to get what was published before we joined."""
    if latched:
        return Qos(
            Policy.Reliability.Reliable(duration(seconds=1)),
            Policy.Durability.TransientLocal,
            Policy.History.KeepLast(depth),
            XCDR1,
        )
    return Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(depth), XCDR1)


def writer_qos(depth: int = 10) -> Qos:
    """ROS 2's default: reliable, volatile, keep last 10."""
    return Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(depth),
        XCDR1,
    )


class _Reader:
    def __init__(self, reader: DataReader):
        self._reader: DataReader | None = reader

    def take(self, n: int) -> list:
        if self._reader is None:
            raise AttributeError("reader closed")
        return [s for s in self._reader.take(N=n) if isinstance(s, IdlStruct)]  # not a disposal's InvalidSample

    def close(self) -> None:
        self._reader = None  # the reader's entity goes with the last reference


class _Writer:
    def __init__(self, writer: DataWriter):
        self._writer: DataWriter | None = writer

    def write(self, msg: Any) -> None:
        if self._writer is not None:
            self._writer.write(msg)

    def subscribers(self) -> int:
        return 0 if self._writer is None else self._writer.get_publication_matched_status().current_count

    def flush(self, timeout_s: float) -> None:
        if self._writer is not None:
            try:
                self._writer.wait_for_acks(duration(seconds=timeout_s))
            except Exception:  # noqa: BLE001 - no reliable subscriber: nothing to wait for
                pass

    def close(self) -> None:
        self._writer = None


class CycloneTransport:
    """`transport.Transport` over Cyclone DDS: no ROS node, no parameters, always active."""

    name = "cyclonedds"

    def __init__(self, domain: int, config: str):
        from gazemimic.runtime.ros2 import types

        self.messages = types
        self.domain = domain
        self.dp = acquire(domain, config)
        self._topics: dict[tuple[str, str], Topic] = {}
        self._builtins: list[BuiltinDataReader] | None = None
        self._seen: dict[str, set[str]] = {}
        self._released = False

    def _topic(self, name: str, kind: type, cached: bool) -> Topic:
        if not cached:  # ids come and go for ever, and the reader keeps its own topic alive
            return Topic(self.dp, ros_topic(name), kind)
        key = (name, kind.__name__)
        if key not in self._topics:
            self._topics[key] = Topic(self.dp, ros_topic(name), kind)
        return self._topics[key]

    def reader(self, topic: str, kind: type, depth: int, *, latched: bool = False, cached: bool = True) -> _Reader:
        return _Reader(DataReader(self.dp, self._topic(topic, kind, cached), qos=reader_qos(depth, latched=latched)))

    def writer(self, topic: str, kind: type, depth: int = 10) -> _Writer:
        return _Writer(DataWriter(self.dp, self._topic(topic, kind, True), qos=writer_qos(depth)))

    def type_name(self, kind: type) -> str:
        return self.messages.ros_type_name(kind.__idl_typename__)  # type: ignore[attr-defined]

    def now(self) -> float:
        return time.time()  # no /clock without a node: ROS time is the wall clock

    def endpoint_types(self, topic: str) -> set[str]:
        """The ROS types of every endpoint seen on `topic` so far (DDS discovery's built-in topics)."""
        if self._builtins is None:
            self._builtins = [
                BuiltinDataReader(self.dp, b) for b in (BuiltinTopicDcpsSubscription, BuiltinTopicDcpsPublication)
            ]
        for reader in self._builtins:
            for ep in reader.take(N=64):
                name, kind = getattr(ep, "topic_name", None), getattr(ep, "type_name", None)
                if name and kind:
                    self._seen.setdefault(name, set()).add(self.messages.ros_type_name(kind))
        return set(self._seen.get(ros_topic(topic), ()))

    def parameters(
        self, prefix: str, values: dict[str, Any], live: set[str], on_change: Callable[[dict[str, str]], str | None]
    ) -> dict[str, str]:
        return {k: str(v) for k, v in values.items()}  # no node: the spec string is the only setting

    def active(self) -> bool:
        return True

    def on_activate(self, callback: Callable[[], None]) -> None:
        pass

    def on_shutdown(self, callback: Callable[[], None]) -> None:
        pass

    def release(self) -> None:
        if self._released:
            return
        self._released = True
        self._topics, self._builtins = {}, None
        release(self.domain)
