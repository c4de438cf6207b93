"""SI ↔ MAVLink scalings and attitude conversions (rdv.mavlink.wire)."""

from __future__ import annotations

import math

import pytest

from rdv.mavlink import wire

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("roll, pitch, yaw", [
    (0.0, 0.0, 0.0), (0.5, -0.2, 1.0), (-0.78, 0.26, -3.0), (0.1, 1.2, 2.5), (3.0, 0.0, -0.1)])
def test_quaternion_round_trip(roll: float, pitch: float, yaw: float) -> None:
    q = wire.quaternion_from_euler(roll, pitch, yaw)
    assert math.fsum(c * c for c in q) == pytest.approx(1.0)
    assert wire.euler_from_quaternion(*q) == pytest.approx((roll, pitch, yaw), abs=1e-12)


def test_quaternion_conventions() -> None:
    # 90° right roll: rotation about body x.
    w, x, y, z = wire.quaternion_from_euler(math.pi / 2, 0.0, 0.0)
    assert (w, x, y, z) == pytest.approx((math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0))
    # A non-unit quaternion is normalised.
    assert wire.euler_from_quaternion(2.0, 0.0, 0.0, 0.0) == pytest.approx((0.0, 0.0, 0.0))


@pytest.mark.parametrize("q", [(0.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0),
                               (math.inf, 0.0, 0.0, 0.0)])
def test_bad_quaternion_raises(q: tuple[float, float, float, float]) -> None:
    with pytest.raises(ValueError):
        wire.euler_from_quaternion(*q)


def test_scaled_integers() -> None:
    lat = math.radians(47.3977419)
    assert wire.deg_e7(lat) == 473977419
    assert wire.from_deg_e7(wire.deg_e7(lat)) == pytest.approx(lat, abs=1e-9)
    assert wire.mm_int32(488.0123) == 488012
    assert wire.cm_s_int16(12.345) == 1234 or wire.cm_s_int16(12.345) == 1235
    assert wire.cm_s_int16(1000.0) == wire.INT16_MAX
    assert wire.cm_s_int16(-1000.0) == -wire.INT16_MAX
    assert wire.cm_s_int16(math.nan) == 0


def test_headings_wrap() -> None:
    assert wire.cdeg_heading(0.0) == 0
    assert wire.cdeg_heading(-math.pi / 2) == 27000
    assert wire.cdeg_heading(math.radians(359.999)) == 0
    assert wire.cdeg_heading(math.radians(720.5)) == 50
    assert wire.heading_deg_int(-0.001) == 0
    assert wire.heading_deg_int(math.radians(-90)) == 270
