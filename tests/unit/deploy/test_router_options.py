"""``rdv router``'s listen defaults: TLS on every address when secure; with ``--insecure``
loopback only, unless a non-loopback ``--listen`` is given as well."""

from __future__ import annotations

import argparse

import pytest

from rdv.deploy import router

pytestmark = pytest.mark.unit


def options(*argv: str):
    p = argparse.ArgumentParser()
    router.add_arguments(p)
    return router.options_from_args(p.parse_args(list(argv)))


def test_insecure_listens_on_loopback_unless_told():
    assert options("--insecure").listen == ("tcp/127.0.0.1:7447",)
    assert options("--insecure", "--listen", "tcp/0.0.0.0:9000").listen == ("tcp/0.0.0.0:9000",)
