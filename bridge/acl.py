"""Who may drive: the zenoh access-control list for the robot, its TLS config, and a checker.

:func:`robot_policy` is one zenoh 1.x ``access_control`` section for every zenoh instance on the
robot side; subjects are certificate common names (:mod:`tb3nav.bridge.security`), the default
is ``deny``: only the ``planner`` publishes ``cmd_vel``, only ``operators`` publish ``goal_pose`` and
``plan``, the ``robot`` anything else (the table: docs/bridge.md, "Module notes"). Topic rules
match ``**/<topic>/**`` (any domain, namespace, type). :func:`permits` evaluates the section for
one CN, message and key as zenoh does; :func:`write_configs` writes the JSON5 files."""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from tb3nav.bridge import security

GRAPH_KEY = "@ros2_lv/**"
DRIVE_TOPICS = ("cmd_vel",)
GOAL_TOPICS = ("goal_pose", "plan")
DEFAULT_PORT = 7447


def topic_keys(topics: tuple[str, ...] | list[str]) -> list[str]:
    """``**/<topic>/**`` for each ROS topic name (relative, e.g. ``cmd_vel`` or ``tb3nav/status``)."""
    return [f"**/{t.strip('/')}/**" for t in topics]


def _rule(rid: str, permission: str, messages: list[str], keys: list[str], flows: list[str] | None = None) -> dict:
    r: dict[str, Any] = {"id": rid, "permission": permission, "messages": messages, "key_exprs": keys}
    if flows is not None:
        r["flows"] = flows
    return r


def robot_policy(router_cns: list[str] | tuple[str, ...] = (security.ROUTER_CN,),
                 robot_cns: list[str] | tuple[str, ...] = (security.ROBOT_CN,),
                 planner_cns: list[str] | tuple[str, ...] = (security.PLANNER_CN,),
                 operator_cns: list[str] | tuple[str, ...] = ("operator-operator",),
                 planner_node: str = "tb3nav") -> dict[str, Any]:
    """The ``access_control`` section described in the module doc (a JSON-able dict)."""
    for what, cns in (("router", router_cns), ("robot", robot_cns), ("planner", planner_cns), ("operator", operator_cns)):
        if not cns or any(not c for c in cns):
            raise ValueError(f"{what} common names: need at least one non-empty name, got {list(cns)}")
    graph = ["liveliness_token", "liveliness_query", "declare_liveliness_subscriber", "reply"]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [
            _rule("ros-graph", "allow", graph, [GRAPH_KEY]),
            _rule("subscribe", "allow", ["declare_subscriber"], ["**"]),
            _rule("receive", "allow", ["put"], ["**"], ["egress"]),
            _rule("services", "allow", ["declare_queryable", "query", "reply"], ["**"]),
            _rule("relay", "allow", ["put", "delete"], ["**"], ["ingress"]),
            _rule("robot-publish", "allow", ["put"], ["**"], ["ingress"]),
            _rule("robot-may-not-drive", "deny", ["put", "delete"], topic_keys(DRIVE_TOPICS + GOAL_TOPICS), ["ingress"]),
            _rule("planner-publish", "allow", ["put"], topic_keys(DRIVE_TOPICS + (planner_node,)), ["ingress"]),
            _rule("operator-publish", "allow", ["put"], topic_keys(GOAL_TOPICS), ["ingress"]),
        ],
        "subjects": [
            {"id": "router", "cert_common_names": list(router_cns)},
            {"id": "robot", "cert_common_names": list(robot_cns)},
            {"id": "planner", "cert_common_names": list(planner_cns)},
            {"id": "operators", "cert_common_names": list(operator_cns)},
        ],
        "policies": [
            {"rules": ["ros-graph", "subscribe", "receive"], "subjects": ["router", "robot", "planner", "operators"]},
            {"rules": ["relay"], "subjects": ["router"]},
            {"rules": ["services"], "subjects": ["router", "robot", "planner"]},
            {"rules": ["robot-publish", "robot-may-not-drive"], "subjects": ["robot"]},
            {"rules": ["planner-publish"], "subjects": ["planner"]},
            {"rules": ["operator-publish"], "subjects": ["operators"]},
        ],
    }


# ---- evaluating a policy -------------------------------------------------------------------
def _includes(rule_key: str, key: str) -> bool:
    import zenoh

    return bool(zenoh.KeyExpr(rule_key).includes(zenoh.KeyExpr(key)))


def _subject_matches(subject: dict[str, Any], cn: str | None, interfaces: list[str] | None) -> bool:
    cns = subject.get("cert_common_names")
    if cns is not None and cn not in cns:
        return False
    ifs = subject.get("interfaces")
    if ifs is not None and not (interfaces and set(ifs) & set(interfaces)):
        return False
    return subject.get("usernames") is None  # usernames cannot be told from a link: not matched here


