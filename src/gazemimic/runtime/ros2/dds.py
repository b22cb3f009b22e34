"""One Cyclone DDS participant per (process, ROS domain), shared by the ros2: source and sink, and
the QoS that ROS 2 uses (rmw's mapping: topic "rt" + the ROS name, XCDR1)."""

from __future__ import annotations

import logging
import os
import threading

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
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
