"""The swarm's PKI: one certificate authority per swarm, one certificate per process.

Every Zenoh link of a secure swarm is TLS with mutual authentication
(:mod:`rdv.comms.security`): a process proves who it is with a certificate that the
swarm's CA signed, and the router's access control grants rights by the certificate's
common name (CN), which names a role:

===========  ==============================  =========================================
role         common name                     may write (see :mod:`rdv.comms.acl`)
===========  ==============================  =========================================
agent        ``rdv/<swarm>/agent/<ids>``     ``rdv/<swarm>/agent/<id>/**`` for each id
                                             (one id, or a process's several: "5-9")
world        ``rdv/<swarm>/world``           ``rdv/<swarm>/world/**``
operator     ``rdv/<swarm>/operator``        ``rdv/<swarm>/ctl/**`` (``rdv netem``)
monitor      ``rdv/<swarm>/monitor``         nothing: it only reads (monitor, status,
                                             the launcher, a vehicle on the swarm clock)
router       ``rdv/<swarm>/router``          nothing of its own; it carries the others
===========  ==============================  =========================================

A PKI directory holds ``ca.crt`` (and, where certificates are issued, ``ca.key``) and one
``<name>.crt``/``<name>.key`` pair per issued identity, ``<name>`` being
:meth:`Identity.file_stem`. Keys are ECDSA P-256, PKCS#8 PEM, created mode 0600 (never
world-readable); directories are 0700. Certificates carry both TLS usages (server and
client: a peer both listens and connects) and the subject alternative names 127.0.0.1,
::1 and localhost, plus any hosts given.

Uses the ``cryptography`` package; nothing here talks to the network.
"""

from __future__ import annotations

import datetime as _dt
import ipaddress
import os
import re
import stat
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from rdv.comms import keys
from rdv.comms.config import ConfigError

__all__ = ["CA_CERT", "CA_KEY", "ROLES", "Credentials", "Identity", "PkiError", "ca_swarm",
           "init_ca", "issue", "load_credentials", "not_valid_after", "private_dir"]

ROLES = ("agent", "world", "operator", "monitor", "router")
CA_CERT = "ca.crt"
CA_KEY = "ca.key"
CA_DAYS = 3650
LEAF_DAYS = 825
_ORG = "nn-rendezvous"
_LOCAL_SANS = ("127.0.0.1", "::1", "localhost")
_CN_RE = re.compile(r"^rdv/(?P<swarm>[^/]+)/(?P<role>agent|world|operator|monitor|router)"
                    r"(?:/(?P<ids>[0-9,-]+))?$")


class PkiError(ConfigError):
    """A PKI file that is missing, unreadable, unsafe or does not fit; names the file."""

    def __init__(self, path: Path | str, message: str) -> None:
        super().__init__(str(path), message)
        self.path = Path(path)


@dataclass(frozen=True)
class Identity:
    """Who a certificate says its holder is: a role of one swarm; an agent identity names
    the agent ids its process carries (one, or several sharing one session)."""

    swarm: str
    role: str
    agent_ids: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        keys.check_swarm(self.swarm)
        if self.role not in ROLES:
            raise ValueError(f"role must be one of {', '.join(ROLES)}; got {self.role!r}")
        if (self.role == "agent") != bool(self.agent_ids):
            raise ValueError("an agent identity needs its ids, and only an agent has any")
        for i in self.agent_ids:
            keys.check_agent_id(i)
        if tuple(sorted(set(self.agent_ids))) != self.agent_ids:
            raise ValueError(f"agent ids must be ascending and distinct: {self.agent_ids}")

    @classmethod
    def agent(cls, swarm: str, *agent_ids: int) -> Identity:
        return cls(swarm, "agent", tuple(sorted(agent_ids)))

    @property
    def common_name(self) -> str:
        tail = f"/{keys.format_ids(self.agent_ids)}" if self.agent_ids else ""
        return f"rdv/{self.swarm}/{self.role}{tail}"

    @property
    def file_stem(self) -> str:
        return f"agent-{keys.format_ids(self.agent_ids)}" if self.agent_ids else self.role

    @classmethod
    def from_common_name(cls, cn: str) -> Identity:
        m = _CN_RE.match(cn)
        if m is None or (m["role"] == "agent") != (m["ids"] is not None):
            raise ValueError(f"not an nn-rendezvous common name: {cn!r}")
        ids = keys.parse_ids(m["ids"]) if m["ids"] is not None else ()
        ident = cls(m["swarm"], m["role"], tuple(sorted(ids)))
        if ident.common_name != cn:
            raise ValueError(f"not a canonical nn-rendezvous common name: {cn!r}")
        return ident


