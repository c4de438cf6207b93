"""``rdv pki``: the certificates of a swarm that runs on several hosts.

    rdv pki init DIR --swarm S                     # the swarm's CA (ca.crt, ca.key)
    rdv pki issue DIR --role agent --ids 0-4       # agent-0.crt/.key ... agent-4
    rdv pki issue DIR --role world                 # world, operator, monitor, router
    rdv pki issue DIR --role router --host 10.0.0.1   # names the host for TLS name checks
    rdv pki show DIR                               # what DIR holds, and until when

Only the router's certificate is a server certificate, naming the hosts its clients
connect to (``--host``; loopback always); every other is a client certificate, which
names no host. ``show`` says so of a certificate that is not what its role needs (one an
older rdv issued, with serverAuth for every role): reissue it.

Copy ``ca.crt`` and each host's own ``.crt``/``.key`` files to that host (never
``ca.key``: whoever holds it can issue any identity) and give every command
``--pki DIR``. On one machine ``rdv up`` needs none of this: it makes a fresh CA per run.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
from pathlib import Path

from rdv.comms import keys, pki
from rdv.comms.config import ConfigError

__all__ = ["add_arguments", "main"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="pki_command", metavar="ACTION", required=True,
                           parser_class=type(p))
    init = sub.add_parser("init", help="create a swarm's certificate authority in DIR")
    init.add_argument("dir", type=Path, metavar="DIR")
    init.add_argument("--swarm", required=True)
    init.add_argument("--days", type=int, default=pki.CA_DAYS,
                      help=f"validity, days (default {pki.CA_DAYS})")
    issue = sub.add_parser("issue", help="issue a key and certificate for a role")
    issue.add_argument("dir", type=Path, metavar="DIR")
    issue.add_argument("--role", required=True, choices=pki.ROLES)
    who = issue.add_mutually_exclusive_group()
    who.add_argument("--id", type=int, help="agent: its id")
    who.add_argument("--ids", help="agent: several ids, e.g. 0-29 or 1,4,7: one certificate "
                     "each, or with --group one for a process that carries them all")
    issue.add_argument("--group", action="store_true",
                       help="agent: one certificate for all of --ids (one process)")
    issue.add_argument("--host", nargs="+", action="extend", default=[], metavar="HOST",
                       help="router: the IP addresses or DNS names its clients connect to "
                            "(loopback is always named); only a router's names hosts")
    issue.add_argument("--days", type=int, default=pki.LEAF_DAYS,
                       help=f"validity, days (default {pki.LEAF_DAYS})")
    show = sub.add_parser("show", help="list the identities in DIR")
    show.add_argument("dir", type=Path, metavar="DIR")


def main(args: argparse.Namespace) -> int:
    if args.pki_command == "init":
        _check_days(args.days)
        path = pki.init_ca(args.dir, args.swarm, days=args.days)
        print(f"CA of swarm {args.swarm!r}: {path} (keep {args.dir / pki.CA_KEY} on this "
              "host only)")
        return 0
    if args.pki_command == "issue":
        _check_days(args.days)
        swarm = pki.ca_swarm(args.dir)
        if args.role == "agent":
            if args.id is None and args.ids is None:
                raise ConfigError("--id", "an agent certificate needs --id or --ids")
            try:
                ids = (args.id,) if args.id is not None else keys.parse_ids(args.ids)
            except ValueError as err:
                raise ConfigError("--ids", str(err)) from None
            groups: list[tuple[int, ...]] = [ids] if args.group else [(i,) for i in ids]
        else:
            if args.id is not None or args.ids is not None or args.group:
                raise ConfigError("--id", f"only an agent has an id, not a {args.role}")
            groups = [()]
        for group in groups:
            try:
                ident = pki.Identity(swarm, args.role, tuple(sorted(group)))
            except ValueError as err:
                raise ConfigError("--id", str(err)) from None
            creds = pki.issue(args.dir, ident, hosts=args.host, days=args.days)
            print(f"{ident.common_name}: {creds.cert}, {creds.key}")
        return 0
    return _show(args.dir)


def _check_days(days: int) -> None:
    if not 1 <= days <= 36500:
        raise ConfigError("--days", f"must be in 1..36500, got {days}")


def _show(directory: Path) -> int:
    swarm = pki.ca_swarm(directory)
    has_key = (directory / pki.CA_KEY).exists()
    print(f"swarm {swarm!r}: {directory / pki.CA_CERT}"
          f"{' (with its key: can issue)' if has_key else ''}")
    now = _dt.datetime.now(_dt.UTC)
    for cert in sorted(directory.glob("*.crt")):
        if cert.name == pki.CA_CERT:
            continue
        creds = pki.Credentials(directory / pki.CA_CERT, cert, cert.with_suffix(".key"))
        try:
            ident = pki.verify(creds)
        except pki.PkiError as err:
            print(f"  {cert.name}: unusable: {str(err).split(': ', 1)[-1]}")
            continue
        until = pki.not_valid_after(cert)
        left = (until - now).days
        problem = pki.purpose_problem(cert)
        print(f"  {ident.common_name}: {cert.name}, valid until {until:%Y-%m-%d} ({left} days)"
              f"{f'; {problem}' if problem else ''}")
    sys.stdout.flush()
    return 0
