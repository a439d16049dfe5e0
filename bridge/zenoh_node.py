"""A ROS 2 node over Zenoh without ROS: publishers, subscriptions and liveliness tokens.

:class:`ZenohNode` speaks rmw_zenoh's wire format (``rmw``) or zenoh-bridge-ros2dds' (``ros2dds``),
:mod:`tb3nav.bridge.wire`. Subscriptions are queued (the zenoh callback copies bytes into a bounded
deque; :meth:`ZenohNode.poll` decodes) or direct (``callback=fn`` decoded and run on the zenoh
thread: the lowest latency, used by the runner). Malformed samples are dropped and counted per
reason (:meth:`ZenohNode.stats`), never raised (docs/bridge.md, "Module notes")."""

from __future__ import annotations

import itertools
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass
from typing import Any, Callable

from tb3nav.bridge import codec, wire
from tb3nav.bridge.wire import TopicQos


@dataclass(frozen=True)
class Received:
    """One decoded sample.

    topic: fully qualified topic; msg: the rosbags message; cdr: the raw payload;
    attachment: the parsed rmw attachment (None for ros2dds); recv_monotonic_s: when the
    zenoh callback saw it (time.monotonic, s).
    """

    topic: str
    typename: str
    msg: Any
    cdr: bytes
    attachment: wire.Attachment | None
    recv_monotonic_s: float


class Publisher:
    """Publishes one topic; thread-safe. Sequence numbers start at 1, +1 per sample."""

    def __init__(self, node: "ZenohNode", topic: str, typename: str, qos: TopicQos, entity_id: int):
        import zenoh

        self.node, self.topic, self.typename, self.qos = node, topic, typename, qos
        self.key = wire.topic_key(node.flavour, node.domain_id, topic, typename, node.key_prefix)
        self.liveliness_key = wire.liveliness_key(
            node.domain_id, node.zid, node.node_id, entity_id, wire.ENTITY_PUB, node.namespace,
            node.name, topic, typename, qos)
        self.gid = wire.gid_from_key(self.liveliness_key)
        self._seq = 1
        self._lock = threading.Lock()
        self.published = 0
        self._pub = node.session.declare_publisher(
            self.key,
            reliability=zenoh.Reliability.RELIABLE if qos.reliable else zenoh.Reliability.BEST_EFFORT,
            congestion_control=(zenoh.CongestionControl.BLOCK if qos.block_on_congestion
                                else zenoh.CongestionControl.DROP),
        )
        self._token = node._declare_token(self.liveliness_key)

    def publish(self, msg: Any) -> bytes:
        """Serialise (rosbags CDR) and publish ``msg``; returns the CDR bytes."""
        cdr = codec.encode(msg, self.typename)
        self.publish_cdr(cdr)
        return cdr

    def publish_cdr(self, cdr: bytes) -> None:
        """Publish already serialised CDR bytes (with the attachment in the rmw flavour)."""
        with self._lock:
            if self.node.flavour == "rmw":
                att = wire.pack_attachment(self._seq, time.time_ns(), self.gid)
                self._pub.put(cdr, attachment=att)
            else:
                self._pub.put(cdr)
            self._seq += 1
            self.published += 1

    def close(self) -> None:
        for obj in (self._token, self._pub):
            _undeclare(obj)
        self._token = None


