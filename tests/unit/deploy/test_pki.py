"""``rdv pki``: init, issue and show, and one-line errors with exit 2."""

from __future__ import annotations

import pytest
from pki_support import legacy_certificate

from rdv.cli import main as rdv
from rdv.comms import pki

pytestmark = pytest.mark.unit


def test_init_issue_show(tmp_path, capsys):
    d = tmp_path / "pki"
    assert rdv(["pki", "init", str(d), "--swarm", "field1"]) == 0
    assert rdv(["pki", "issue", str(d), "--role", "agent", "--ids", "0-2"]) == 0
    assert rdv(["pki", "issue", str(d), "--role", "router", "--host", "10.0.0.1"]) == 0
    assert rdv(["pki", "issue", str(d), "--role", "operator"]) == 0
    for ident in (pki.Identity.agent("field1", 2), pki.Identity("field1", "router"),
                  pki.Identity("field1", "operator")):
        pki.load_credentials(d, ident)
    capsys.readouterr()
    assert rdv(["pki", "show", str(d)]) == 0
    out = capsys.readouterr().out
    assert "swarm 'field1'" in out and "can issue" in out
    assert out.count("valid until") == 5
    assert "server certificate" not in out


def test_show_names_a_certificate_that_could_serve_a_fake_hub(tmp_path, capsys):
    d = tmp_path / "pki"
    pki.init_ca(d, "field1")
    legacy_certificate(d, "rdv/field1/agent/4", "agent-4")
    assert rdv(["pki", "show", str(d)]) == 0
    out = capsys.readouterr().out
    assert "rdv/field1/agent/4: agent-4.crt" in out and "could serve a fake hub" in out


def test_only_a_router_names_hosts(tmp_path, capsys):
    d = tmp_path / "pki"
    pki.init_ca(d, "field1")
    assert rdv(["pki", "issue", str(d), "--role", "agent", "--ids", "0-2", "--host",
                "10.0.0.1"]) == 2
    assert "--host: only the router's certificate names hosts" in capsys.readouterr().err
    assert sorted(p.name for p in d.iterdir()) == ["ca.crt", "ca.key"]


@pytest.mark.parametrize(("argv", "message"), [
    (["issue", "{d}", "--role", "world", "--id", "3"], "only an agent has an id"),
    (["issue", "{d}", "--role", "agent"], "needs --id or --ids"),
    (["issue", "{d}", "--role", "agent", "--ids", "3-1"], "--ids"),
    (["issue", "{d}/none", "--role", "world"], "ca.crt: no such file"),
    (["init", "{d}", "--swarm", "s"], "exists already"),
    (["init", "{d}/x", "--swarm", "a/b"], "swarm name"),
    (["issue", "{d}", "--role", "pilot"], "invalid choice"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, message):
    d = tmp_path / "pki"
    pki.init_ca(d, "s")
    argv = [a.format(d=d) for a in argv]
    try:
        code = rdv(["pki", *argv])
    except SystemExit as exit_:      # argparse's own errors
        code = exit_.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err

