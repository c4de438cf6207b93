"""What every ``rdv`` command shares: ``--version``, ``-v``/``-q``/``--log-level`` (the
command's default level moved one step per flag), logs on stderr and results on stdout,
``--json -`` for stdout, one-line errors."""

from __future__ import annotations

import json
import logging
import subprocess
import sys
from importlib.metadata import version

import pytest

from rdv.cli import COMMANDS, LEVELS, build_parser, main, resolve_level

pytestmark = pytest.mark.unit

# A valid command line for each subcommand, to parse (nothing runs).
ARGV = {
    "sim": ["sim"], "paper": ["paper"], "scenario": ["scenario", "check", "ten"],
    "uav-bridge": ["uav-bridge", "--swarm", "s", "--id", "1", "--mavlink",
                   "udpout:127.0.0.1:14550"],
    "agent": ["agent", "--swarm", "s", "--id", "0"],
    "world": ["world", "--swarm", "s", "--scenario", "ten"],
    "up": ["up", "ten"], "netem": ["netem", "--swarm", "s"],
    "status": ["status", "--swarm", "s"], "monitor": ["monitor", "--swarm", "s"],
    "router": ["router"], "pki": ["pki", "show", "dir"],
}
JSON_COMMANDS = ("sim", "up", "status")     # the commands with a --json result


def test_version_is_the_installed_distributions(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out == f"rdv {version('nn-rendezvous')}\n"


def test_python_dash_m_rdv_is_the_same_command():
    p = subprocess.run([sys.executable, "-m", "rdv", "--version"], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0 and p.stdout == f"rdv {version('nn-rendezvous')}\n"


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_command_takes_v_q_and_log_level(command):
    assert set(ARGV) == set(COMMANDS)
    argv = ARGV[command]
    parse = build_parser(command).parse_args
    default = parse(argv)._default_level
    for flags, moved in ((["-v"], -1), (["-vv"], -2), (["-q"], 1), (["-q", "-q"], 2)):
        a = parse([*argv, *flags])
        k = min(max(LEVELS.index(default) + moved, 0), len(LEVELS) - 1)
        assert resolve_level(a._default_level, a.verbose, a.quiet, a.log_level) == LEVELS[k]
    a = parse([*argv, "--log-level", "debug", "-q"])
    assert resolve_level(a._default_level, a.verbose, a.quiet, a.log_level) == "DEBUG"
    # -v/-q may come before the subcommand's own arguments too (rdv pki -v show DIR).
    a = parse([argv[0], "-v", *argv[1:]])
    assert a.verbose == 1


@pytest.mark.parametrize("command", JSON_COMMANDS)
def test_json_dash_means_stdout_on_every_command_with_a_json_result(command):
    a = build_parser(command).parse_args([*ARGV[command], "--json", "-"])
    assert a.json == "-"


def test_logging_goes_to_stderr_at_the_resolved_level(capsys):
    from rdv.cli import configure_logging

    configure_logging("INFO")
    logging.getLogger("rdv.test").info("hello")
    logging.getLogger("rdv.test").debug("hidden")
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err == "INFO rdv.test: hello\n"


def test_sim_results_on_stdout_progress_and_warnings_on_stderr_and_q_silences_them(capsys):
    assert main(["sim", "--agents", "12", "--L", "20"]) == 0
    cap = capsys.readouterr()
    assert cap.out.startswith("12 agents in 2-D") and "warning: L = 20 ≥ N = 12" in cap.out
    assert "rdv sim: warning: L = 20 ≥ N = 12" in cap.err
    assert main(["sim", "--agents", "12", "--L", "20", "-q"]) == 0
    cap = capsys.readouterr()
    assert cap.err == "" and cap.out.startswith("12 agents in 2-D")


def test_sim_json_dash_is_the_json_alone_on_stdout(capsys):
    assert main(["sim", "--agents", "12", "--json", "-", "--no-progress"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert doc["n_agents"] == 12 and doc["converged"] is True and doc["warnings"] == []
    assert cap.err.startswith("12 agents in 2-D")      # the human summary, on stderr


def test_errors_are_one_line_and_status_2(capsys):
    assert main(["sim", "--agents", "1"]) == 2
    err = capsys.readouterr().err
    assert err == "rdv sim: error: --agents: must be ≥ 2, got 1\n"
    with pytest.raises(SystemExit) as e:
        main(["sim", "--agents", "many"])
    assert e.value.code == 2
    assert len(capsys.readouterr().err.splitlines()) == 1
