"""``tb3nav security``: certificates and zenoh configs for a robot only known peers may drive.

    tb3nav security make-certs DIR [--operator alice --operator bob] [--host robot.local --host 192.168.1.20]
    tb3nav security check --tls-ca DIR/ca.pem --tls-cert DIR/planner.pem --tls-key DIR/planner.key

``make-certs`` writes a CA, the certificates and keys of the router, robot, planner and each
operator, and their zenoh JSON5 configs with :func:`tb3nav.bridge.acl.robot_policy`'s list;
``check`` validates one identity's files as ``tb3nav run`` does (exit 2 naming the file)."""

from __future__ import annotations

import argparse
import json
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    mk = sub.add_parser("make-certs", help="write a CA, certificates and zenoh configs into DIR")
    mk.add_argument("directory", metavar="DIR", help="folder for the CA, certificates and zenoh configs")
    mk.add_argument("--operator", action="append", default=[], metavar="NAME",
                    help="an operator certificate operator-NAME (repeatable; default: one named 'default', i.e. operator-default)")
    mk.add_argument("--host", action="append", default=[], metavar="NAME_OR_IP",
                    help="extra DNS name / IP for the certificates' SANs, e.g. the robot's address "
                         "(localhost and 127.0.0.1 are always in)")
    mk.add_argument("--robot-host", default=None, metavar="NAME_OR_IP",
                    help="where operators connect (default: the first --host, else localhost)")
    mk.add_argument("--port", type=int, default=7447, help="the router's TLS port")
    mk.add_argument("--target-dir", default=None, metavar="DIR",
                    help="name the files in the configs as under DIR, where you will copy them "
                         "(default: DIR itself, absolute)")
    mk.add_argument("--days", type=float, default=365.0, help="validity of the leaf certificates (days)")
    mk.add_argument("--force", action="store_true", help="replace existing files in DIR")
    ck = sub.add_parser("check", help="validate a CA / certificate / key as tb3nav run does at start-up")
    ck.add_argument("--tls-ca", required=True, metavar="PEM", help="the root CA certificate")
    ck.add_argument("--tls-cert", default=None, metavar="PEM", help="a certificate to check against the CA")
    ck.add_argument("--tls-key", default=None, metavar="PEM", help="the private key of --tls-cert")


def main(args: argparse.Namespace) -> int:
    try:
        from tb3nav.bridge import acl, security
    except ImportError as exc:
        print(f"tb3nav security: needs the bridge extra ({exc}); pip install 'tb3nav[bridge]'", file=sys.stderr)
        return 2
    if args.action == "check":
        try:
            info = security.check_tls_files(args.tls_ca, args.tls_cert, args.tls_key)
        except security.CertificateError as exc:
            print(f"tb3nav security check: {exc}", file=sys.stderr)
            return 2
        print(json.dumps(info))
        return 0
    hosts = tuple(dict.fromkeys([*security.DEFAULT_HOSTS, *args.host]))
    try:
        ids = security.default_identities(tuple(args.operator) or security.DEFAULT_OPERATORS, hosts)
        certs = security.make_certs(args.directory, ids, days=args.days, overwrite=args.force)
        robot_host = args.robot_host or (args.host[0] if args.host else "localhost")
        confs = acl.write_configs(certs, robot_host=robot_host, port=args.port, target_dir=args.target_dir)
    except (ValueError, FileExistsError, OSError) as exc:
        print(f"tb3nav security make-certs: {exc}", file=sys.stderr)
        return 2
    print(f"CA: {certs.ca_cert} (its key {certs.ca_key}: keep it off the robot)")
    for name, files in certs.identities.items():
        print(f"{name:>18}: CN {certs.common_names[name]!r}, {files.cert}, {files.key}, "
              f"config {confs.files.get(name)}" + (" (rmw_zenohd: ZENOH_ROUTER_CONFIG_URI)" if name == "router" else ""))
    return 0