class Subscription:
    """Receives one topic into a bounded deque (see the module doc)."""

    def __init__(self, node: "ZenohNode", topic: str, typename: str, qos: TopicQos, entity_id: int,
                 depth: int | None = None, callback: Callable[[Received], Any] | None = None):
        self.node, self.topic, self.typename, self.qos = node, topic, typename, qos
        self.callback = callback
        self.depth = int(depth or qos.depth)
        self.key = wire.topic_key(node.flavour, node.domain_id, topic, typename, node.key_prefix)
        self.liveliness_key = wire.liveliness_key(
            node.domain_id, node.zid, node.node_id, entity_id, wire.ENTITY_SUB, node.namespace,
            node.name, topic, typename, qos)
        self._buf: deque[tuple[int, float, bytes, wire.Attachment | None]] = deque(maxlen=self.depth)
        self._lock = threading.Lock()
        self.received = 0           # samples accepted into the queue
        self.overflow = 0           # older samples replaced (latest-wins / keep-last policy)
        self.dropped: Counter[str] = Counter()   # malformed, by reason
        self.lost = 0               # gaps in publishers' sequence numbers (lost on the way)
        self._last_seq: dict[bytes, int] = {}
        self._sub = node.session.declare_subscriber(self.key,
                                                    zenoh_handler(self._on_sample, direct=callback is not None))
        self._token = node._declare_token(self.liveliness_key)

    # zenoh thread: copy, check, enqueue. No zenoh calls, no decode, no blocking.
    def _on_sample(self, sample: Any) -> None:
        try:
            payload = sample.payload.to_bytes()
            if len(payload) > self.node.max_payload:
                self.dropped["too_large"] += 1
                return
            att = None
            if self.node.flavour == "rmw":
                raw = sample.attachment
                try:
                    att = wire.parse_attachment(None if raw is None else raw.to_bytes())
                except wire.WireError:
                    self.dropped["missing_attachment" if raw is None else "bad_attachment"] += 1
                    return
            item = (next(self.node.arrivals), time.monotonic(), payload, att)
            if self.callback is not None:
                self._deliver(item)
                return
            with self._lock:
                if att is not None:
                    self._track_seq(att)
                if len(self._buf) == self.depth:
                    self.overflow += 1
                self._buf.append(item)
                self.received += 1
            self.node.wake.set()
        except Exception:  # never let a sample kill zenoh's thread
            self.dropped["callback_error"] += 1

    def _deliver(self, item: tuple[int, float, bytes, wire.Attachment | None]) -> None:
        """Direct mode: sequence bookkeeping, decode, then the callback (on this zenoh thread)."""
        att = item[3]
        with self._lock:
            if att is not None:
                self._track_seq(att)
            self.received += 1
        rec = self.decode(item)
        if rec is not None:
            try:
                self.callback(rec)  # type: ignore[misc]
            except Exception:  # noqa: BLE001 - the callback's own errors must not kill zenoh's thread
                self.dropped["handler_error"] += 1

    def _track_seq(self, att: wire.Attachment) -> None:
        last = self._last_seq.get(att.gid)
        if last is not None and att.sequence_number > last + 1:
            self.lost += att.sequence_number - last - 1
        if len(self._last_seq) >= 1024 and att.gid not in self._last_seq:
            self._last_seq.clear()  # bounded under a flood of forged GIDs
        self._last_seq[att.gid] = att.sequence_number

    def drain(self) -> list[tuple[int, float, bytes, wire.Attachment | None]]:
        with self._lock:
            items = list(self._buf)
            self._buf.clear()
        return items

    def decode(self, item: tuple[int, float, bytes, wire.Attachment | None]) -> Received | None:
        _, t, payload, att = item
        try:
            msg = codec.decode(payload, self.typename, self.node.max_payload)
        except codec.DecodeError:
            self.dropped["bad_cdr"] += 1
            return None
        return Received(self.topic, self.typename, msg, payload, att, t)

    def stats(self) -> dict[str, Any]:
        return {"key": self.key, "received": self.received, "overflow": self.overflow,
                "dropped": dict(self.dropped), "lost": self.lost}

    def close(self) -> None:
        for obj in (self._token, self._sub):
            _undeclare(obj)
        self._token = None