@dataclass(frozen=True)
class Credentials:
    """What one process needs for mutual TLS: the CA's certificate, its own certificate
    and its private key (three PEM files)."""

    ca: Path
    cert: Path
    key: Path

    def check(self) -> Identity:
        """The identity of ``cert``, after checking the three files fit together: readable,
        the key not readable by others, the certificate signed by the CA, in date, and the
        key its own. PkiError naming the file otherwise."""
        ca = _read_cert(self.ca)
        cert = _read_cert(self.cert)
        key = _read_key(self.key)
        try:
            cert.verify_directly_issued_by(ca)
        except (InvalidSignature, ValueError, TypeError):
            raise PkiError(self.cert, f"not signed by the CA in {self.ca}") from None
        now = _dt.datetime.now(_dt.UTC)
        if not cert.not_valid_before_utc <= now <= cert.not_valid_after_utc:
            raise PkiError(self.cert, f"not valid now (valid {cert.not_valid_before_utc:%Y-%m-%d}"
                           f" to {cert.not_valid_after_utc:%Y-%m-%d})")
        pub = key.public_key().public_bytes(serialization.Encoding.DER,
                                            serialization.PublicFormat.SubjectPublicKeyInfo)
        if pub != cert.public_key().public_bytes(serialization.Encoding.DER,
                                                 serialization.PublicFormat.SubjectPublicKeyInfo):
            raise PkiError(self.key, f"is not the key of {self.cert}")
        try:
            return Identity.from_common_name(_cn(cert))
        except ValueError as err:
            raise PkiError(self.cert, str(err)) from None


# --------------------------------------------------------------------------- files


def private_dir(path: Path) -> Path:
    """Create ``path`` (and parents) if needed, mode 0700; refuse a directory that another
    user owns or that others can read or write (someone could have planted it)."""
    path.mkdir(parents=True, exist_ok=True, mode=0o700)
    st = path.lstat()
    if not stat.S_ISDIR(st.st_mode):
        raise PkiError(path, "is not a directory")
    if st.st_uid != os.getuid():
        raise PkiError(path, f"is owned by uid {st.st_uid}, not by this user")
    if st.st_mode & 0o077:
        os.chmod(path, 0o700)
    return path


def _write_new(path: Path, data: bytes, mode: int) -> None:
    """Write ``data`` to a new file created with ``mode`` (never an existing one: keys are
    not overwritten by accident, and no other process sees a half-written file)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), mode)
    try:
        os.write(fd, data)
    finally:
        os.close(fd)


def _read(path: Path) -> bytes:
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise PkiError(path, "no such file") from None
    except OSError as err:
        raise PkiError(path, f"cannot read it ({err.strerror})") from None


def _read_cert(path: Path) -> x509.Certificate:
    data = _read(path)
    try:
        return x509.load_pem_x509_certificate(data)
    except ValueError:
        raise PkiError(path, "is not a PEM certificate") from None


def _read_key(path: Path) -> ec.EllipticCurvePrivateKey:
    data = _read(path)
    mode = Path(path).stat().st_mode
    if mode & 0o077:
        raise PkiError(path, f"private key readable by others (mode {mode & 0o777:o}); "
                       f"chmod 600 it")
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError):
        raise PkiError(path, "is not an unencrypted PEM private key") from None
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise PkiError(path, "is not an EC private key")
    return key


def _cn(cert: x509.Certificate) -> str:
    attrs = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(attrs[0].value) if attrs else ""


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _cert_pem(cert: x509.Certificate) -> bytes:
    return cert.public_bytes(serialization.Encoding.PEM)


# --------------------------------------------------------------------------- CA and leaves


def init_ca(directory: Path, swarm: str, days: int = CA_DAYS) -> Path:
    """Create the swarm's CA in ``directory`` (a new or empty private directory): ``ca.crt``
    and ``ca.key``. Returns the certificate's path."""
    try:
        keys.check_swarm(swarm)
    except ValueError as err:
        raise ConfigError("--swarm", str(err)) from None
    directory = private_dir(Path(directory))
    for name in (CA_CERT, CA_KEY):
        if (directory / name).exists():
            raise PkiError(directory / name, "exists already (a CA is made once; issue "
                           "certificates from it, or choose another directory)")
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, _ORG),
                      x509.NameAttribute(NameOID.COMMON_NAME, f"rdv/{swarm} CA")])
    now = _dt.datetime.now(_dt.UTC)
    ski = x509.SubjectKeyIdentifier.from_public_key(key.public_key())
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - _dt.timedelta(minutes=5))
            .not_valid_after(now + _dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True,
                                         crl_sign=True, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False,
                                         decipher_only=False), critical=True)
            .add_extension(ski, critical=False)
            .sign(key, hashes.SHA256()))
    _write_new(directory / CA_KEY, _key_pem(key), 0o600)
    _write_new(directory / CA_CERT, _cert_pem(cert), 0o644)
    return directory / CA_CERT


