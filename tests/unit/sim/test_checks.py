"""Settings that make a run meaningless, and runs that diverged or stalled, are said in
one sentence each: on the result, in its summary (the JSON) and as a SettingsWarning."""

from __future__ import annotations

import warnings

import pytest

import rdv
from rdv.comms.config import ConfigError, SettingsWarning
from rdv.sim.checks import STEP_LIMITS, check_memory, settings_warnings
from rdv.sim.core import SimConfig

pytestmark = pytest.mark.unit


def test_L_at_least_N_is_said():
    (text,) = settings_warnings(SimConfig(n_agents=10, L=10), 10)
    assert text.startswith("L = 10 ≥ N = 10") and "in effect 9" in text
    assert settings_warnings(SimConfig(n_agents=10, L=9), 10) == ()


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_a_step_beyond_the_stability_disc_is_said(integrator):
    limit = STEP_LIMITS[integrator]
    ok = SimConfig(dt_s=0.99 * limit / 2.0, gain=1.0, L=2, integrator=integrator)
    bad = SimConfig(dt_s=1.01 * limit / 2.0, gain=1.0, L=2, integrator=integrator)
    assert settings_warnings(ok, 50) == ()
    (text,) = settings_warnings(bad, 50)
    assert "overshoots and can diverge" in text and f"{limit / 2.0:.3g} s" in text


def test_a_diverged_run_says_so_in_the_result_the_summary_and_a_warning():
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        r = rdv.simulate(n_agents=10, dt_s=5.0, max_steps=200)
    assert r.diverged and not r.converged and not r.stalled
    s = r.summary()
    assert s["diverged"] is True
    assert any("diverged" in w for w in s["warnings"]), s["warnings"]
    assert any("overshoots" in w for w in s["warnings"]), s["warnings"]
    assert [str(w.message) for w in said if w.category is SettingsWarning] == s["warnings"]


def test_a_sound_run_has_no_warnings():
    r = rdv.simulate(n_agents=20, seed=1)
    assert r.converged and r.warnings == () and r.summary()["warnings"] == []


def test_too_many_agents_for_the_memory_is_a_config_error_before_allocating():
    with pytest.raises(ConfigError) as e:
        check_memory(SimConfig(), 10**9, 2, "agents")
    assert e.value.field == "agents" and "GiB" in str(e.value)
