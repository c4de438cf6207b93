"""How a process proves who it is on the swarm's network, and where a local run keeps it.

A secure session (the default) is Zenoh over TLS with mutual authentication: the process
presents its certificate (:mod:`rdv.comms.pki`) and accepts only peers whose certificate
the swarm's CA signed; plain ``tcp/`` links are off altogether, so a process without a
certificate from that CA cannot open a session with any of ours. The router enforces the
access-control rules of :mod:`rdv.comms.acl` on what each certificate may write.

Credentials come, in this order, from ``--cert/--key/--ca``, from ``--pki DIR`` (the file
of the process's own identity there), or, with neither, from the **local run**: ``rdv up``
keeps the credentials of its run in a private per-user directory named after the swarm
(:func:`local_run_dir`), with the hub's endpoint, so that ``rdv netem``, ``rdv status``
and ``rdv monitor --swarm S`` on the same machine need no flags. ``--insecure`` turns
security off (plain tcp, no access control), and every process says so.

It also reads what a router's TLS log says when it refuses a handshake
(:func:`tls_refusal`), and words a client's refusal of a hub that is not the swarm's
router (:func:`hub_refusal`; :class:`rdv.comms.session.Bus` checks it).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rdv.comms import keys
from rdv.comms.config import ConfigError
from rdv.comms.identity import Credentials, Identity, PkiError, credentials_in, private_dir

__all__ = ["HUB_FILE", "Security", "hub_refusal", "local_run_dir", "read_hub",
           "resolve_security", "tls_config", "tls_refusal", "write_hub"]

HUB_FILE = "hub.json"


@dataclass(frozen=True)
class Security:
    """A secure session: the process's credentials and, for a router (or each peer of a
    mesh), the access-control section it enforces."""

    credentials: Credentials
    identity: Identity
    access_control: Mapping[str, Any] | None = None


def local_run_dir(swarm: str) -> Path:
    """Where ``rdv up`` keeps the credentials and the hub endpoint of swarm ``swarm`` on
    this machine: ``$XDG_RUNTIME_DIR/rdv/<swarm>`` when that runtime directory exists,
    else ``/tmp/rdv-<uid>/<swarm>``. Not created here."""
    keys.check_swarm(swarm)
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    if xdg and Path(xdg).is_dir():
        return Path(xdg) / "rdv" / swarm
    return Path("/tmp") / f"rdv-{os.getuid()}" / swarm


def write_hub(run_dir: Path, endpoints: Sequence[str], launcher_pid: int) -> None:
    """Record the hub's endpoints (and who runs it) in a local run directory."""
    private_dir(run_dir)
    tmp = run_dir / f".{HUB_FILE}.{os.getpid()}"
    tmp.write_text(json.dumps({"endpoints": list(endpoints), "pid": launcher_pid}))
    os.chmod(tmp, 0o600)
    tmp.replace(run_dir / HUB_FILE)


