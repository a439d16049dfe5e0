"""The rmw_zenoh wire format, as pure functions (no zenoh import, no I/O).

What a ROS 2 Jazzy node on ``rmw_zenoh_cpp`` puts on the wire (REFERENCE.md section 5): the data
key ``<domain>/<topic>/<pkg>::msg::dds_::<Name>_/RIHS01_<hex>`` (the hash from rosbags'
typestore), CDR payloads (:mod:`tb3nav.bridge.codec`), the 33-byte attachment (sequence number,
source timestamp, GID) and the ``@ros2_lv/...`` liveliness tokens; and zenoh-bridge-ros2dds'
flavour (the topic as key, raw CDR, no attachment). In full: docs/bridge.md, "Module notes"."""

from __future__ import annotations

import hashlib
import os
import struct
from dataclasses import dataclass
from functools import lru_cache

FLAVOURS = ("rmw", "ros2dds")
ADMIN_SPACE = "@ros2_lv"
ENTITY_NODE, ENTITY_PUB, ENTITY_SUB = "NN", "MP", "MS"
SLASH_REPLACEMENT = "%"

ATTACHMENT_SIZE = 33
GID_SIZE = 16
_ATTACHMENT = struct.Struct("<qqB16s")
assert _ATTACHMENT.size == ATTACHMENT_SIZE

# rmw QoS enum values (rmw/types.h) used in the liveliness QoS string.
RELIABILITY_RELIABLE, RELIABILITY_BEST_EFFORT = 1, 2
DURABILITY_TRANSIENT_LOCAL, DURABILITY_VOLATILE = 1, 2
HISTORY_KEEP_LAST, HISTORY_KEEP_ALL = 1, 2
# rmw_zenoh's defaults (qos.cpp); fields equal to them are left empty in the QoS string.
_DEFAULT_RELIABILITY = RELIABILITY_RELIABLE
_DEFAULT_DURABILITY = DURABILITY_VOLATILE
_DEFAULT_HISTORY = HISTORY_KEEP_LAST
_DEFAULT_DEPTH = 42


class WireError(ValueError):
    """A key, attachment or name that does not follow the wire format."""


# ---- names ---------------------------------------------------------------------------
def domain_id_from_env(env: dict[str, str] | None = None) -> int:
    """``ROS_DOMAIN_ID`` (default 0); ValueError naming the variable if it is not 0..232."""
    env = os.environ if env is None else env
    raw = env.get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    try:
        value = int(raw)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID: {raw!r} is not an integer") from None
    if not 0 <= value <= 232:
        raise ValueError(f"ROS_DOMAIN_ID: {value} outside 0..232")
    return value


def normalize_namespace(namespace: str | None) -> str:
    """A ROS namespace as ``/`` or ``/a/b`` (no trailing slash); ValueError on '//' or spaces."""
    ns = (namespace or "").strip()
    if ns in ("", "/"):
        return "/"
    if not ns.startswith("/"):
        ns = "/" + ns
    ns = ns.rstrip("/")
    if "//" in ns or any(c.isspace() for c in ns) or any(c in ns for c in "*$#?"):
        raise WireError(f"namespace: {namespace!r} is not a valid ROS namespace")
    return ns


def resolve_topic(topic: str, namespace: str | None = None) -> str:
    """Fully qualified topic name: a relative ``topic`` is put under ``namespace``."""
    if not topic or any(c.isspace() for c in topic) or "//" in topic.strip("/"):
        raise WireError(f"topic: {topic!r} is not a valid ROS topic name")
    if topic.startswith("/"):
        return "/" + topic.strip("/")
    ns = normalize_namespace(namespace)
    return (ns.rstrip("/") + "/" + topic.strip("/")) if ns != "/" else "/" + topic.strip("/")


def dds_type_name(typename: str) -> str:
    """``sensor_msgs/msg/LaserScan`` -> ``sensor_msgs::msg::dds_::LaserScan_`` (rmw_zenoh's mangling)."""
    parts = typename.split("/")
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise WireError(f"type: {typename!r} is not '<pkg>/msg/<Name>'")
    return f"{parts[0]}::msg::dds_::{parts[2]}_"


