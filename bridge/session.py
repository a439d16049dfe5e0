"""Zenoh session configuration, like rmw_zenoh's: client or peer, endpoints, a config file.

A config file (``--zenoh-config``, else ``ZENOH_SESSION_CONFIG_URI``) is the base; the mode,
endpoints, multicast scouting and TLS flags override it. Without a file: a client connecting to
``tcp/localhost:7447`` (the robot's router), multicast off; the robot side (``tb3nav mock-robot``)
listens on ``tcp/127.0.0.1:7447`` as a peer (:func:`robot_defaults`). Every TLS file the config
names is checked before the session opens (:func:`tb3nav.bridge.acl.check_config_tls`)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from dataclasses import asdict, dataclass, field
from typing import Any

DEFAULT_ROUTER = "tcp/localhost:7447"
DEFAULT_ROBOT_LISTEN = "tcp/127.0.0.1:7447"  # tb3nav mock-robot without --listen/--connect/config
DEFAULT_PEER_LISTEN = "tcp/localhost:0"  # a peer without --listen (zenoh's own default is all interfaces)
CONFIG_ENV = "ZENOH_SESSION_CONFIG_URI"
MODES = ("client", "peer")


@dataclass
class SessionConfig:
    """How to open the zenoh session.

    ``mode``: ``client`` | ``peer`` (None: peer when ``listen`` is given); ``connect`` / ``listen``: zenoh
    endpoints (defaults: connect ``tcp/localhost:7447``; a peer listens on ``tcp/localhost:0``);
    ``config_file`` (None: ``$ZENOH_SESSION_CONFIG_URI``); ``multicast_scouting`` (None: off unless the
    file enables it); ``tls_ca`` / ``tls_cert`` / ``tls_key``: PEM files (mutual TLS), None: the file's."""

    mode: str | None = None
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    config_file: str | None = None
    multicast_scouting: bool | None = None
    tls_ca: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None

    def resolved_mode(self) -> str:
        mode = self.mode or ("peer" if self.listen else "client")
        if mode not in MODES:
            raise ValueError(f"zenoh mode: {mode!r} is not one of {MODES}")
        if mode == "client" and self.listen:
            raise ValueError("zenoh mode: a client cannot --listen; use --mode peer")
        return mode

    def resolved_file(self) -> str | None:
        path = self.config_file or os.environ.get(CONFIG_ENV) or None
        if path and not os.path.isfile(path):
            src = "--zenoh-config" if self.config_file else CONFIG_ENV
            raise ValueError(f"{src}: zenoh config file {path!r} does not exist")
        return path

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def add_session_arguments(parser: argparse.ArgumentParser | Any, group: bool = True, robot: bool = False) -> None:
    """Add --mode/--connect/--listen/--zenoh-config/--multicast-scouting (in a group if ``group``).

    ``robot``: the robot side's help (listens on :data:`DEFAULT_ROBOT_LISTEN` by default)."""
    g = parser.add_argument_group("zenoh session") if group else parser
    g.add_argument("--mode", choices=MODES, default=None,
                   help="zenoh mode (default: peer with --listen, else client)")
    if robot:
        connect_help = "endpoint to connect to, e.g. a router's, repeatable (default: none, listen instead)"
        listen_help = f"endpoint to listen on, repeatable (default {DEFAULT_ROBOT_LISTEN} without --connect)"
    else:
        connect_help = f"endpoint to connect to, repeatable (default {DEFAULT_ROUTER} without --listen)"
        listen_help = "endpoint to listen on, repeatable (peer mode; default: none)"
    g.add_argument("--connect", action="append", default=[], metavar="ENDPOINT", help=connect_help)
    g.add_argument("--listen", action="append", default=[], metavar="ENDPOINT", help=listen_help)
    g.add_argument("--zenoh-config", default=None, metavar="FILE",
                   help=f"zenoh JSON5 config file (default ${CONFIG_ENV} if set)")
    g.add_argument("--multicast-scouting", action="store_true", default=None,
                   help="enable multicast scouting (off by default)")
    g.add_argument("--tls-ca", default=None, metavar="PEM",
                   help="root CA certificate for tls/ endpoints (trust only it; see tb3nav security)")
    g.add_argument("--tls-cert", default=None, metavar="PEM",
                   help="this instance's certificate (mutual TLS: shown when listening and connecting)")
    g.add_argument("--tls-key", default=None, metavar="PEM", help="the private key of --tls-cert")


def robot_defaults(cfg: SessionConfig) -> SessionConfig:
    """The robot side's session: with no mode, endpoint or config file (also none in the
    environment), a peer listening on :data:`DEFAULT_ROBOT_LISTEN` (where ``tb3nav run``'s
    default client connects); else ``cfg`` unchanged."""
    if cfg.mode or cfg.connect or cfg.listen or cfg.config_file or os.environ.get(CONFIG_ENV):
        return cfg
    return dataclasses.replace(cfg, listen=[DEFAULT_ROBOT_LISTEN])


