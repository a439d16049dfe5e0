"""Live view: the ROS 2 topics as they travel, served to the Foxglove app (foxglove-sdk).

:class:`LiveView` starts foxglove-sdk's WebSocket server (``ws://127.0.0.1:8765``; the layout
``docs/foxglove-layout.json``) and republishes every record unchanged: one channel per topic,
schema = rosbags' ``ros2msg`` definition, encoding ``cdr``, the payload as it came over the wire.
The :class:`~tb3nav.bridge.mcap_recorder.McapRecorder` interface (``write``, ``write_received``,
``close``); ``write`` only queues bytes to subscribed clients (docs/bridge.md, "Module notes")."""

from __future__ import annotations

import time
from typing import Any

from tb3nav.bridge import codec

DEFAULT_PORT = 8765
VIEW_TOPICS = {  # what `tb3nav run --view` shows besides its own inputs: the robot's frames
    "/tf": codec.TF_MESSAGE, "/tf_static": codec.TF_MESSAGE,
}


class LiveView:
    """A Foxglove WebSocket server (``host``:``port``; port 0 = any free port, see :attr:`port`).

    ``topics`` (topic -> type): channels created before the server starts, so a client that
    connects at once sees them all and can subscribe (a channel created while a client
    subscribes can be refused by foxglove-sdk 0.30 with "Unknown channel ID"; measured here
    about 1 run in 4). Topics written later get a channel on their first message.
    """

    def __init__(self, port: int = DEFAULT_PORT, host: str = "127.0.0.1", name: str = "tb3nav",
                 topics: dict[str, str] | None = None) -> None:
        try:
            import foxglove
        except ImportError as exc:
            raise ValueError(f"--view needs the foxglove-sdk package ({exc}): pip install 'tb3nav[view]'") from None
        self._foxglove = foxglove
        self._context = foxglove.Context()  # our own channels only, not the process-wide default
        self._channels: dict[str, Any] = {}
        for topic, typename in (topics or {}).items():
            self._channel(topic, typename)
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self._context)
        except Exception as exc:  # noqa: BLE001 - foxglove raises its own error type (port taken, ...)
            raise ValueError(f"--view: cannot serve the live view on {host}:{port}: {exc}") from None
        self.port = int(self.server.port)
        self.url = f"ws://{host}:{self.port}"
        self.count = 0

    def _channel(self, topic: str, typename: str) -> Any:
        ch = self._channels.get(topic)
        if ch is None:
            fg = self._foxglove
            schema = fg.Schema(name=typename, encoding="ros2msg", data=codec.ros2msg_schema(typename).encode())
            ch = fg.Channel(topic, message_encoding="cdr", schema=schema, context=self._context)
            self._channels[topic] = ch
        return ch

    def write(self, topic: str, typename: str, cdr: bytes, log_time_ns: int | None = None) -> None:
        """Send one CDR message on ``topic`` to the clients subscribed to it."""
        self._channel(topic, typename).log(bytes(cdr), log_time=time.time_ns() if log_time_ns is None else
                                           int(log_time_ns))
        self.count += 1

    def write_received(self, rec: Any) -> None:
        """A :class:`tb3nav.bridge.zenoh_node.Received` (source timestamp when it has one)."""
        t = rec.attachment.source_timestamp_ns if rec.attachment is not None else None
        self.write(rec.topic, rec.typename, rec.cdr, t)

    def close(self) -> None:
        self.server.stop()


def add_view_arguments(parser: Any) -> None:
    """``--view`` and ``--view-port`` (``tb3nav demo`` and ``tb3nav run``)."""
    parser.add_argument("--view", action="store_true",
                        help="serve the live topics to the Foxglove app over its WebSocket protocol "
                             "(ws://127.0.0.1:PORT; layout: docs/foxglove-layout.json)")
    parser.add_argument("--view-port", type=int, default=DEFAULT_PORT, metavar="PORT",
                        help="port of the live view's WebSocket server (0 = any free port)")