def permits(acl: dict[str, Any] | None, cn: str | None, message: str, key: str, flow: str = "ingress",
            interfaces: list[str] | None = None) -> bool:
    """Whether ``acl`` (a zenoh ``access_control`` section) lets the peer with certificate
    common name ``cn`` do ``message`` (``put``, ``declare_subscriber``, ...) on ``key`` in
    ``flow`` (``ingress`` | ``egress``). Disabled or absent ACL: True."""
    if not acl or not acl.get("enabled"):
        return True
    subjects = {s["id"] for s in acl.get("subjects") or [] if _subject_matches(s, cn, interfaces)}
    rules = {r["id"]: r for r in acl.get("rules") or []}
    decisions = set()
    for pol in acl.get("policies") or []:
        if not subjects & set(pol.get("subjects") or []):
            continue
        for rid in pol.get("rules") or []:
            r = rules.get(rid)
            if r is None or message not in (r.get("messages") or []):
                continue
            if flow not in (r.get("flows") or ["ingress", "egress"]):
                continue
            if any(_includes(k, key) for k in r.get("key_exprs") or []):
                decisions.add(r.get("permission"))
    if "deny" in decisions:
        return False
    if "allow" in decisions:
        return True
    return acl.get("default_permission", "deny") == "allow"


def acl_of(conf: Any) -> dict[str, Any] | None:
    """The ``access_control`` section of a ``zenoh.Config`` (None if it cannot be read)."""
    try:
        return json.loads(conf.get_json("access_control"))
    except Exception:  # noqa: BLE001
        return None


class LinkAudit:
    """Logs each zenoh link that opens on a session: the peer's certificate CN and whether the
    session's access-control list lets it publish the ``watched`` keys (topic -> key, ``put``).

    zenoh drops a denied sample inside its router (logged only at TRACE), so this is where
    ``tb3nav run`` says, when a peer connects, that its goals (or commands) will be dropped;
    ``acl``: the session's ``access_control`` section (:func:`acl_of`); ``log``: ``warning`` for a peer
    that may publish none of them, else ``info``."""

    def __init__(self, session: Any, acl: dict[str, Any] | None, watched: dict[str, str],
                 log: logging.Logger | Any):
        self.acl, self.watched, self.log = acl, dict(watched), log
        self.lines: list[str] = []
        self._listener = session.info.declare_link_events_listener(self._on_event, history=True)

    def describe(self, cn: str | None, interfaces: list[str] | None) -> tuple[bool, str]:
        """(may publish any watched topic, a sentence saying what this peer may publish)."""
        allowed = [t for t, k in self.watched.items() if permits(self.acl, cn, "put", k, "ingress", interfaces)]
        refused = [t for t in self.watched if t not in allowed]
        who = f"certificate CN {cn!r}" if cn else "no certificate"
        parts = [f"may publish {', '.join(allowed)}"] if allowed else []
        if refused:
            parts.append(f"its {', '.join(refused)} samples are dropped by the access-control list")
        return bool(allowed), f"{who}: " + "; ".join(parts)

    def _on_event(self, event: Any) -> None:  # zenoh thread: no zenoh calls here
        try:
            link = event.link
            if str(event.kind) != str(_put_kind()):
                return
            ok, text = self.describe(link.auth_identifier, list(link.interfaces or []))
            line = f"zenoh link {link.dst}: {text}"
            self.lines.append(line)
            (self.log.info if ok else self.log.warning)(f"tb3nav: {line}")
        except Exception as exc:  # noqa: BLE001 - never raise in zenoh's thread
            self.log.error(f"tb3nav: link audit error {type(exc).__name__}: {exc}")

    def close(self) -> None:
        try:
            self._listener.undeclare()
        except Exception:  # noqa: BLE001
            pass


def _put_kind() -> Any:
    import zenoh

    return zenoh.SampleKind.PUT


# ---- writing zenoh config files --------------------------------------------------------------
def tls_section(ca: str | os.PathLike[str], cert: str | os.PathLike[str] | None,
                key: str | os.PathLike[str] | None, mtls: bool = True) -> dict[str, Any]:
    """``transport/link/tls`` for one identity: trust only ``ca``, present ``cert``/``key``
    when listening and when connecting, require client certificates (``enable_mtls``)."""
    out: dict[str, Any] = {"root_ca_certificate": str(ca), "enable_mtls": bool(mtls),
                           "verify_name_on_connect": True, "close_link_on_expiration": True}
    if cert is not None and key is not None:
        out.update(listen_certificate=str(cert), listen_private_key=str(key),
                   connect_certificate=str(cert), connect_private_key=str(key))
    return out


@dataclass
class ConfigSet:
    """The files :func:`write_configs` wrote, by role (``router``, ``robot``, ``planner``,
    ``operator-<name>``)."""

    directory: Path
    files: dict[str, Path] = field(default_factory=dict)


