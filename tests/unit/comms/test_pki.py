"""The swarm PKI: identities, CA and leaf certificates, file modes, and the checks that name
the file at fault."""

from __future__ import annotations

import os

import pytest
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID
from pki_support import legacy_certificate

from rdv.comms import pki
from rdv.comms.config import ConfigError
from rdv.comms.pki import Credentials, Identity, PkiError

pytestmark = pytest.mark.unit


@pytest.fixture
def ca_dir(tmp_path):
    d = tmp_path / "pki"
    pki.init_ca(d, "s1")
    return d


def test_common_names_round_trip_and_name_the_role():
    for ident in (Identity.agent("s1", 3), Identity("s1", "world"),
                  Identity("s1", "operator"), Identity("s1", "monitor"),
                  Identity("s1", "router")):
        assert Identity.from_common_name(ident.common_name) == ident
    assert Identity.agent("s1", 3).common_name == "rdv/s1/agent/3"
    assert Identity("s1", "world").file_stem == "world"
    assert Identity.agent("s1", 12).file_stem == "agent-12"


def test_a_group_identity_names_its_ids_compactly():
    ident = Identity.agent("s1", 7, 5, 6, 9)
    assert ident.common_name == "rdv/s1/agent/5-7,9"
    assert Identity.from_common_name("rdv/s1/agent/5-7,9") == ident


@pytest.mark.parametrize("args", [("s1", "agent"), ("s1", "world", (2,)), ("s1", "pilot"),
                                  ("a/b", "world"), ("s1", "agent", (-1,)),
                                  ("s1", "agent", (3, 2)), ("s1", "agent", (2, 2))])
def test_bad_identities_are_refused(args):
    with pytest.raises(ValueError):
        Identity(*args)


@pytest.mark.parametrize("cn", ["rdv/s1/agent", "rdv/s1/agent/x", "rdv/s1/pilot", "x/s1/world",
                                "rdv/s1/world/3/4", "", "rdv/s1/world/3", "rdv/s1/agent/3,1",
                                "rdv/s1/agent/1,2", "rdv/s1/agent/03"])
def test_foreign_common_names_are_refused(cn):
    with pytest.raises(ValueError):
        Identity.from_common_name(cn)


def _usages_and_hosts(cert_path):
    cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    eku = set(cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value)
    try:
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return eku, None
    return eku, ({str(ip) for ip in san.get_values_for_type(x509.IPAddress)}
                 | set(san.get_values_for_type(x509.DNSName)))


def test_a_ca_and_a_leaf_check_out_with_private_modes(ca_dir):
    assert pki.ca_swarm(ca_dir) == "s1"
    assert ca_dir.stat().st_mode & 0o777 == 0o700
    assert (ca_dir / pki.CA_KEY).stat().st_mode & 0o777 == 0o600
    creds = pki.issue(ca_dir, Identity.agent("s1", 3))
    assert creds.key.stat().st_mode & 0o777 == 0o600
    assert pki.verify(creds) == Identity.agent("s1", 3)
    cert = x509.load_pem_x509_certificate(creds.cert.read_bytes())
    assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca


def test_only_the_router_certificate_is_a_server_certificate_naming_hosts(ca_dir):
    router = pki.issue(ca_dir, Identity("s1", "router"), hosts=["10.0.0.7", "field.local"])
    eku, hosts = _usages_and_hosts(router.cert)
    assert eku == {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH}
    assert hosts == {"127.0.0.1", "::1", "localhost", "10.0.0.7", "field.local"}
    assert pki.purpose_problem(router.cert) is None
    for ident in (Identity.agent("s1", 3), Identity.agent("s1", 4, 5), Identity("s1", "world"),
                  Identity("s1", "operator"), Identity("s1", "monitor")):
        creds = pki.issue(ca_dir, ident)
        assert _usages_and_hosts(creds.cert) == ({ExtendedKeyUsageOID.CLIENT_AUTH}, None)
        assert pki.purpose_problem(creds.cert) is None


def test_a_client_certificate_names_no_host(ca_dir):
    with pytest.raises(ConfigError, match="--host: only the router's certificate names hosts"):
        pki.issue(ca_dir, Identity.agent("s1", 3), hosts=["10.0.0.7"])
    assert not (ca_dir / "agent-3.crt").exists() and not (ca_dir / "agent-3.key").exists()


