"""Every error of a scenario file at once, ``rdv scenario check`` and the JSON Schema
(rendered from the loader's own tables, committed as docs/scenario.schema.json)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import jsonschema
import pytest

from rdv.cli import main as rdv
from rdv.scenario import shipped_scenarios
from rdv.scenario.loader import ConfigErrors, load_scenario, scenario_schema

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parents[3]
COMMITTED = REPO / "docs" / "scenario.schema.json"

BAD = """
dim = 5
[world]
dt = 0
sped = 1
[convergence]
delta = -1
[[agents]]
id = 0
[[agents]]
id = 1
position = [1.0, "x"]
eps = -1
"""
BAD_FIELDS = ["dim", "world.sped", "world.dt", "convergence.delta", "agents[0].position",
              "agents[1].position", "agents[1].eps"]


def test_every_error_is_reported_once_naming_the_file_and_the_field(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(BAD)
    with pytest.raises(ConfigErrors) as info:
        load_scenario(p)
    assert [e.field for e in info.value.errors] == BAD_FIELDS
    lines = str(info.value).splitlines()
    assert len(lines) == len(BAD_FIELDS)
    assert all(line.startswith(f"{p}: {f}: ") for line, f in zip(lines, BAD_FIELDS,
                                                                  strict=True))


def test_a_bad_default_is_said_once_not_once_per_agent(tmp_path):
    p = tmp_path / "d.toml"
    p.write_text("[agent_defaults]\nL = 2\ngains = [1.0, 0.5, 0.2]\n"
                 "[random_agents]\ncount = 20\n")
    with pytest.raises(Exception) as info:
        load_scenario(p)
    assert str(info.value).count("gains") == 1, str(info.value)


def test_scenario_check_exits_0_on_good_files_and_2_with_every_error(tmp_path, capsys):
    assert rdv(["scenario", "check", "ten", "lossy"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2 and all(line.endswith("agents, 2-D)") for line in out)
    p = tmp_path / "bad.toml"
    p.write_text(BAD)
    assert rdv(["scenario", "check", str(p), "ten", str(tmp_path / "none.toml")]) == 2
    cap = capsys.readouterr()
    err = cap.err.splitlines()
    assert len(err) == len(BAD_FIELDS) + 1
    for line, field in zip(err, BAD_FIELDS, strict=False):
        assert line.startswith(f"rdv scenario: error: {p}: {field}: ")
    assert "none.toml" in err[-1] and "Traceback" not in cap.err
    assert "ten.toml: ok" in cap.out
    assert rdv(["scenario", "check", "-q", "ten"]) == 0
    assert capsys.readouterr().out == ""


def test_the_committed_schema_is_the_generated_one(capsys):
    assert rdv(["scenario", "schema"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == scenario_schema()
    assert json.loads(COMMITTED.read_text()) == printed, \
        "docs/scenario.schema.json is stale: rdv scenario schema > docs/scenario.schema.json"


def test_the_schema_accepts_the_shipped_scenarios_and_refuses_what_the_loader_refuses():
    schema = scenario_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    for path in shipped_scenarios():
        doc = tomllib.loads(path.read_text())
        assert not list(validator.iter_errors(doc)), path
    bad = tomllib.loads(BAD)
    found = {"/".join(map(str, e.absolute_path)) for e in validator.iter_errors(bad)}
    # A vector's length is dim (the loader's check); the rest the schema says too.
    assert {"dim", "world", "world/dt", "convergence/delta", "agents/0",
            "agents/1/position/1", "agents/1/eps"} <= found, found


def test_L_at_least_N_in_a_scenario_is_a_warning(tmp_path):
    p = tmp_path / "l.toml"
    p.write_text("[agent_defaults]\nL = 5\n[random_agents]\ncount = 4\n")
    scn = load_scenario(p)
    assert any("L ≥ N = 4" in w and "in effect 3" in w for w in scn.warnings), scn.warnings
    assert not any("L ≥" in w for w in load_scenario("ten").warnings)
