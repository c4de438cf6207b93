"""The reasons a Zenoh router's log gives for refused TLS handshakes (lines as eclipse-zenoh
1.10 wrote them here, colours and all), and the counter rdv up keeps of them."""

from __future__ import annotations

import pytest

from rdv.comms.session import tls_refusal
from rdv.deploy.router import TlsRefusals

pytestmark = pytest.mark.unit

_W = ("[router] \x1b[2m2026-12-17T21:23:02.608859Z\x1b[0m \x1b[33m WARN\x1b[0m acc-0 "
      "ThreadId(05) \x1b[2mzenoh_link_tls::unicast\x1b[0m\x1b[2m:\x1b[0m ")


@pytest.mark.parametrize(("said", "reason"), [
    ("received corrupt message of type InvalidContentType. Hint: increase the system open "
     "file limit.", "not_tls"),
    ("peer sent no certificates. Hint: increase the system open file limit.",
     "no_certificate"),
    ("invalid peer certificate: BadSignature. Hint: ...", "foreign_certificate"),
    ("invalid peer certificate: UnknownIssuer", "foreign_certificate"),
    ("received fatal alert: DecryptError. Hint: ...", "router_certificate_refused"),
    ("something new the TLS link warns about", "tls_failure"),
])
def test_each_refusal_has_its_reason(said: str, reason: str) -> None:
    assert tls_refusal(_W + said) == reason


@pytest.mark.parametrize("line", [
    "[router] INFO rdv.router: router up (swarm 'zt', mutual TLS and access control)",
    "[router] 2026-12-17T21:23:02Z DEBUG acc-0 zenoh_link_tls::unicast: admitted rdv/zt/world",
    "[agent 3] WARN zenoh_transport: peer sent no certificates",     # not the TLS link
    "",
])
def test_other_lines_are_not_refusals(line: str) -> None:
    assert tls_refusal(line) is None


def test_the_counter_forwards_every_line_and_counts_refusals() -> None:
    seen: list[str] = []
    counter = TlsRefusals(seen.append)
    lines = [_W + "peer sent no certificates.", "[router] router ready",
             _W + "peer sent no certificates.", _W + "invalid peer certificate: BadSignature"]
    for line in lines:
        counter(line)
    assert seen == lines
    assert counter.counts() == {"no_certificate": 2, "foreign_certificate": 1}