class QueuedNode:
    """What the zenoh and rclpy nodes share: ``poll`` over the subscriptions' bounded queues and
    ``stats``. A subclass sets ``wake`` (an Event its callbacks set), ``subscriptions`` (with
    ``drain()`` -> ``[(arrival index, ...)]`` and ``decode(item)``) and ``publishers``."""

    wake: threading.Event
    subscriptions: list[Any]
    publishers: list[Any]

    def poll(self, timeout: float | None = 0.0) -> list[Received]:
        """Decoded samples that arrived since the last poll, in arrival order.

        Waits up to ``timeout`` s (None = forever) for the first one; returns [] on timeout.
        Undecodable samples are skipped (their subscription counts them).
        """
        if timeout is None or timeout > 0:
            self.wake.wait(timeout)
        self.wake.clear()
        items = [(it, sub) for sub in self.subscriptions for it in sub.drain()]
        items.sort(key=lambda p: p[0][0])
        out = []
        for it, sub in items:
            rec = sub.decode(it)
            if rec is not None:
                out.append(rec)
        return out

    def stats(self) -> dict[str, Any]:
        """Counters per subscribed topic (received, overflow, dropped, ...) and published counts."""
        return {
            "subscriptions": {s.topic: s.stats() for s in self.subscriptions},
            "published": {p.topic: p.published for p in self.publishers},
        }

    def close(self) -> None:  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    def __enter__(self) -> "QueuedNode":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class ZenohNode(QueuedNode):
    """A ROS 2 node's presence on a zenoh session.

    ``session``: an open ``zenoh.Session`` (:func:`tb3nav.bridge.session.open_session`); ``name`` (no
    '/') and ``namespace`` ('/' or '/tb3_0') resolve relative topics; ``flavour``: ``rmw`` | ``ros2dds``;
    ``domain_id`` (default ``ROS_DOMAIN_ID`` or 0); ``key_prefix`` (ros2dds: the bridge's namespace);
    ``max_payload`` (bytes; larger samples dropped and counted); ``own_session``: close it in :meth:`close`."""

    # One process-wide counter for node and entity ids, as rmw_zenoh's context (from 0; a node's
    # token repeats its own id: .../<nid>/<nid>/NN/...).
    _ids = itertools.count()

    def __init__(self, session: Any, name: str, namespace: str = "/", flavour: str = "rmw",
                 domain_id: int | None = None, key_prefix: str = "",
                 max_payload: int = codec.DEFAULT_MAX_PAYLOAD, own_session: bool = False):
        if flavour not in wire.FLAVOURS:
            raise ValueError(f"flavour: {flavour!r} is not one of {wire.FLAVOURS}")
        self.session, self.name, self.flavour = session, name, flavour
        self.namespace = wire.normalize_namespace(namespace)
        self.domain_id = wire.domain_id_from_env() if domain_id is None else int(domain_id)
        self.key_prefix, self.max_payload, self.own_session = key_prefix, int(max_payload), own_session
        self.zid = str(session.zid())
        self.node_id = next(ZenohNode._ids)
        self._entity_ids = ZenohNode._ids
        self.arrivals = itertools.count()
        self.wake = threading.Event()
        self._tokens: list[Any] = []
        self.publishers: list[Publisher] = []
        self.subscriptions: list[Subscription] = []
        self.liveliness_key = wire.liveliness_key(self.domain_id, self.zid, self.node_id, self.node_id,
                                                  wire.ENTITY_NODE, self.namespace, name)
        self._node_token = self._declare_token(self.liveliness_key)
        self._closed = False

    def _declare_token(self, key: str) -> Any:
        if self.flavour != "rmw":
            return None  # zenoh-bridge-ros2dds does the ROS graph itself
        token = self.session.liveliness().declare_token(key)
        self._tokens.append(token)
        return token

    def resolve(self, topic: str) -> str:
        return wire.resolve_topic(topic, self.namespace)

    def create_publisher(self, topic: str, typename: str, qos: TopicQos = wire.RELIABLE_QOS) -> Publisher:
        pub = Publisher(self, self.resolve(topic), typename, qos, next(self._entity_ids))
        self.publishers.append(pub)
        return pub

    def create_subscription(self, topic: str, typename: str, qos: TopicQos = wire.RELIABLE_QOS,
                            depth: int | None = None, callback: Callable[[Received], Any] | None = None
                            ) -> Subscription:
        """Subscribe; ``depth`` (default ``qos.depth``) bounds the queue, 1 = latest wins.

        ``callback``: direct mode (see the module doc): each decoded sample is handed to it on
        zenoh's thread and never queued (:meth:`poll` does not return it).
        """
        sub = Subscription(self, self.resolve(topic), typename, qos, next(self._entity_ids), depth, callback)
        self.subscriptions.append(sub)
        return sub

    def close(self) -> None:
        """Undeclare everything (tokens, publishers, subscribers), then close an owned session."""
        if self._closed:
            return
        self._closed = True
        for ent in self.subscriptions + self.publishers:
            ent.close()
        _undeclare(self._node_token)
        if self.own_session:
            try:
                self.session.close()
            except Exception:
                pass


def zenoh_handler(fn: Callable[[Any], None], direct: bool) -> Any:
    """zenoh's handler for ``fn``. Direct subscriptions run it on the zenoh thread that received
    the sample (zenoh-python's ``Callback(indirect=False)``, marked unstable there; a zenoh
    without it falls back to its default): no hand-over to a Python thread, and samples of one
    link (odom, then scan) are handled in order on one thread. Queued ones keep zenoh's default
    (a Python thread per subscriber), since their callbacks only enqueue."""
    if not direct:
        return fn
    import zenoh

    try:
        return zenoh.handlers.Callback(fn, indirect=False)
    except TypeError:  # a zenoh-python before the indirect option
        return fn


def _undeclare(obj: Any) -> None:
    if obj is None:
        return
    try:
        obj.undeclare()
    except Exception:
        pass  # already undeclared or session closed