def test_a_certificate_of_an_older_rdv_is_named_as_a_server_it_should_not_be(ca_dir):
    """Before certificates said what they were for, every role's carried serverAuth and the
    loopback names: such an agent certificate could serve a fake hub."""
    legacy = legacy_certificate(ca_dir, "rdv/s1/agent/4", "agent-4")
    assert "could serve a fake hub" in pki.purpose_problem(legacy)
    assert pki.verify(Credentials(ca_dir / pki.CA_CERT, legacy, legacy.with_suffix(".key")))


def test_load_credentials_insists_on_the_identity(ca_dir):
    pki.issue(ca_dir, Identity.agent("s1", 3))
    assert pki.load_credentials(ca_dir, Identity.agent("s1", 3)).cert.name == "agent-3.crt"
    os.rename(ca_dir / "agent-3.crt", ca_dir / "agent-4.crt")
    os.rename(ca_dir / "agent-3.key", ca_dir / "agent-4.key")
    with pytest.raises(PkiError, match=r"agent-4\.crt: is rdv/s1/agent/3, not rdv/s1/agent/4"):
        pki.load_credentials(ca_dir, Identity.agent("s1", 4))


def test_another_cas_certificate_is_refused_naming_the_file(ca_dir, tmp_path):
    other = tmp_path / "other"
    pki.init_ca(other, "s1")
    creds = pki.issue(other, Identity("s1", "world"))
    with pytest.raises(PkiError, match=r"world\.crt: not signed by the CA"):
        pki.verify(Credentials(ca=ca_dir / pki.CA_CERT, cert=creds.cert, key=creds.key))


def test_a_key_that_others_can_read_is_refused(ca_dir):
    creds = pki.issue(ca_dir, Identity("s1", "monitor"))
    os.chmod(creds.key, 0o644)
    with pytest.raises(PkiError, match="readable by others"):
        pki.verify(creds)


def test_a_key_of_another_certificate_is_refused(ca_dir):
    a = pki.issue(ca_dir, Identity.agent("s1", 1))
    b = pki.issue(ca_dir, Identity.agent("s1", 2))
    with pytest.raises(PkiError, match="is not the key of"):
        pki.verify(Credentials(ca=a.ca, cert=a.cert, key=b.key))


def test_missing_and_garbage_files_are_one_line_errors(ca_dir):
    with pytest.raises(PkiError, match=r"agent-9\.crt: no such file"):
        pki.load_credentials(ca_dir, Identity.agent("s1", 9))
    (ca_dir / "junk.crt").write_text("not a certificate")
    with pytest.raises(PkiError, match=r"junk\.crt: is not a PEM certificate"):
        pki.verify(Credentials(ca=ca_dir / pki.CA_CERT, cert=ca_dir / "junk.crt",
                    key=ca_dir / pki.CA_KEY))


def test_nothing_is_overwritten(ca_dir):
    with pytest.raises(PkiError, match="exists already"):
        pki.init_ca(ca_dir, "s1")
    pki.issue(ca_dir, Identity("s1", "world"))
    with pytest.raises(PkiError, match="exists already"):
        pki.issue(ca_dir, Identity("s1", "world"))


def test_a_ca_issues_only_for_its_swarm(ca_dir):
    with pytest.raises(PkiError, match="CA of swarm 's1', not 's2'"):
        pki.issue(ca_dir, Identity("s2", "world"))


def test_private_dir_refuses_a_non_directory(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises((PkiError, FileExistsError)):
        pki.private_dir(f)


def test_private_dir_tightens_a_loose_own_directory(tmp_path):
    d = tmp_path / "loose"
    d.mkdir(mode=0o755)
    os.chmod(d, 0o755)
    pki.private_dir(d)
    assert d.stat().st_mode & 0o777 == 0o700


def test_a_process_checks_its_files_without_cryptography(ca_dir):
    """credentials_in (what every process runs) finds the files by the identity's name and
    checks them lightly; the cryptographic checks are the tools' (pki.verify)."""
    import subprocess
    import sys

    from rdv.comms.identity import credentials_in

    creds = pki.issue(ca_dir, Identity("s1", "world"))
    assert credentials_in(ca_dir, Identity("s1", "world")) == creds
    os.chmod(creds.key, 0o640)
    with pytest.raises(PkiError, match="readable by others"):
        credentials_in(ca_dir, Identity("s1", "world"))
    os.chmod(creds.key, 0o600)
    creds.cert.write_text("garbage")
    with pytest.raises(PkiError, match=r"world\.crt: is not a PEM certificate"):
        credentials_in(ca_dir, Identity("s1", "world"))
    code = ("import sys, rdv.comms.session, rdv.agent.node, rdv.world.node; "
            "sys.exit('cryptography' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0
