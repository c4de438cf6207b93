"""The vehicle's clock from TIMESYNC (rdv.mavlink.timesync): requests, answers, the map
from the vehicle's time since boot to the companion's wall clock, a reboot."""

from __future__ import annotations

import pytest

from rdv.mavlink.timesync import MAX_AGE_S, VehicleClock

pytestmark = pytest.mark.unit


def answer(clock: VehicleClock, ts1: int, vehicle_s: float, wall_s: float) -> bool:
    return clock.on_timesync(int(vehicle_s * 1e9), ts1, wall_s)


def exchange(clock: VehicleClock, wall_s: float, boot_wall_s: float, rate: float = 1.0,
             rtt_s: float = 0.01) -> None:
    """One request at wall_s, answered rtt_s later by a vehicle booted at boot_wall_s whose
    clock runs ``rate`` times the wall's."""
    ts1 = clock.request(wall_s)
    assert ts1 is not None
    mid = wall_s + rtt_s / 2
    assert answer(clock, ts1, (mid - boot_wall_s) * rate, wall_s + rtt_s)


def test_requests_come_fast_at_first_then_every_two_seconds():
    c = VehicleClock()
    assert c.request(100.0) is not None and c.request(100.1) is None
    assert c.request(100.5) is not None
    for k in range(3):
        exchange(c, 101.0 + k, boot_wall_s=40.0)
    assert c.request(103.6) is not None          # scheduled while there were 2 samples
    assert c.request(105.5) is None and c.request(105.7) is not None


def test_a_fix_is_placed_at_the_wall_time_it_was_taken():
    c = VehicleClock()
    assert c.wall_of(12.0, now_wall_s=500.0) == 500.0      # no sample: age 0
    for k in range(4):
        exchange(c, 300.0 + 2 * k, boot_wall_s=200.0)       # booted 200 s (wall) ago
    assert c.rate == pytest.approx(1.0)
    # A fix stamped 105.0 s after boot was taken at wall 305.0, received at 305.3.
    assert c.wall_of(105.0, now_wall_s=305.3) == pytest.approx(305.0, abs=1e-6)
    assert c.vehicle_now(310.0) == pytest.approx(110.0, abs=1e-6)
    # Never after it arrived (a stamp ahead of the map: the age is 0, not negative), nor
    # more than MAX_AGE_S before (a map gone wrong moves no stamp far).
    assert c.wall_of(200.0, now_wall_s=306.0) == 306.0
    assert c.wall_of(10.0, now_wall_s=306.0) == 306.0 - MAX_AGE_S


def test_a_sped_up_vehicle_clock_is_followed_at_its_rate():
    c = VehicleClock()
    for k in range(5):
        exchange(c, 50.0 + 2.0 * k, boot_wall_s=45.0, rate=5.0)     # SITL --speedup 5
    assert c.rate == pytest.approx(5.0, rel=1e-6)
    # 5 s of vehicle time is 1 s of wall time: a fix at 80.0 was taken at wall 61.0.
    assert c.wall_of(80.0, now_wall_s=61.5) == pytest.approx(61.0, abs=1e-6)


def test_only_answers_to_our_own_requests_count():
    c = VehicleClock()
    ts1 = c.request(10.0)
    assert not c.on_timesync(0, 12345, 10.01)               # the vehicle's own request
    assert not c.on_timesync(5_000_000_000, ts1 + 1, 10.01)  # not ours
    assert not answer(c, ts1, 5.0, 9.0)                      # before it was sent
    assert not c.synced
    assert answer(c, ts1, 5.0, 10.02) and c.synced
    assert not answer(c, ts1, 5.0, 10.03)                    # answered once only
    late = c.request(20.0)
    assert not answer(c, late, 15.0, 21.5)                   # a 1.5 s round trip: too vague
    assert len(c.samples) == 1


def test_a_reboot_starts_the_map_over():
    c = VehicleClock()
    for k in range(3):
        exchange(c, 100.0 + k, boot_wall_s=0.0)
    assert c.samples[-1].vehicle_s == pytest.approx(102.005)
    exchange(c, 110.0, boot_wall_s=109.0)                     # its clock back to ~1 s
    assert c.resets == 1 and len(c.samples) == 1
    assert c.wall_of(1.0, now_wall_s=111.0) == pytest.approx(110.0, abs=1e-2)