def read_hub(run_dir: Path) -> tuple[str, ...] | None:
    """The hub endpoints a local run recorded, or None if there is no live run there."""
    try:
        data = json.loads((run_dir / HUB_FILE).read_text())
        pid = int(data["pid"])
        endpoints = tuple(str(e) for e in data["endpoints"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None          # the launcher is gone: a stale directory
    except PermissionError:
        pass
    return endpoints


def resolve_security(*, swarm: str | None, identity: Identity | None, insecure: bool,
                     pki_dir: Path | None, cert: Path | None, key: Path | None,
                     ca: Path | None, reader: bool = False) -> Security | None:
    """The security of a process from its flags (see the module docstring).

    ``identity`` is who the process is; a ``reader`` (it only subscribes) may present any
    certificate of the swarm, since every role may read. Returns None for --insecure.
    ConfigError (one line, naming the flag or the file) when the flags conflict or no
    usable credentials are found.
    """
    explicit = [f for f, v in (("--cert", cert), ("--key", key), ("--ca", ca)) if v is not None]
    if insecure:
        if explicit or pki_dir is not None:
            raise ConfigError("--insecure", "cannot be combined with --pki/--cert/--key/--ca")
        return None
    if explicit and pki_dir is not None:
        raise ConfigError("--pki", "give either --pki DIR or --cert/--key/--ca, not both")
    if explicit:
        if len(explicit) != 3:
            missing = sorted({"--cert", "--key", "--ca"} - set(explicit))
            raise ConfigError(missing[0], "--cert, --key and --ca go together")
        assert cert is not None and key is not None and ca is not None
        from rdv.comms.pki import verify  # cryptography: only for files given by hand

        creds = Credentials(ca=ca, cert=cert, key=key)
        found = verify(creds)
    else:
        if pki_dir is None:
            if swarm is None:
                raise ConfigError("--pki", "no credentials: give --pki DIR or "
                                  "--cert/--key/--ca, or --insecure")
            run_dir = local_run_dir(swarm)
            if read_hub(run_dir) is None:
                raise ConfigError("--pki", f"no credentials for swarm {swarm!r}: no rdv up of "
                                  f"it is running on this machine ({run_dir}); give --pki DIR "
                                  "(see rdv pki) or --cert/--key/--ca, or --insecure")
            pki_dir = run_dir
        creds, found = _from_dir(pki_dir, swarm, identity, reader)
    if swarm is not None and found.swarm != swarm:
        raise ConfigError("--cert", f"{creds.cert}: a certificate of swarm {found.swarm!r}, "
                          f"not {swarm!r}")
    if identity is not None and not reader and found != identity:
        raise ConfigError("--cert", f"{creds.cert}: is {found.common_name}; this process is "
                          f"{identity.common_name}")
    return Security(credentials=creds, identity=found)


def _from_dir(directory: Path, swarm: str | None, identity: Identity | None, reader: bool
              ) -> tuple[Credentials, Identity]:
    wanted = [identity] if identity is not None else []
    if reader and swarm is not None:
        wanted += [Identity(swarm, "monitor"), Identity(swarm, "operator")]
    errors = []
    for ident in wanted:
        try:
            creds = credentials_in(directory, ident)
            return creds, ident
        except PkiError as err:
            errors.append(err)
    if not errors:
        raise ConfigError("--pki", "a PKI directory needs --swarm to pick a certificate")
    raise errors[0]


def tls_config(security: Security, listening: bool) -> dict[str, Any]:
    """Zenoh's ``transport/link/tls`` section: mutual TLS with the swarm's CA, our
    certificate both to connect and (if ``listening``) to accept, names verified."""
    c = security.credentials
    out: dict[str, Any] = {"root_ca_certificate": str(c.ca), "enable_mtls": True,
                           "connect_certificate": str(c.cert),
                           "connect_private_key": str(c.key),
                           "verify_name_on_connect": True}
    if listening:
        out["listen_certificate"] = str(c.cert)
        out["listen_private_key"] = str(c.key)
    return out


# What a Zenoh router's warnings from its TLS link say when it refuses a handshake
# (eclipse-zenoh 1.x, zenoh_link_tls::unicast, the rustls error in the text), seen here:
# a plain tcp/ client, a client without a certificate, one whose certificate another CA
# signed (BadSignature, or UnknownIssuer when the issuer's name differs too), and a client
# that refused the router's own certificate (the alert it sent back).
_TLS_REFUSALS = (("InvalidContentType", "not_tls"),
                 ("peer sent no certificates", "no_certificate"),
                 ("invalid peer certificate", "foreign_certificate"),
                 ("received fatal alert", "router_certificate_refused"))


def tls_refusal(line: str) -> str | None:
    """The reason a line of a Zenoh router's log gives for a refused TLS handshake, or
    None for any other line: ``not_tls``, ``no_certificate``, ``foreign_certificate``,
    ``router_certificate_refused``, else ``tls_failure`` (another warning of the TLS link).
    """
    if "zenoh_link_tls" not in line or "WARN" not in line:
        return None
    for text, reason in _TLS_REFUSALS:
        if text in line:
            return reason
    return "tls_failure"


def hub_refusal(endpoint: str, common_name: str | None, want: str) -> str:
    """The one line saying a hub's certificate is not the swarm's router."""
    return (f"refused the hub at {endpoint}: its certificate is {common_name or 'unnamed'}, "
            f"not the swarm's router {want}")