def session_config_from_args(args: argparse.Namespace) -> SessionConfig:
    return SessionConfig(
        mode=getattr(args, "mode", None),
        connect=list(getattr(args, "connect", []) or []),
        listen=list(getattr(args, "listen", []) or []),
        config_file=getattr(args, "zenoh_config", None),
        multicast_scouting=getattr(args, "multicast_scouting", None),
        tls_ca=getattr(args, "tls_ca", None),
        tls_cert=getattr(args, "tls_cert", None),
        tls_key=getattr(args, "tls_key", None),
    )


def build_zenoh_config(cfg: SessionConfig) -> Any:
    """A ``zenoh.Config`` from ``cfg`` (ValueError naming the bad option)."""
    import zenoh

    path = cfg.resolved_file()
    mode = cfg.resolved_mode()
    try:
        conf = zenoh.Config.from_file(path) if path else zenoh.Config()
    except Exception as exc:  # zenoh.ZError
        raise ValueError(f"zenoh config file {path!r}: {exc}") from None
    if cfg.mode is not None or not path:
        conf.insert_json5("mode", json.dumps(mode))
    connect = list(cfg.connect)
    if not path and not connect and not cfg.listen:
        connect = [DEFAULT_ROUTER]
    try:
        if connect:
            conf.insert_json5("connect/endpoints", json.dumps(connect))
        listen = list(cfg.listen)
        if not path and not listen and mode == "peer":
            listen = [DEFAULT_PEER_LISTEN]  # as rmw_zenoh's default: loopback only, any port
        if listen:
            conf.insert_json5("listen/endpoints", json.dumps(listen))
    except Exception as exc:
        raise ValueError(f"zenoh endpoints {connect + list(cfg.listen)}: {exc}") from None
    if cfg.multicast_scouting is not None or not path:
        conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(cfg.multicast_scouting)))
    _apply_tls(conf, cfg)
    return conf


def _apply_tls(conf: Any, cfg: SessionConfig) -> None:
    """Put the --tls-* files into ``conf``, then check every TLS file it names (CertificateError)."""
    from tb3nav.bridge import acl

    tls: dict[str, Any] = {}
    if cfg.tls_ca:
        tls["root_ca_certificate"] = os.path.abspath(cfg.tls_ca)
    if cfg.tls_cert or cfg.tls_key:
        if not (cfg.tls_cert and cfg.tls_key):
            raise ValueError("--tls-cert and --tls-key go together")
        cert, key = os.path.abspath(cfg.tls_cert), os.path.abspath(cfg.tls_key)
        tls.update(listen_certificate=cert, listen_private_key=key, connect_certificate=cert,
                   connect_private_key=key, enable_mtls=True, verify_name_on_connect=True)
    for k, v in tls.items():
        conf.insert_json5(f"transport/link/tls/{k}", json.dumps(v))
    endpoints: list[str] = []
    for k in ("connect/endpoints", "listen/endpoints"):
        try:
            v = json.loads(conf.get_json(k))
        except Exception:  # noqa: BLE001
            continue
        if isinstance(v, dict):  # per-mode endpoints: {"router": [...], "peer": [...]}
            v = [e for eps in v.values() for e in (eps or [])]
        endpoints.extend(str(e) for e in v or [])
    if tls and not any(e.startswith("tls/") for e in endpoints):
        given = [f for f, v in (("--tls-ca", cfg.tls_ca), ("--tls-cert", cfg.tls_cert), ("--tls-key", cfg.tls_key)) if v]
        raise ValueError(f"{'/'.join(given)} given but no tls/ endpoint (connect/listen {endpoints or 'default'}): "
                         f"the session would run in plain text; add e.g. --connect tls/HOST:7447 or drop the TLS flags")
    acl.check_config_tls(conf, endpoints)


def open_session(cfg: SessionConfig, wait_s: float = 0.0, log: Any = None,
                 should_stop: Any = None) -> Any:
    """Open a zenoh session (ValueError with the endpoints if it cannot be opened).

    A client whose router/peer is not up yet fails at once in zenoh; with ``wait_s`` > 0 the
    open is retried (every 0.25 s, a log line every 5 s) for that long, like rmw_zenoh waiting
    for its router. ``should_stop()`` (optional) aborts the wait.
    """
    import zenoh

    end = time.monotonic() + max(0.0, wait_s)
    last_log = time.monotonic()
    while True:
        conf = build_zenoh_config(cfg)
        try:
            return zenoh.open(conf)
        except Exception as exc:
            now = time.monotonic()
            if now >= end or (should_stop is not None and should_stop()):
                raise ValueError(
                    f"zenoh: cannot open a {cfg.resolved_mode()} session (connect "
                    f"{cfg.connect or ([] if cfg.listen or cfg.resolved_file() else [DEFAULT_ROUTER])}, "
                    f"listen {cfg.listen}): {exc}"
                ) from None
            if log is not None and now - last_log >= 5.0:
                last_log = now
                log(f"zenoh: waiting for {', '.join(cfg.connect or [DEFAULT_ROUTER])} to accept the connection "
                    f"(start tb3nav mock-robot, or the robot's zenoh router; {exc})")
            time.sleep(0.25)
