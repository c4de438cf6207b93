"""When an aircraft run is degraded (rdv.deploy.aircraft.degradations), case by case."""

from __future__ import annotations

import pytest

from rdv.comms.messages import Beacon, VehicleStatus
from rdv.deploy.aircraft import (
    AircraftMeasures,
    AircraftTracker,
    DegradationThresholds,
    degradations,
)

pytestmark = pytest.mark.unit

GOOD = AircraftMeasures(1, command_rate_hz=1.0, expected_rate_hz=1.0, max_bridge_lag_s=0.3,
                        ignored=0, lag_p95_s=0.2)


def test_a_clean_run_is_not_degraded() -> None:
    assert degradations([GOOD, AircraftMeasures(2, 0.95, 1.0, max_bridge_lag_s=9.0,
                                                ignored=0, lag_p95_s=1.9)]) == []


@pytest.mark.parametrize("changed, phrase", [
    ({"command_rate_hz": 0.33}, "commands at 33 % of their rate (aircraft 1)"),
    ({"lag_p95_s": 4.2},
     "aircraft 4.2 s behind the world's clock for 5 % of the run (aircraft 1)"),
    ({"failsafe_entries": 12}, "12 failsafe entries"),
    ({"refused": 2}, "2 commands refused"),
    ({"silences": 1}, "1 link silences"),
    ({"ignored": 5}, "5 messages or fields the autopilot ignored"),
    ({"command_rate_hz": None}, "no vehicle status from aircraft [1]"),
])
def test_each_measure_past_its_threshold_degrades_the_run(changed: dict, phrase: str) -> None:
    m = AircraftMeasures(**{**GOOD.__dict__, **changed})
    assert degradations([m]) == [phrase]


def test_the_issue_s_degraded_run_says_all_three() -> None:
    """Set-points at a third of their rate, bridges behind the clock, a dozen failsafes."""
    m = AircraftMeasures(3, command_rate_hz=6.7, expected_rate_hz=20.0, failsafe_entries=12,
                         max_bridge_lag_s=12.0, ignored=0, lag_p95_s=9.0)
    out = degradations([GOOD, m])
    assert out == ["commands at 34 % of their rate (aircraft 3)",
                   "aircraft 9.0 s behind the world's clock for 5 % of the run (aircraft 3)",
                   "12 failsafe entries"]


def test_thresholds_are_configurable() -> None:
    lax = DegradationThresholds(max_bridge_lag_s=10.0, max_failsafe_entries=20)
    m = AircraftMeasures(1, 1.0, 1.0, failsafe_entries=12, lag_p95_s=9.0)
    assert degradations([m], lax) == []


def test_the_tracker_measures_lag_path_and_status() -> None:
    tr = AircraftTracker(frozenset({1}))
    for k in range(3):
        tr.on_beacon(Beacon(src=1, seq=k, t=10.0 + k, kind="fixed_wing",
                            position=(100.0 * k, 0.0, 600.0), velocity=(50.0, 0.0, 0.0),
                            heading=0.0, wall_ns=1), clock_t=10.5 + k)
    tr.on_clock(16.0)                                  # the aircraft's time stopped at 12 s
    tr.on_status(VehicleStatus(src=1, seq=0, t=12.0, interface="reposition", mode="guided",
                               commands_sent=3, command_rate_hz=1.0, expected_rate_hz=1.0,
                               refused=0, failsafe_entries=0, silences=0, final=False))
    (m,) = tr.measures()
    assert m.max_bridge_lag_s == pytest.approx(4.0) and m.command_rate_hz == 1.0
    assert m.lag_p95_s == pytest.approx(4.0)          # 4 ticks: 0.5, 0.5, 0.5, 4.0
    s = tr.summary(DegradationThresholds())
    assert s["aircraft"]["1"]["travelled_m"] == pytest.approx(200.0)
    assert s["degraded"] == [
        "aircraft 4.0 s behind the world's clock for 5 % of the run (aircraft 1)"]
    for k in range(100):                               # then 100 ticks in time
        tr.on_beacon(Beacon(src=1, seq=3 + k, t=16.0 + k, kind="fixed_wing",
                            position=(300.0, 0.0, 600.0), velocity=(50.0, 0.0, 0.0),
                            heading=0.0, wall_ns=1), clock_t=16.1 + k)
    (m,) = tr.measures()
    assert m.max_bridge_lag_s == pytest.approx(4.0) and m.lag_p95_s < 0.5  # one hiccup
    assert tr.summary(DegradationThresholds())["degraded"] == []


def test_a_bridge_behind_the_clock_is_seen_through_its_vehicle_time() -> None:
    """The agent stamps its beacons with the world's clock, so a bridge that falls behind
    it shows in the vehicle time its status carries (t − vehicle_t), not in its beacons;
    an aircraft with a clock of its own (an autopilot) is not judged by it."""
    tr = AircraftTracker(frozenset({1, 2}), own_clocks=frozenset({2}))
    for i in (1, 2):
        tr.on_beacon(Beacon(src=i, seq=0, t=100.0, kind="fixed_wing",
                            position=(0.0, 0.0, 600.0), velocity=(50.0, 0.0, 0.0),
                            heading=0.0, wall_ns=1), clock_t=100.0)
        tr.on_status(VehicleStatus(src=i, seq=0, t=100.0, interface="reposition",
                                   mode="guided", commands_sent=3, command_rate_hz=1.0,
                                   expected_rate_hz=1.0, refused=0, failsafe_entries=0,
                                   silences=0, final=False, vehicle_t=40.0))
    tr.on_clock(100.1)
    lag = {m.agent_id: m.max_bridge_lag_s for m in tr.measures()}
    assert lag[1] == pytest.approx(60.0)                # 60 s behind the world's clock
    assert lag[2] == pytest.approx(0.1)                 # booted 60 s before: no lag
