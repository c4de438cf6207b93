"""Who a process is on the swarm's network, and where its credentials live: no
cryptography here (the processes import this; making and verifying certificates is
:mod:`rdv.comms.pki`, which the tools use).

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
:meth:`Identity.file_stem`. Keys are created mode 0600; directories are 0700.
"""

from __future__ import annotations

import os
import re
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path

from rdv.comms import keys
from rdv.comms.config import ConfigError
from rdv.comms.output import umask

__all__ = ["CA_CERT", "CA_KEY", "ROLES", "Credentials", "Identity", "PkiError",
           "credentials_in", "private_dir"]

ROLES = ("agent", "world", "operator", "monitor", "router")
CA_CERT = "ca.crt"
CA_KEY = "ca.key"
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

    def check_files(self) -> None:
        """The three files exist, are readable and look like PEM, and the key is not
        readable by others (PkiError naming the file otherwise). The cryptographic checks
        (:func:`rdv.comms.pki.verify`) are the tools' and Zenoh's, at connect time."""
        for path, marker in ((self.ca, b"-----BEGIN CERTIFICATE-----"),
                             (self.cert, b"-----BEGIN CERTIFICATE-----"),
                             (self.key, b"-----BEGIN ")):
            data = read_file(path)
            if marker not in data:
                raise PkiError(path, "is not a PEM " + ("private key" if path == self.key
                                                        else "certificate"))
        check_key_mode(self.key)


def credentials_in(directory: Path, identity: Identity) -> Credentials:
    """The credentials of ``identity`` in a PKI directory (by file name), their files
    checked (:meth:`Credentials.check_files`)."""
    directory = Path(directory)
    creds = Credentials(ca=directory / CA_CERT, cert=directory / f"{identity.file_stem}.crt",
                        key=directory / f"{identity.file_stem}.key")
    creds.check_files()
    return creds


# --------------------------------------------------------------------------- files


def private_dir(path: Path) -> Path:
    """Create ``path`` (and parents) if needed, mode 0700; refuse a directory that another
    user owns or that others can read or write (someone could have planted it)."""
    try:
        path.mkdir(parents=True, exist_ok=True, mode=0o700)
    except (FileExistsError, NotADirectoryError):
        raise PkiError(path, "is not a directory (or a parent of it is a file)") from None
    except OSError as err:
        raise PkiError(path, f"cannot be made ({err.strerror or err})") from None
    st = path.lstat()
    if not stat.S_ISDIR(st.st_mode):
        raise PkiError(path, "is not a directory")
    if st.st_uid != os.getuid():
        raise PkiError(path, f"is owned by uid {st.st_uid}, not by this user")
    if st.st_mode & 0o077:
        os.chmod(path, 0o700)
    return path


def write_new(path: Path, data: bytes, mode: int) -> None:
    """Write ``data`` to a new file of ``mode``, whole or not at all, and never over an
    existing one (FileExistsError: keys are not overwritten by accident, and a symlink
    planted there is refused, never followed). It is written beside it first, then
    hard-linked to its name, so no other process ever sees a half-written file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), mode & ~umask())
            f.write(data)
        os.link(tmp, path)
    finally:
        os.unlink(tmp)



def read_file(path: Path) -> bytes:
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise PkiError(path, "no such file") from None
    except OSError as err:
        raise PkiError(path, f"cannot read it ({err.strerror})") from None


def check_key_mode(path: Path) -> None:
    mode = Path(path).stat().st_mode
    if mode & 0o077:
        raise PkiError(path, f"private key readable by others (mode {mode & 0o777:o}); "
                       f"chmod 600 it")
