"""Who may drive the robot: certificates for Zenoh mutual TLS, and their start-up checks.

A small private PKI (``cryptography``; EC P-256, PKCS#8 PEM): a CA every zenoh instance trusts
only (keep ``ca.key`` off the robot) and one leaf per identity (``router``, ``robot``, ``planner``,
``operator-<name>``), whose common name is the access-control subject; leaves carry the SANs a
TLS client checks. :func:`check_tls_files` validates a (CA, certificate, key) triple before any
session opens (:class:`CertificateError` naming the file and the problem)."""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROUTER_CN = "tb3-router"
ROBOT_CN = "tb3-robot"
PLANNER_CN = "tb3nav-planner"
DEFAULT_OPERATORS = ("default",)  # -> operator-default.pem / .key / .json5
DEFAULT_HOSTS = ("localhost", "127.0.0.1")


class CertificateError(ValueError):
    """A TLS file that zenoh would refuse (or that would not authenticate its peer).

    ``path``: the file; ``problem``: what is wrong with it.
    """

    def __init__(self, path: str | os.PathLike[str], problem: str):
        self.path, self.problem = str(path), problem
        super().__init__(f"{self.path}: {problem}")


@dataclass(frozen=True)
class Identity:
    """One leaf certificate to issue: file stem, common name, extra SANs (DNS names or IPs)."""

    name: str
    common_name: str
    hosts: tuple[str, ...] = DEFAULT_HOSTS


@dataclass(frozen=True)
class CertFiles:
    """Paths of one identity's PEM files (certificate, private key) and of the CA certificate."""

    ca: Path
    cert: Path
    key: Path


@dataclass
class CertSet:
    """What :func:`make_certs` wrote: the CA files and each identity's files, by name."""

    directory: Path
    ca_cert: Path
    ca_key: Path
    identities: dict[str, CertFiles] = field(default_factory=dict)
    common_names: dict[str, str] = field(default_factory=dict)


# ---- making certificates -----------------------------------------------------------------
def _now() -> dt.datetime:
    return dt.datetime.now(dt.timezone.utc)


def _new_key() -> Any:
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.generate_private_key(ec.SECP256R1())


def _name(common_name: str) -> Any:
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "tb3nav"),
                      x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _sans(hosts: tuple[str, ...]) -> list[Any]:
    from cryptography import x509

    out: list[Any] = []
    for h in hosts:
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            out.append(x509.DNSName(h))
    return out