def ca_swarm(directory: Path) -> str:
    """The swarm a PKI directory's CA was made for."""
    cn = _cn(_read_cert(Path(directory) / CA_CERT))
    m = re.match(r"^rdv/(.+) CA$", cn)
    if m is None:
        raise PkiError(Path(directory) / CA_CERT, f"is not an nn-rendezvous CA ({cn!r})")
    return m.group(1)


def _san(hosts: Iterable[str]) -> x509.SubjectAlternativeName:
    names: list[x509.GeneralName] = []
    for h in dict.fromkeys((*_LOCAL_SANS, *hosts)):
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    return x509.SubjectAlternativeName(names)


def issue(directory: Path, identity: Identity, hosts: Iterable[str] = (),
          days: int = LEAF_DAYS) -> Credentials:
    """Issue ``identity`` a key and a certificate signed by the CA in ``directory``.

    Writes ``<stem>.key`` (0600) and ``<stem>.crt`` there; returns the three paths. The
    certificate names ``hosts`` (IP addresses or DNS names) besides loopback, for peers
    that verify the name of the host they connect to."""
    directory = Path(directory)
    swarm = ca_swarm(directory)
    if identity.swarm != swarm:
        raise PkiError(directory / CA_CERT, f"is the CA of swarm {swarm!r}, not "
                       f"{identity.swarm!r}")
    ca_cert = _read_cert(directory / CA_CERT)
    ca_key = _read_key(directory / CA_KEY)
    cert_path = directory / f"{identity.file_stem}.crt"
    key_path = directory / f"{identity.file_stem}.key"
    for p in (cert_path, key_path):
        if p.exists():
            raise PkiError(p, "exists already (remove it to issue a new one)")
    key = ec.generate_private_key(ec.SECP256R1())
    now = _dt.datetime.now(_dt.UTC)
    cert = (x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, _ORG),
                                     x509.NameAttribute(NameOID.COMMON_NAME,
                                                        identity.common_name)]))
            .issuer_name(ca_cert.subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - _dt.timedelta(minutes=5))
            .not_valid_after(min(now + _dt.timedelta(days=days), ca_cert.not_valid_after_utc))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=False,
                                         crl_sign=False, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False,
                                         decipher_only=False), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .add_extension(_san(hosts), critical=False)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256()))
    _write_new(key_path, _key_pem(key), 0o600)
    _write_new(cert_path, _cert_pem(cert), 0o644)
    return Credentials(ca=directory / CA_CERT, cert=cert_path, key=key_path)


def not_valid_after(cert_path: Path) -> _dt.datetime:
    """When the certificate at ``cert_path`` expires (UTC)."""
    return _read_cert(cert_path).not_valid_after_utc


def load_credentials(directory: Path, identity: Identity) -> Credentials:
    """The credentials of ``identity`` in a PKI directory, checked (PkiError otherwise)."""
    directory = Path(directory)
    creds = Credentials(ca=directory / CA_CERT, cert=directory / f"{identity.file_stem}.crt",
                        key=directory / f"{identity.file_stem}.key")
    found = creds.check()
    if found != identity:
        raise PkiError(creds.cert, f"is {found.common_name}, not {identity.common_name}")
    return creds