def session_config(mode: str, tls: dict[str, Any], listen: list[str] | None = None,
                   connect: list[str] | None = None, acl: dict[str, Any] | None = None) -> dict[str, Any]:
    """A whole zenoh config (as a dict): mode, endpoints, TLS only, multicast scouting off, ACL."""
    conf: dict[str, Any] = {
        "mode": mode,
        "connect": {"endpoints": list(connect or [])},
        "listen": {"endpoints": list(listen or [])},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"protocols": ["tls"], "tls": tls}},
    }
    if acl is not None:
        conf["access_control"] = acl
    return conf


def write_configs(certs: security.CertSet, directory: str | os.PathLike[str] | None = None,
                  robot_host: str = "localhost", port: int = DEFAULT_PORT,
                  listen_host: str = "0.0.0.0", planner_node: str = "tb3nav",
                  target_dir: str | os.PathLike[str] | None = None) -> ConfigSet:
    """Write ``router.json5`` (rmw_zenohd: ``ZENOH_ROUTER_CONFIG_URI``), ``robot.json5`` (the
    robot's nodes / ``tb3nav mock-robot``), ``planner.json5`` (``tb3nav run``) and
    ``operator-<name>.json5`` per operator certificate in ``certs``.

    The router listens on ``tls/<listen_host>:<port>``; robot and planner connect to
    ``tls/localhost:<port>``; operators to ``tls/<robot_host>:<port>`` (must be a name or IP in
    the robot certificate's SANs). Paths inside are absolute: the certificates' directory, or
    ``target_dir`` (where the files will be copied on the robot / the operator's machine).
    """
    d = Path(directory or certs.directory)
    d.mkdir(parents=True, exist_ok=True)
    ids = certs.identities
    if not {"router", "robot", "planner"} <= set(ids):
        raise ValueError("certificates: need 'router', 'robot' and 'planner' identities")
    operators = [n for n in ids if n.startswith("operator-")]
    if not operators:
        raise ValueError("certificates: need at least one operator-<name> identity")
    acl = robot_policy([certs.common_names["router"]], [certs.common_names["robot"]], [certs.common_names["planner"]],
                       [certs.common_names[n] for n in operators], planner_node=planner_node)
    local = f"tls/localhost:{port}"

    base = Path(target_dir) if target_dir is not None else None

    def where(p: Path) -> Path:
        return base / p.name if base is not None else p.resolve()

    def tls(name: str) -> dict[str, Any]:
        f = ids[name]
        return tls_section(where(f.ca), where(f.cert), where(f.key))

    confs = {
        "router": session_config("router", tls("router"), listen=[f"tls/{listen_host}:{port}"], acl=acl),
        "robot": session_config("peer", tls("robot"), connect=[local], acl=acl),
        "planner": session_config("client", tls("planner"), connect=[local], acl=acl),
    }
    for n in operators:
        confs[n] = session_config("client", tls(n), connect=[f"tls/{robot_host}:{port}"])
    out = ConfigSet(d)
    for role, conf in confs.items():
        path = d / f"{role}.json5"
        path.write_text(json.dumps(conf, indent=2) + "\n")
        out.files[role] = path
    return out


def tls_files_of(conf: Any) -> tuple[str | None, str | None, str | None, list[tuple[str, str]]]:
    """(root CA, connect cert, connect key, [(listen cert, listen key)]) paths of a zenoh.Config."""
    def get(k: str) -> Any:
        try:
            return json.loads(conf.get_json(f"transport/link/tls/{k}"))
        except Exception:  # noqa: BLE001
            return None

    listen = []
    if get("listen_certificate") or get("listen_private_key"):
        listen.append((get("listen_certificate"), get("listen_private_key")))
    return get("root_ca_certificate"), get("connect_certificate"), get("connect_private_key"), listen


def uses_tls(endpoints: list[str]) -> bool:
    return any(str(e).startswith(("tls/", "quic/")) for e in endpoints)


def check_config_tls(conf: Any, endpoints: list[str], check: Callable[..., Any] = security.check_tls_files) -> list[dict]:
    """Validate every TLS file a zenoh.Config names (when ``endpoints`` use tls/quic or the
    config names TLS files); CertificateError naming the file. Returns the checked identities."""
    ca, ccert, ckey, listen = tls_files_of(conf)
    if not (uses_tls(endpoints) or ca or ccert or ckey or listen):
        return []
    if ca is None:
        raise security.CertificateError("<zenoh config>", "tls endpoints need a root CA certificate "
                                        "(--tls-ca or transport/link/tls/root_ca_certificate)")
    out = [check(ca, ccert, ckey) if (ccert or ckey) else check(ca)]
    for cert, key in listen:
        if (cert, key) != (ccert, ckey):
            out.append(check(ca, cert, key))
    return out