@lru_cache(maxsize=None)
def type_hash(typename: str) -> str:
    """RIHS01 type hash string of a ROS 2 Jazzy message type, computed by rosbags."""
    from tb3nav.bridge.codec import typestore

    ts = typestore()
    if typename not in ts.types:
        raise WireError(f"type: {typename!r} is not known to the rosbags ROS2_JAZZY typestore")
    return ts.hash_rihs01(typename)


def topic_key(flavour: str, domain_id: int, fq_topic: str, typename: str, prefix: str = "") -> str:
    """The zenoh key expression of a topic's data.

    ``rmw``: ``<domain>/<topic>/<dds type>/<RIHS01 hash>``. ``ros2dds``: ``[<prefix>/]<topic>``.
    ``fq_topic`` is fully qualified (see :func:`resolve_topic`).
    """
    name = fq_topic.strip("/")
    if not name:
        raise WireError(f"topic: {fq_topic!r} is empty")
    if flavour == "rmw":
        return f"{int(domain_id)}/{name}/{dds_type_name(typename)}/{type_hash(typename)}"
    if flavour == "ros2dds":
        pre = prefix.strip("/")
        return f"{pre}/{name}" if pre else name
    raise WireError(f"flavour: {flavour!r} is not one of {FLAVOURS}")


# ---- QoS -----------------------------------------------------------------------------
@dataclass(frozen=True)
class TopicQos:
    """The ROS QoS of one endpoint and what it maps to in zenoh (as rmw_zenoh maps it).

    reliable: RELIABLE (zenoh Reliability.RELIABLE) or BEST_EFFORT.
    depth: keep-last depth (also the size of our receive queue; 1 = latest wins).
    keep_all: KEEP_ALL history (with reliable -> zenoh CongestionControl.BLOCK, else DROP).
    transient_local: TRANSIENT_LOCAL durability (only reported in liveliness here).
    """

    reliable: bool = True
    depth: int = 10
    keep_all: bool = False
    transient_local: bool = False

    def __post_init__(self) -> None:
        if self.depth < 1:
            raise ValueError(f"qos depth: must be >= 1, got {self.depth}")

    @property
    def block_on_congestion(self) -> bool:
        return self.reliable and self.keep_all

    def liveliness_string(self) -> str:
        """rmw_zenoh's QoS key component (``qos_to_keyexpr``), defaults left empty.

        ``<rel>:<dur>:<hist>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:<liveliness>,<lease s>,<ns>``;
        deadline, lifespan and liveliness are the defaults (empty).
        """
        rel = RELIABILITY_RELIABLE if self.reliable else RELIABILITY_BEST_EFFORT
        dur = DURABILITY_TRANSIENT_LOCAL if self.transient_local else DURABILITY_VOLATILE
        hist = HISTORY_KEEP_ALL if self.keep_all else HISTORY_KEEP_LAST
        f = lambda v, d: "" if v == d else str(v)  # noqa: E731
        return (f"{f(rel, _DEFAULT_RELIABILITY)}:{f(dur, _DEFAULT_DURABILITY)}:"
                f"{f(hist, _DEFAULT_HISTORY)},{f(self.depth, _DEFAULT_DEPTH)}:,:,:,,")


# QoS of the TurtleBot3 Jazzy topics (REFERENCE.md sections 3-4).
SENSOR_QOS = TopicQos(reliable=False, depth=5)      # scan (LDS drivers: sensor data QoS)
RELIABLE_QOS = TopicQos(reliable=True, depth=10)    # odom, cmd_vel, goal_pose, status, clock


# ---- liveliness ----------------------------------------------------------------------
def mangle(name: str) -> str:
    return name.replace("/", SLASH_REPLACEMENT)


def demangle(name: str) -> str:
    return name.replace(SLASH_REPLACEMENT, "/")


