"""The swarm's certificate authority, with the ``cryptography`` package: make a CA, issue
one certificate per identity, verify credentials. Used by the tools (``rdv pki``, ``rdv
up``); the processes only read their files (:mod:`rdv.comms.identity`).

Keys are ECDSA P-256, PKCS#8 PEM, created mode 0600 (never world-readable, never
overwritten). A certificate says what it is for: only the router's is a server
certificate (extended key usage serverAuth, and clientAuth to reach another router),
naming the hosts clients reach it by (subject alternative names 127.0.0.1, ::1 and
localhost, plus any hosts given); every other role's is a client certificate (clientAuth
only, no host names). So a stolen agent certificate cannot serve a hub: a client's TLS
(rustls, ``verify_name_on_connect``) refuses a server certificate without serverAuth or
without the host it connected to, and the client then checks the hub's common name too
(:meth:`rdv.comms.session.Bus`).
"""

from __future__ import annotations

import datetime as _dt
import ipaddress
import re
from collections.abc import Iterable
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from rdv.comms import keys
from rdv.comms.config import ConfigError
from rdv.comms.identity import (
    CA_CERT,
    CA_KEY,
    ROLES,
    Credentials,
    Identity,
    PkiError,
    check_key_mode,
    private_dir,
    read_file,
    write_new,
)

__all__ = ["CA_CERT", "CA_DAYS", "CA_KEY", "LEAF_DAYS", "ROLES", "Credentials", "Identity",
           "PkiError", "ca_swarm", "init_ca", "is_server_role", "issue", "load_credentials",
           "not_valid_after", "private_dir", "purpose_problem", "verify"]

CA_DAYS = 3650
LEAF_DAYS = 825
_ORG = "nn-rendezvous"
_LOCAL_SANS = ("127.0.0.1", "::1", "localhost")
_SERVER_ROLE = "router"


def is_server_role(role: str) -> bool:
    """Whether a role's certificate is a server certificate (only the router's)."""
    return role == _SERVER_ROLE


def verify(creds: Credentials) -> Identity:
    """The identity of ``cert``, after checking the three files fit together: readable,
    the key not readable by others, the certificate signed by the CA, in date, and the
    key its own. PkiError naming the file otherwise."""
    ca = _read_cert(creds.ca)
    cert = _read_cert(creds.cert)
    key = _read_key(creds.key)
    try:
        cert.verify_directly_issued_by(ca)
    except (InvalidSignature, ValueError, TypeError):
        raise PkiError(creds.cert, f"not signed by the CA in {creds.ca}") from None
    now = _dt.datetime.now(_dt.UTC)
    if not cert.not_valid_before_utc <= now <= cert.not_valid_after_utc:
        raise PkiError(creds.cert, f"not valid now (valid {cert.not_valid_before_utc:%Y-%m-%d}"
                       f" to {cert.not_valid_after_utc:%Y-%m-%d})")
    pub = key.public_key().public_bytes(serialization.Encoding.DER,
                                        serialization.PublicFormat.SubjectPublicKeyInfo)
    if pub != cert.public_key().public_bytes(serialization.Encoding.DER,
                                             serialization.PublicFormat.SubjectPublicKeyInfo):
        raise PkiError(creds.key, f"is not the key of {creds.cert}")
    try:
        return Identity.from_common_name(_cn(cert))
    except ValueError as err:
        raise PkiError(creds.cert, str(err)) from None


def _read_cert(path: Path) -> x509.Certificate:
    data = read_file(path)
    try:
        return x509.load_pem_x509_certificate(data)
    except ValueError:
        raise PkiError(path, "is not a PEM certificate") from None


def _read_key(path: Path) -> ec.EllipticCurvePrivateKey:
    data = read_file(path)
    check_key_mode(path)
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
    write_new(directory / CA_KEY, _key_pem(key), 0o600)
    write_new(directory / CA_CERT, _cert_pem(cert), 0o644)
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

    Writes ``<stem>.key`` (0600) and ``<stem>.crt`` there; returns the three paths. A
    router's certificate is a server certificate naming ``hosts`` (IP addresses or DNS
    names: those its clients connect to) besides loopback; any other is a client
    certificate, which names no host (ConfigError naming --host if hosts are given)."""
    directory = Path(directory)
    hosts = tuple(hosts)
    server = is_server_role(identity.role)
    if hosts and not server:
        raise ConfigError("--host", f"only the router's certificate names hosts; a "
                          f"{identity.role} certificate is a client certificate")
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
    builder = (x509.CertificateBuilder()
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
               .add_extension(x509.ExtendedKeyUsage(_usages(server)), critical=False)
               .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                              critical=False)
               .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                   ca_key.public_key()), critical=False))
    if server:
        builder = builder.add_extension(_san(hosts), critical=False)
    cert = builder.sign(ca_key, hashes.SHA256())
    write_new(key_path, _key_pem(key), 0o600)
    write_new(cert_path, _cert_pem(cert), 0o644)
    return Credentials(ca=directory / CA_CERT, cert=cert_path, key=key_path)


def _usages(server: bool) -> list[x509.ObjectIdentifier]:
    if server:
        return [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
    return [ExtendedKeyUsageOID.CLIENT_AUTH]


def purpose_problem(cert_path: Path) -> str | None:
    """What is wrong with the purpose of the certificate at ``cert_path`` for its role, or
    None: a non-router certificate that is also a server certificate (serverAuth, or
    host names; issued by an rdv before certificates said what they are for) could serve
    a fake hub, and a router's that is not one cannot serve at all."""
    cert = _read_cert(cert_path)
    try:
        role = Identity.from_common_name(_cn(cert)).role
    except ValueError:
        return None
    try:
        usages = set(cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value)
    except x509.ExtensionNotFound:
        usages = set()                        # no EKU: rustls accepts it for any purpose
    try:
        cert.extensions.get_extension_for_class(x509.SubjectAlternativeName)
        names_hosts = True
    except x509.ExtensionNotFound:
        names_hosts = False
    if is_server_role(role):
        if ExtendedKeyUsageOID.SERVER_AUTH not in usages or not names_hosts:
            return "a router certificate that is not a server certificate: reissue it"
        return None
    if not usages or ExtendedKeyUsageOID.SERVER_AUTH in usages or names_hosts:
        return (f"a {role} certificate that is also a server certificate (an older rdv "
                "issued it): it could serve a fake hub; reissue it")
    return None


def not_valid_after(cert_path: Path) -> _dt.datetime:
    """When the certificate at ``cert_path`` expires (UTC)."""
    return _read_cert(cert_path).not_valid_after_utc


def load_credentials(directory: Path, identity: Identity) -> Credentials:
    """The credentials of ``identity`` in a PKI directory, checked (PkiError otherwise)."""
    directory = Path(directory)
    creds = Credentials(ca=directory / CA_CERT, cert=directory / f"{identity.file_stem}.crt",
                        key=directory / f"{identity.file_stem}.key")
    found = verify(creds)
    if found != identity:
        raise PkiError(creds.cert, f"is {found.common_name}, not {identity.common_name}")
    return creds
