"""rdv/monitor/swarm_view.py: the monitor's pure part (frames, attitude, edges, events)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdv.comms.impairment import ImpairmentConfig
from rdv.comms.messages import AgentStatus, Beacon, Command, Links, Rejections
from rdv.monitor import swarm_view as sv

pytestmark = pytest.mark.unit


def beacon(src, t=1.0, pos=(0.0, 0.0), vel=(0.0, 0.0), kind="single_integrator", heading=None,
           seq=None):
    return Beacon(src=src, seq=int(t * 10) if seq is None else seq, t=t, kind=kind,
                  position=tuple(pos), velocity=tuple(vel), heading=heading, wall_ns=123)


def status(src, t=1.0, seq=0, table=(1,), expired=0, rejected=0, sent=10, received=10,
           final=False, impairment=None, missed_odometry=0):
    return AgentStatus(src=src, seq=seq, t=t, kind="single_integrator", sent=sent,
                       received=received, dropped_loss=1, dropped_range=2, rejected=rejected,
                       outdated=0, expired=expired, missed_beacons=0,
                       missed_odometry=missed_odometry, table=tuple(table),
                       neighbours=tuple(table),
                       latency_p50_ms=None, latency_p99_ms=None,
                       impairment=impairment or ImpairmentConfig(), netem_nonce=0, final=final,
                       rejections=Rejections(), stale_s=2.0, rate_hz=10.0)


def rot(q, v):
    """Rotate v (3,) by the xyzw quaternion q."""
    x, y, z, w = q
    u = np.array([x, y, z])
    v = np.asarray(v, dtype=float)
    return 2 * u.dot(v) * u + (w * w - u.dot(u)) * v + 2 * w * np.cross(u, v)


def test_kind_colors_are_fixed_for_known_kinds_and_stable_for_unknown():
    assert sv.kind_color("car") == (46, 184, 92)
    assert sv.kind_color("hovercraft") == sv.kind_color("hovercraft")
    assert sv.kind_color("hovercraft") in sv._PALETTE


def test_pad_positions():
    p = sv.pad_positions(np.array([[1.0], [2.0]]), 3)
    assert p.tolist() == [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]
    assert sv.pad_positions(np.array([[1.0, 2.0, 3.0]]), 2).tolist() == [[1.0, 2.0]]
    with pytest.raises(ValueError):
        sv.pad_positions(np.zeros(3), 2)


def test_attitude_heading_pitch_and_bank_by_hand():
    q = sv.attitude_quaternions(np.array([0.0, math.pi / 2, 0.0, 0.0]),
                                np.array([0.0, 0.0, math.pi / 6, 0.0]),
                                np.array([0.0, 0.0, 0.0, math.pi / 6]))
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0)
    np.testing.assert_allclose(q[0], [0, 0, 0, 1], atol=1e-12)
    # heading 90°: nose (body x) points north (+y)
    np.testing.assert_allclose(rot(q[1], [1, 0, 0]), [0, 1, 0], atol=1e-12)
    # pitch 30° nose up: x → (cos 30°, 0, sin 30°)
    np.testing.assert_allclose(rot(q[2], [1, 0, 0]), [math.sqrt(3) / 2, 0, 0.5], atol=1e-12)
    # bank 30° (a left turn, eq. 58's sign): the left wing (body y) goes down
    np.testing.assert_allclose(rot(q[3], [0, 1, 0]), [0, math.sqrt(3) / 2, -0.5], atol=1e-12)


def test_pitch_from_velocity():
    np.testing.assert_allclose(sv.pitch_from_velocity(np.array([[3.0, 4.0, 5.0]])),
                               [math.pi / 4])


def test_command_vector_per_kind():
    np.testing.assert_allclose(sv.command_vector("single_integrator", (1.0, 2.0), 2, None,
                                                 (0, 0)), [1.0, 2.0])
    assert sv.command_vector("single_integrator", (1.0,), 2, None, (0, 0)) is None
    # car heading 0, steering 90°, speed 5: the arrow points north, 5 long
    np.testing.assert_allclose(sv.command_vector("car", (1.0, math.pi / 2), 2, 0.0, (3.0, 4.0)),
                               [0.0, 5.0], atol=1e-12)
    assert sv.command_vector("pointmass_aircraft", (1.0, 2.0, 0.1), 3, 0.0, (1, 0, 0)) is None


def test_edge_rows_skip_unknown_and_self():
    e = sv.edge_rows([5, 7, 9], [(7, 42), (5, 9, 7), ()])
    assert e.tolist() == [[0, 1], [1, 0], [1, 2]]
    assert sv.edge_rows([], []).shape == (0, 2)


def test_decimate():
    assert sv.decimate(0, 5).tolist() == []
    assert sv.decimate(3, 5).tolist() == [0, 1, 2]
    assert sv.decimate(11, 3).tolist() == [0, 5, 10]
    assert sv.decimate(11, 1).tolist() == [10]


def test_impairment_ranges():
    cs = [ImpairmentConfig(loss=0.1, delay_s=0.2), ImpairmentConfig(loss=0.3, range_m=50.0)]
    r = sv.impairment_ranges(cs)
    assert r["loss"] == pytest.approx((0.1, 0.3))
    assert r["delay_s"] == (0.0, 0.2)
    assert r["jitter_s"] == (0.0, 0.0)
    assert r["range_m"] == (50.0, 50.0)
    assert "range_m" not in sv.impairment_ranges([ImpairmentConfig()])
    assert sv.impairment_ranges([]) == {}


def test_loss_window_per_agent_and_over_the_swarm():
    w = sv.LossWindow()
    assert w.swarm() is None                               # nothing heard yet
    assert w.agent(1, received=100, dropped=10) == pytest.approx(0.1)
    assert w.agent(2, received=50, dropped=0) == 0.0
    assert w.swarm() == pytest.approx(10 / 150)
    assert w.agent(1, received=100, dropped=10) is None     # nothing new since
    assert w.agent(1, received=200, dropped=60) == pytest.approx(0.5)   # this window only
    assert w.agent(2, received=40, dropped=4) == pytest.approx(0.1)     # restarted: anew
    assert w.swarm() == pytest.approx(54 / 140)
    assert w.swarm() is None


def test_isolated_count():
    assert sv.isolated_count([status(1, table=()), status(2, table=(1,)),
                              status(3, table=())]) == 2
    assert sv.isolated_count([]) == 0


def test_status_events():
    first = status(3, expired=0)
    assert sv.status_events(None, first) == []
    ev = sv.status_events(first, status(3, t=2.0, seq=1, expired=2, rejected=1))
    assert [lvl for lvl, _ in ev] == ["WARN", "WARN"]
    assert "2 stale neighbour(s)" in ev[0][1]
    iso = sv.status_events(first, status(3, t=2.0, seq=1, table=()))
    assert iso == [("WARN", "neighbour table empty: no guidance (isolated)")]
    back = sv.status_events(status(3, table=()), status(3, t=2.0, table=(1, 2)))
    assert back[0][0] == "INFO" and "2 in the table" in back[0][1]
    # at start-up an empty table is no news, and filling it is no "again"
    assert sv.status_events(None, status(3, table=())) == []
    assert sv.status_events(status(3, t=0.0, table=()), status(3, t=0.5, table=(1,)),
                            ever_heard=False) == []
    restart = sv.status_events(status(3, sent=10), status(3, t=2.0, sent=1))
    assert restart[0] == ("WARN", "counters went back: the agent restarted")
    missed = sv.status_events(first, status(3, t=2.0, missed_odometry=3))
    assert missed[0][0] == "WARN" and "3 odometry message(s) missed" in missed[0][1]
    imp = sv.status_events(first, status(3, t=2.0, impairment=ImpairmentConfig(loss=0.5)))
    assert imp[0][0] == "INFO" and "loss 0.5" in imp[0][1]
    fin = sv.status_events(first, status(3, t=2.0, final=True))
    assert fin[-1] == ("INFO", "stopped: sent 10, received 10, dropped 3 beacons")


def test_state_frame_rows_edges_and_vectors():
    st = sv.SwarmState(default_eps_m=0.5, eps_by_id={2: 2.0})
    st.on_alive(1, True)
    st.on_alive(2, True)
    st.on_beacon(beacon(2, pos=(3.0, 4.0)))
    st.on_beacon(beacon(1, pos=(0.0, 0.0)))
    st.on_beacon(beacon(1, t=0.5, pos=(9.0, 9.0)))          # older: ignored
    st.on_links(Links(src=1, seq=0, t=1.0, neighbours=(2, 99), guidance=(0.6, 0.8)))
    st.on_command(Command(src=1, seq=0, t=1.0, kind="single_integrator", u=(0.3, 0.4),
                          next_t=1.1))
    st.on_clock(1.2)
    f = st.frame()
    assert f.t == 1.2 and len(f) == 2
    assert f.ids.tolist() == [1, 2]
    assert f.positions.tolist() == [[0, 0, 0], [3, 4, 0]]
    assert f.eps.tolist() == [0.5, 2.0]
    assert f.edges.tolist() == [[0, 1]]
    np.testing.assert_allclose(f.guidance[0], [0.6, 0.8, 0.0])
    assert np.isnan(f.guidance[1]).all()
    np.testing.assert_allclose(f.command[0], [0.3, 0.4, 0.0])
    assert f.fresh.tolist() == [True, True]
    assert st.frame().fresh.tolist() == [False, False]
    assert f.ground.tolist() == [True, True] and not f.air.any()
    # agent 2 leaves: liveliness gone → not in the frame
    st.on_alive(2, False)
    assert st.frame().ids.tolist() == [1]
    assert st.alive_count() == 1


def test_state_air_agents_and_bank():
    st = sv.SwarmState()
    st.on_beacon(beacon(4, pos=(0, 0, 100), vel=(10.0, 0.0, 10.0), kind="pointmass_aircraft",
                        heading=0.0))
    st.on_command(Command(src=4, seq=0, t=1.0, kind="pointmass_aircraft", u=(1.0, 2.0, 0.2),
                          next_t=1.1))
    f = st.frame()
    assert f.air.tolist() == [True]
    assert f.bank.tolist() == [0.2]
    assert np.isnan(f.command[0]).all()
    q = f.quaternions()[0]
    np.testing.assert_allclose(rot(q, [1, 0, 0]), [math.sqrt(0.5), 0, math.sqrt(0.5)],
                               atol=1e-12)


def test_final_status_removes_and_silence_is_reported_once():
    st = sv.SwarmState()
    st.on_alive(1, True)
    st.on_beacon(beacon(1))
    st.on_command(Command(src=1, seq=0, t=1.0, kind="single_integrator", u=(0.0, 0.0),
                          next_t=1.1))
    st.on_clock(1.5)
    assert st.newly_silent(0.5) == []
    st.on_clock(1.7)
    out = st.newly_silent(0.5)
    assert [i for i, _ in out] == [1] and out[0][1] == pytest.approx(0.7)
    assert st.newly_silent(0.5) == []
    assert st.on_status(status(1, t=1.0, seq=0, table=())) == []     # start-up: no news
    assert st.on_status(status(1, t=1.1, seq=1, table=(2,))) == []
    assert st.on_status(status(1, t=1.2, seq=2, table=()))[0][0] == "WARN"
    assert st.on_status(status(1, t=1.3, seq=3, table=(2,)))[0][0] == "INFO"
    assert st.on_command(Command(src=1, seq=1, t=1.7, kind="single_integrator",
                                 u=(0.0, 0.0), next_t=1.8)) is True
    st.on_status(status(1, t=2.0, final=True))
    assert len(st.frame()) == 0


def test_trails_keep_one_point_per_period_and_the_newest():
    tr = sv.Trails(every_s=1.0, max_points=3)
    st = sv.SwarmState()
    for k in range(6):
        t = 0.5 * k
        st.on_beacon(beacon(1, t=t, pos=(float(k), 0.0), seq=k))
        tr.update(st.frame())
    s = tr.strip(1)
    # kept: t = 0, 1, 2 (one per second, at most 3), then the newest (t = 2.5) as head
    assert s[:, 0].tolist() == [0.0, 2.0, 4.0, 5.0]
    st.on_beacon(beacon(1, t=3.0, pos=(6.0, 0.0), seq=6))
    tr.update(st.frame())
    assert tr.strip(1)[:, 0].tolist() == [2.0, 4.0, 6.0]
    assert tr.strip(99).shape == (0, 3)