def make_ca(common_name: str = "tb3nav CA", days: float = 3650.0,
            not_before: dt.datetime | None = None) -> tuple[Any, Any]:
    """A self-signed CA: (private key, certificate), valid ``days`` from ``not_before`` (UTC, default now - 1 min)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes

    key = _new_key()
    start = not_before or _now() - dt.timedelta(minutes=1)
    cert = (x509.CertificateBuilder()
            .subject_name(_name(common_name)).issuer_name(_name(common_name))
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(start).not_valid_after(start + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                         content_commitment=False, key_encipherment=False,
                                         data_encipherment=False, key_agreement=False,
                                         encipher_only=False, decipher_only=False), critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
            .sign(key, hashes.SHA256()))
    return key, cert


def make_leaf(ca_key: Any, ca_cert: Any, common_name: str, hosts: tuple[str, ...] = DEFAULT_HOSTS,
              days: float = 365.0, not_before: dt.datetime | None = None) -> tuple[Any, Any]:
    """A certificate for ``common_name`` issued by the CA, usable as TLS server and client.

    ``hosts``: DNS names / IP addresses for the subjectAltName (a TLS client connecting to
    ``tls/127.0.0.1:PORT`` checks that the listener's certificate names 127.0.0.1).
    """
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID

    key = _new_key()
    start = not_before or _now() - dt.timedelta(minutes=1)
    builder = (x509.CertificateBuilder()
               .subject_name(_name(common_name)).issuer_name(ca_cert.subject)
               .public_key(key.public_key()).serial_number(x509.random_serial_number())
               .not_valid_before(start).not_valid_after(start + dt.timedelta(days=days))
               .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
               .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                     ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
               .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
                              critical=False))
    sans = _sans(tuple(hosts))
    if sans:
        builder = builder.add_extension(x509.SubjectAlternativeName(sans), critical=False)
    return key, builder.sign(ca_key, hashes.SHA256())


def write_pem(cert: Any, cert_path: Path, key: Any = None, key_path: Path | None = None) -> None:
    """Write a certificate (and its key, PKCS#8, mode 0600 whether created or overwritten) as PEM."""
    from cryptography.hazmat.primitives import serialization

    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    if key is not None and key_path is not None:
        data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                 serialization.NoEncryption())
        fd = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.fchmod(fd, 0o600)  # O_CREAT's mode applies only to a new file: an overwritten key is 0600 too
        with os.fdopen(fd, "wb") as f:
            f.write(data)


def default_identities(operators: tuple[str, ...] = DEFAULT_OPERATORS,
                       hosts: tuple[str, ...] = DEFAULT_HOSTS) -> list[Identity]:
    """router (CN tb3-router), robot (CN tb3-robot), planner (CN tb3nav-planner), and
    ``operator-<name>`` (same CN) per operator; ``hosts`` go into every certificate's SANs."""
    ids = [Identity("router", ROUTER_CN, tuple(hosts)), Identity("robot", ROBOT_CN, tuple(hosts)), Identity("planner", PLANNER_CN, tuple(hosts))]
    for op in operators:
        if not op or "/" in op or op.startswith("."):
            raise ValueError(f"operator name: {op!r} is not a plain name")
        ids.append(Identity(f"operator-{op}", f"operator-{op}", tuple(hosts)))
    return ids


def make_certs(directory: str | os.PathLike[str], identities: list[Identity] | None = None,
               days: float = 365.0, ca_days: float = 3650.0, overwrite: bool = False) -> CertSet:
    """Write ``ca.pem``/``ca.key`` and ``<name>.pem``/``<name>.key`` per identity into ``directory``.

    Refuses (FileExistsError) to replace existing files unless ``overwrite``.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    ids = default_identities() if identities is None else identities
    names = ["ca"] + [i.name for i in ids]
    if len(set(names)) != len(names):
        raise ValueError(f"identities: duplicate names in {names}")
    if not overwrite:
        existing = [str(d / f"{n}.{ext}") for n in names for ext in ("pem", "key") if (d / f"{n}.{ext}").exists()]
        if existing:
            raise FileExistsError(f"{existing[0]} exists (use --force to replace the certificates)")
    ca_key, ca_cert = make_ca(days=ca_days)
    out = CertSet(d, d / "ca.pem", d / "ca.key")
    write_pem(ca_cert, out.ca_cert, ca_key, out.ca_key)
    for ident in ids:
        key, cert = make_leaf(ca_key, ca_cert, ident.common_name, ident.hosts, days=days)
        files = CertFiles(out.ca_cert, d / f"{ident.name}.pem", d / f"{ident.name}.key")
        write_pem(cert, files.cert, key, files.key)
        out.identities[ident.name] = files
        out.common_names[ident.name] = ident.common_name
    return out


# ---- checking certificates at start-up -----------------------------------------------------
def _read(path: str | os.PathLike[str], what: str) -> bytes:
    p = Path(path)
    if not p.is_file():
        raise CertificateError(p, f"{what} file does not exist")
    try:
        return p.read_bytes()
    except OSError as exc:
        raise CertificateError(p, f"cannot read the {what} file ({exc.strerror})") from None


def load_certificate(path: str | os.PathLike[str], what: str = "certificate") -> Any:
    """The first certificate of a PEM file (CertificateError if missing or malformed)."""
    from cryptography import x509

    data = _read(path, what)
    if b"-----BEGIN CERTIFICATE-----" not in data:
        raise CertificateError(path, f"not a PEM {what} (no BEGIN CERTIFICATE block)")
    try:
        return x509.load_pem_x509_certificates(data)[0]
    except ValueError as exc:
        raise CertificateError(path, f"malformed PEM {what}: {exc}") from None


def load_private_key(path: str | os.PathLike[str]) -> Any:
    """An unencrypted PEM private key (CertificateError if missing, malformed or encrypted)."""
    from cryptography.hazmat.primitives import serialization

    data = _read(path, "private key")
    if b"PRIVATE KEY-----" not in data:
        raise CertificateError(path, "not a PEM private key (no BEGIN ... PRIVATE KEY block)")
    try:
        return serialization.load_pem_private_key(data, password=None)
    except TypeError:
        raise CertificateError(path, "the private key is encrypted; zenoh needs an unencrypted key") from None
    except ValueError as exc:
        raise CertificateError(path, f"malformed PEM private key: {exc}") from None


def _check_validity(cert: Any, path: str | os.PathLike[str], what: str, now: dt.datetime) -> None:
    start, end = cert.not_valid_before_utc, cert.not_valid_after_utc
    if now > end:
        raise CertificateError(path, f"the {what} expired on {end.isoformat()} (now {now.isoformat(timespec='seconds')})")
    if now < start:
        raise CertificateError(path, f"the {what} is not valid before {start.isoformat()} "
                                     f"(now {now.isoformat(timespec='seconds')}; check the clock)")


def _public_bytes(key: Any) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.public_bytes(serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo)


def common_name(cert: Any) -> str | None:
    """The certificate's subject CN (what zenoh's ACL matches in ``cert_common_names``)."""
    from cryptography.x509.oid import NameOID

    attrs = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(attrs[0].value) if attrs else None


def check_tls_files(ca: str | os.PathLike[str] | None, cert: str | os.PathLike[str] | None = None,
                    key: str | os.PathLike[str] | None = None, now: dt.datetime | None = None) -> dict[str, Any]:
    """Validate the files of one zenoh TLS identity before opening a session.

    ``ca``: the root CA certificate (required); ``cert``/``key``: this instance's certificate
    and private key (both or neither). Checks: each file exists and parses; the CA is a CA and
    in its validity period; the certificate is in its validity period, issued and signed by
    the CA; the key belongs to the certificate. Returns ``{"ca_cn", "cn", "not_after"}``;
    raises :class:`CertificateError` naming the file and the problem.
    """
    from cryptography import x509

    now = now or _now()
    if ca is None:
        raise CertificateError("<none>", "no root CA certificate given (--tls-ca / transport/link/tls/root_ca_certificate)")
    if (cert is None) != (key is None):
        missing = "private key (--tls-key)" if key is None else "certificate (--tls-cert)"
        raise CertificateError(cert or key or "<none>", f"a TLS certificate needs its {missing} too")
    ca_cert = load_certificate(ca, "CA certificate")
    try:
        bc = ca_cert.extensions.get_extension_for_class(x509.BasicConstraints).value
        is_ca = bool(bc.ca)
    except x509.ExtensionNotFound:
        is_ca = False
    if not is_ca:
        raise CertificateError(ca, "not a CA certificate (BasicConstraints CA:TRUE missing)")
    _check_validity(ca_cert, ca, "CA certificate", now)
    info: dict[str, Any] = {"ca_cn": common_name(ca_cert), "cn": None, "not_after": None}
    if cert is None:
        return info
    leaf = load_certificate(cert)
    _check_validity(leaf, cert, "certificate", now)
    try:
        leaf.verify_directly_issued_by(ca_cert)
    except (ValueError, TypeError) as exc:
        raise CertificateError(cert, f"not issued by the CA in {ca} ({exc})") from None
    except Exception as exc:  # cryptography.exceptions.InvalidSignature
        raise CertificateError(cert, f"not issued by the CA in {ca} (its signature does not verify "
                                     f"against that CA's key: {type(exc).__name__})") from None
    pkey = load_private_key(key)  # type: ignore[arg-type]
    if _public_bytes(pkey.public_key()) != _public_bytes(leaf.public_key()):
        raise CertificateError(key, f"this private key does not belong to the certificate {cert}")  # type: ignore[arg-type]
    info.update(cn=common_name(leaf), not_after=leaf.not_valid_after_utc.isoformat())
    return info
