"""The emulator against ArduPlane 4.6.2, and the real one against its recording: one probe
sequence (``probe.py``), one recorded table (``tests/data/sitl/arduplane-4.6.2.json``,
made by ``probe.py --sitl DIR --out FILE``), compared answer by answer.

* ``test_emulator_answers_as_arduplane_4_6_2``: a real ``rdv uav-bridge`` (JSBSim J3Cub,
  the SITL plane's speeds, started on the ground) through the probe, in every run of the
  suite;
* ``test_sitl_arduplane_answers_as_recorded``: the real ArduPlane 4.6.2 SITL through the
  same probe, where it is found, so that a change on either side shows.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from parity.plane import PlaneOptions, arduplane_sequence
from parity.probe import Probe, ProbeLink, compare, load
from sitl_support import Sitl, requires_sitl
from uav_support import bridge, free_udp_port

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(900)]

RECORDING = Path(__file__).resolve().parents[2] / "data" / "sitl" / "arduplane-4.6.2.json"


def _run(url: str, alive) -> dict:
    link = ProbeLink(url, alive=alive)
    try:
        link.connect()
        return Probe(arduplane_sequence(PlaneOptions()),
                     progress=lambda s: print(f"probe: {s}", file=sys.stderr)).run(link)
    finally:
        link.close()


def test_emulator_answers_as_arduplane_4_6_2(tmp_path: Path) -> None:
    port = free_udp_port()
    with bridge(tmp_path, "--mavlink", f"udpin:127.0.0.1:{port}", "--start", "ground",
                "--lat", "47.397742", "--lon", "8.545594", "--alt-m", "488",
                "--heading-deg", "90", "--speed", "5", "--aircraft", "J3Cub",
                "--airspeed-mps", "23", sysid=1, swarm="parity") as b:
        got = _run(f"udpout:127.0.0.1:{port}", b.alive)
        assert b.alive(), b.stop()[1][-2000:]
    diff = compare(load(RECORDING), got)
    assert not diff, "\n".join(diff)


@requires_sitl
def test_sitl_arduplane_answers_as_recorded(tmp_path: Path) -> None:
    with Sitl(tmp_path / "sitl", speedup=5) as s:
        got = _run(s.url(0), lambda: s.proc is not None and s.proc.poll() is None)
    diff = compare(load(RECORDING), got)
    assert not diff, "\n".join(diff)
