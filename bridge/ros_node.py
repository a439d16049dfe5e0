"""The :class:`tb3nav.bridge.zenoh_node.ZenohNode` interface on real rclpy (ROS 2 over DDS).

:class:`RosNode` runs the code written against ``ZenohNode`` (the mock robot, the demo's goal
sender and recorder) unchanged on a ROS 2 graph: the same ``create_publisher`` /
``create_subscription`` / ``publish`` / ``poll``, with rosbags messages. Messages cross rclpy as
serialized CDR (``publish_raw``, ``raw=True``), (de)serialised by rosbags. An executor spins on a
background thread; callbacks only queue bytes. rclpy is imported in the constructor; the node
has its own ``Context`` and installs no signal handlers (docs/bridge.md, "Module notes")."""

from __future__ import annotations

import importlib
import itertools
import threading
import time
from collections import deque
from typing import Any

from tb3nav.bridge import codec, wire
from tb3nav.bridge.zenoh_node import QueuedNode, Received
from tb3nav.bridge.wire import TopicQos


def ros_message_class(typename: str) -> type:
    """The rclpy message class of ``pkg/msg/Name`` (ValueError if its package is missing)."""
    pkg, kind, name = typename.split("/")
    try:
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"type: {typename!r} is not importable from rclpy's Python path ({exc})") from None


def qos_profile(qos: TopicQos) -> Any:
    """rclpy ``QoSProfile`` of a :class:`TopicQos` (reliability, history/depth, durability)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT,
        history=HistoryPolicy.KEEP_ALL if qos.keep_all else HistoryPolicy.KEEP_LAST,
        depth=qos.depth,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local else DurabilityPolicy.VOLATILE,
    )


class RosPublisher:
    """One rclpy publisher that takes rosbags messages (``publish``) or CDR (``publish_cdr``)."""

    def __init__(self, node: "RosNode", topic: str, typename: str, qos: TopicQos) -> None:
        self.typename, self.qos = typename, qos
        self._pub = node.node.create_publisher(ros_message_class(typename), topic, qos_profile(qos))
        self.topic = self._pub.topic_name
        self.published = 0

    def publish(self, msg: Any) -> bytes:
        """Serialise (rosbags CDR) and publish ``msg``; returns the CDR bytes."""
        cdr = codec.encode(msg, self.typename)
        self.publish_cdr(cdr)
        return cdr

    def publish_cdr(self, cdr: bytes) -> None:
        self._pub.publish(bytes(cdr))
        self.published += 1

    def subscription_count(self) -> int:
        return int(self._pub.get_subscription_count())


class RosSubscription:
    """One raw rclpy subscription into a bounded deque (``depth``; 1 = latest wins)."""

    def __init__(self, node: "RosNode", topic: str, typename: str, qos: TopicQos, depth: int | None) -> None:
        self.node, self.typename, self.qos = node, typename, qos
        self.depth = int(depth or qos.depth)
        self._buf: deque[tuple[int, float, bytes]] = deque(maxlen=self.depth)
        self._lock = threading.Lock()
        self.received = 0
        self.overflow = 0
        self.dropped = 0
        self._sub = node.node.create_subscription(ros_message_class(typename), topic, self._callback,
                                                  qos_profile(qos), raw=True)
        self.topic = self._sub.topic_name

    def _callback(self, data: bytes) -> None:
        item = (next(self.node.arrivals), time.monotonic(), bytes(data))
        with self._lock:
            if len(self._buf) == self.depth:
                self.overflow += 1
            self._buf.append(item)
            self.received += 1
        self.node.wake.set()

    def drain(self) -> list[tuple[int, float, bytes]]:
        with self._lock:
            items = list(self._buf)
            self._buf.clear()
        return items

    def decode(self, item: tuple[int, float, bytes]) -> Received | None:
        _, t, payload = item
        try:
            msg = codec.decode(payload, self.typename)
        except codec.DecodeError:
            self.dropped += 1
            return None
        return Received(self.topic, self.typename, msg, payload, None, t)

    def stats(self) -> dict[str, Any]:
        return {"received": self.received, "overflow": self.overflow, "dropped": self.dropped}


class RosNode(QueuedNode):
    """A ROS 2 node on rclpy with :class:`~tb3nav.bridge.zenoh_node.ZenohNode`'s interface.

    Args:
        name: node name. namespace: ROS namespace ('/' or '/tb3_0'); relative topics resolve
            under it. domain_id: ROS domain (default: ``ROS_DOMAIN_ID`` or 0).
        ros_args: extra ROS arguments (e.g. ``["-p", "use_sim_time:=true"]``).
    """

    def __init__(self, name: str, namespace: str = "/", domain_id: int | None = None,
                 ros_args: list[str] | None = None) -> None:
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        from tb3nav.runtime.rclpy_node import make_executor

        self.name = name
        self.namespace = wire.normalize_namespace(namespace)
        self.domain_id = wire.domain_id_from_env() if domain_id is None else int(domain_id)
        self.context = rclpy.Context()
        args = [name] + (["--ros-args", *ros_args] if ros_args else [])
        rclpy.init(args=args, context=self.context, domain_id=self.domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, namespace=self.namespace, context=self.context)
        self.arrivals = itertools.count()
        self.wake = threading.Event()
        self.publishers: list[RosPublisher] = []
        self.subscriptions: list[RosSubscription] = []
        self._executor = make_executor("events", context=self.context)
        self._executor.add_node(self.node)
        self._closed = False
        self._thread = threading.Thread(target=self._spin, name=f"rclpy-{name}", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while not self._closed and self.context.ok():
                self._executor.spin_once(timeout_sec=0.1)
        except Exception:  # noqa: BLE001 - context shut down under us while closing
            if not self._closed:
                raise

    @property
    def zid(self) -> str:
        """Stand-in for ZenohNode.zid in log lines: the node's fully qualified name."""
        return self.node.get_fully_qualified_name()

    def create_publisher(self, topic: str, typename: str, qos: TopicQos = wire.RELIABLE_QOS) -> RosPublisher:
        pub = RosPublisher(self, topic, typename, qos)
        self.publishers.append(pub)
        return pub

    def create_subscription(self, topic: str, typename: str, qos: TopicQos = wire.RELIABLE_QOS,
                            depth: int | None = None) -> RosSubscription:
        """Subscribe; ``depth`` (default ``qos.depth``) bounds the queue, 1 = latest wins."""
        sub = RosSubscription(self, topic, typename, qos, depth)
        self.subscriptions.append(sub)
        return sub

    def close(self) -> None:
        """Stop spinning, destroy the node and shut its context down."""
        if self._closed:
            return
        self._closed = True
        self._thread.join(timeout=2.0)
        try:
            self._executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            if self.context.ok():
                self.context.try_shutdown()