def liveliness_key(
    domain_id: int, zid: str, node_id: int, entity_id: int, kind: str, namespace: str,
    node_name: str, fq_topic: str | None = None, typename: str | None = None,
    qos: TopicQos | None = None, enclave: str = "/",
) -> str:
    """The liveliness token key of a node (``NN``), publisher (``MP``) or subscription (``MS``)."""
    if kind not in (ENTITY_NODE, ENTITY_PUB, ENTITY_SUB):
        raise WireError(f"liveliness kind: {kind!r}")
    if not node_name or "/" in node_name:
        raise WireError(f"node name: {node_name!r} must be non-empty without '/'")
    parts = [ADMIN_SPACE, str(int(domain_id)), zid, str(node_id), str(entity_id), kind,
             mangle(enclave), mangle(normalize_namespace(namespace)), mangle(node_name)]
    if kind != ENTITY_NODE:
        if fq_topic is None or typename is None or qos is None:
            raise WireError("liveliness: a publisher/subscription token needs topic, type and qos")
        parts += [mangle(fq_topic), dds_type_name(typename), type_hash(typename), qos.liveliness_string()]
    return "/".join(parts)


@dataclass(frozen=True)
class LivelinessInfo:
    """A parsed liveliness token (see :func:`parse_liveliness_key`)."""

    domain_id: int
    zid: str
    node_id: str
    entity_id: str
    kind: str
    enclave: str
    namespace: str
    node_name: str
    topic: str | None = None
    dds_type: str | None = None
    type_hash: str | None = None
    qos: str | None = None


def parse_liveliness_key(key: str) -> LivelinessInfo:
    """Parse a liveliness key written by rmw_zenoh (or by us); WireError if malformed."""
    parts = str(key).split("/")
    if len(parts) < 9 or parts[0] != ADMIN_SPACE or any(p == "" for p in parts[:9]):
        raise WireError(f"liveliness key: {key!r} has not the 9+ parts '@ros2_lv/<domain>/<zid>/...'")
    kind = parts[5]
    if kind not in (ENTITY_NODE, ENTITY_PUB, ENTITY_SUB, "SS", "SC"):
        raise WireError(f"liveliness key: unknown entity {kind!r}")
    topic = dds_type = thash = qos = None
    if kind != ENTITY_NODE:
        if len(parts) < 13:
            raise WireError(f"liveliness key: {key!r} lacks topic/type/hash/qos")
        topic, dds_type, thash, qos = demangle(parts[9]), parts[10], parts[11], parts[12]
    return LivelinessInfo(int(parts[1]), parts[2], parts[3], parts[4], kind, demangle(parts[6]),
                          demangle(parts[7]), demangle(parts[8]), topic, dds_type, thash, qos)


def gid_from_key(liveliness: str) -> bytes:
    """A 16-byte publisher GID derived from its liveliness key.

    rmw_zenoh uses XXH3-128 of the same key; receivers treat the GID as an opaque id (to tell
    publishers apart and track their sequence numbers), so any stable 16-byte hash is fine.
    """
    return hashlib.blake2b(liveliness.encode(), digest_size=GID_SIZE).digest()


# ---- attachment ----------------------------------------------------------------------
@dataclass(frozen=True)
class Attachment:
    """rmw_zenoh's per-sample attachment."""

    sequence_number: int
    source_timestamp_ns: int
    gid: bytes

    def pack(self) -> bytes:
        return pack_attachment(self.sequence_number, self.source_timestamp_ns, self.gid)


def pack_attachment(sequence_number: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    """The 33-byte attachment: seq (int64 LE), timestamp ns (int64 LE), 0x10, GID (16 bytes)."""
    if len(gid) != GID_SIZE:
        raise WireError(f"attachment gid: expected {GID_SIZE} bytes, got {len(gid)}")
    return _ATTACHMENT.pack(int(sequence_number), int(source_timestamp_ns), GID_SIZE, bytes(gid))


def parse_attachment(data: bytes | None) -> Attachment:
    """Parse a 33-byte attachment; WireError if missing, short, long or malformed."""
    if data is None:
        raise WireError("attachment: missing (rmw_zenoh samples carry one)")
    if len(data) != ATTACHMENT_SIZE:
        raise WireError(f"attachment: expected {ATTACHMENT_SIZE} bytes, got {len(data)}")
    seq, stamp, gid_len, gid = _ATTACHMENT.unpack(bytes(data))
    if gid_len != GID_SIZE:
        raise WireError(f"attachment: gid length byte is {gid_len:#x}, expected {GID_SIZE:#x}")
    if seq < 1:
        raise WireError(f"attachment: sequence number {seq} < 1")
    return Attachment(seq, stamp, gid)
