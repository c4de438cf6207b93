"""One agent's logic without I/O: acting on odometry, guidance from the table, receive
path with impairment, netem, departures."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from rdv.agent.core import AgentCore, sequence_gap
from rdv.comms.config import ConfigError
from rdv.comms.impairment import ImpairmentConfig, ImpairmentUpdate
from rdv.comms.messages import TOOL_ID, WORLD_ID, Beacon, Clock, Netem, Odometry
from rdv.comms.outbox import Outbox
from rdv.math.guidance import guidance_and_neighbours
from rdv.scenario import AgentParams

pytestmark = pytest.mark.unit


def odom(t, pos=(0.0, 0.0), body=0, kind="single_integrator", vel=(0.0, 0.0)):
    return Odometry(src=WORLD_ID, seq=round(t * 100), t=t, body=body, kind=kind,
                    position=pos, velocity=vel, heading=None, aux=())


def beacon(src, t, pos, seq=None):
    return Beacon(src=src, seq=round(t * 10) if seq is None else seq, t=t,
                  kind="single_integrator", position=pos, velocity=(0.0, 0.0), heading=None,
                  wall_ns=0)


def test_alone_it_holds_still_but_still_beacons():
    core = AgentCore(AgentParams(agent_id=0))
    out = core.on_odometry(odom(0.0, (3.0, 4.0)))
    assert out.command.u == (0.0, 0.0) and out.command.t == 0.0
    assert out.beacon.position == (3.0, 4.0) and out.beacon.src == 0
    assert out.links.neighbours == ()
    assert out.command.next_t == pytest.approx(0.1)


def test_guidance_is_eq4_from_the_table_and_links_name_the_ids():
    core = AgentCore(AgentParams(agent_id=7, eps_m=1.0, L=2, gains=(1.0, 0.5)))
    core.on_odometry(odom(0.0, (0.0, 0.0), body=7))
    others = {3: (5.0, 0.0), 11: (0.5, 0.0), 4: (0.0, 2.0)}
    for i, p in others.items():
        core.receive_beacon(beacon(i, 0.05, p))
    out = core.on_odometry(odom(0.1, (0.0, 0.0), body=7))
    ids = sorted(others)
    uc, chosen = guidance_and_neighbours(np.zeros(2), np.array([others[i] for i in ids]),
                                         1.0, 2, np.array([1.0, 0.5]))
    np.testing.assert_allclose(out.command.u, uc)
    assert out.links.neighbours == tuple(ids[k] for k in chosen) == (4, 3)


def test_position_comes_from_odometry_not_from_integrating_commands():
    core = AgentCore(AgentParams(agent_id=0))
    core.on_odometry(odom(0.0, (0.0, 0.0)))
    core.receive_beacon(beacon(1, 0.0, (10.0, 0.0)))
    # The body did not move (say it is stuck): the guidance must still see x = 0.
    out = core.on_odometry(odom(0.1, (0.0, 0.0)))
    assert out.command.u == pytest.approx((10.0, 0.0))
    out = core.on_odometry(odom(0.2, (4.0, 0.0)))
    assert out.command.u == pytest.approx((6.0, 0.0))


def test_acts_once_per_control_period_and_resends_for_a_repeated_time():
    core = AgentCore(AgentParams(agent_id=0, rate_hz=10.0, control_rate_hz=20.0))
    first = core.on_odometry(odom(0.0))
    assert first.command is not None and first.beacon is not None
    again = core.on_odometry(odom(0.0))                      # the world re-sent t = 0
    assert again.command == first.command and again.beacon is None
    assert core.on_odometry(odom(0.02)).command is None      # not due yet
    mid = core.on_odometry(odom(0.05))
    assert mid.command is not None and mid.beacon is None    # control, no beacon
    assert mid.command.next_t == pytest.approx(0.10)
    late = core.on_odometry(odom(0.10))
    assert late.beacon is not None
    assert core.on_odometry(odom(0.03)).command is None      # older odometry is ignored


def test_delayed_beacons_reach_the_table_after_the_delay_in_sim_time():
    core = AgentCore(AgentParams(agent_id=0, impairment=ImpairmentConfig(delay_s=0.5)))
    core.on_odometry(odom(0.0))
    assert core.receive_beacon(beacon(1, 0.0, (2.0, 0.0))) == "delayed"
    assert core.on_odometry(odom(0.1)).links.neighbours == ()
    assert core.on_odometry(odom(0.4)).links.neighbours == ()
    assert core.on_odometry(odom(0.5)).links.neighbours == (1,)


def test_loss_and_range_are_counted():
    imp = ImpairmentConfig(loss=0.5, range_m=10.0, seed=1)
    core = AgentCore(AgentParams(agent_id=0, impairment=imp))
    core.on_odometry(odom(0.0))
    for k in range(400):
        core.receive_beacon(beacon(1, 0.0, (1.0, 0.0), seq=k))
        core.receive_beacon(beacon(2, 0.0, (20.0, 0.0), seq=k))
    assert core.received == 800
    assert core.dropped_range == 400
    assert 150 < core.dropped_loss < 250
    s = core.status()
    assert s.dropped == core.dropped_loss + 400 and s.received == 800


def test_absurd_beacons_are_rejected_not_raised():
    core = AgentCore(AgentParams(agent_id=0))
    core.on_odometry(odom(0.0))
    wrong_dim = Beacon(src=1, seq=0, t=0.0, kind="single_integrator", position=(1.0, 2.0, 3.0),
                       velocity=(0.0, 0.0, 0.0), heading=None, wall_ns=0)
    assert core.receive_beacon(wrong_dim) == "rejected"
    assert core.receive_beacon(beacon(2, 1e6, (1.0, 1.0))) == "rejected"   # far future
    core.reject("rdv/s/agent/4/beacon", "malformed")
    assert core.rejected == 3 and len(core.table) == 0
    counts = core.status().rejections
    assert counts.reasons() == {"dimension": 1, "future": 1, "malformed": 1}
    assert counts.sources() == {"agent 1": 1, "agent 2": 1, "rdv/s/agent/4/beacon": 1}
    assert core.on_odometry(odom(0.1)).command.u == (0.0, 0.0)


def test_beacons_before_the_first_odometry_are_checked_later():
    core = AgentCore(AgentParams(agent_id=0))
    core.receive_beacon(Beacon(src=1, seq=0, t=0.0, kind="single_integrator",
                               position=(1.0, 2.0, 3.0), velocity=(0.0, 0.0, 0.0),
                               heading=None, wall_ns=0))
    core.receive_beacon(beacon(2, 0.0, (1.0, 0.0)))
    out = core.on_odometry(odom(0.0))
    assert out.links.neighbours == (2,) and core.rejected == 1


def test_departed_peers_are_dropped_at_once():
    core = AgentCore(AgentParams(agent_id=0, impairment=ImpairmentConfig(delay_s=0.3)))
    core.on_odometry(odom(0.0))
    core.receive_beacon(beacon(1, 0.0, (1.0, 0.0)))
    core.receive_beacon(beacon(2, 0.0, (2.0, 0.0)))
    core.on_odometry(odom(0.3))
    core.receive_beacon(beacon(1, 0.3, (1.0, 0.0)))          # still in the delay line
    core.peer_departed(1)
    assert core.on_odometry(odom(0.4)).links.neighbours == (2,)
    assert core.on_odometry(odom(0.7)).links.neighbours == (2,)


def test_stale_entries_expire():
    core = AgentCore(AgentParams(agent_id=0, stale_s=0.5))
    core.on_odometry(odom(0.0))
    core.receive_beacon(beacon(1, 0.0, (1.0, 0.0)))
    assert core.on_odometry(odom(0.1)).links.neighbours == (1,)
    assert core.on_odometry(odom(0.6)).links.neighbours == ()
    assert core.expired == 1


def test_netem_targeting_reset_and_ack():
    base = ImpairmentConfig(delay_s=0.2)
    core = AgentCore(AgentParams(agent_id=3, impairment=base))
    core.on_odometry(odom(0.0, body=3))

    def netem(nonce, target=None, reset=False, **kw):
        return Netem(src=TOOL_ID, seq=0, t=0.0, nonce=nonce, target=target, reset=reset,
                     update=ImpairmentUpdate(**kw))

    assert not core.apply_netem(netem(1, target=4, loss=0.9))
    assert core.link.config == base
    assert core.apply_netem(netem(2, loss=0.3))
    assert core.apply_netem(netem(3, target=3, range_m=5.0))
    assert core.link.config == ImpairmentConfig(loss=0.3, delay_s=0.2, range_m=5.0)
    s = core.on_odometry(odom(0.1, body=3)).status      # acknowledged at the next step
    assert s is not None and s.netem_nonce == 3 and s.impairment.range_m == 5.0
    core.apply_netem(netem(4, reset=True, jitter_s=0.1))
    assert core.link.config == ImpairmentConfig(delay_s=0.2, jitter_s=0.1)


def test_wrong_body_kind_is_a_fault_not_a_crash():
    core = AgentCore(AgentParams(agent_id=0))
    assert core.on_odometry(odom(0.0, kind="car")).command is None
    assert core.faults and "car" in core.faults[0]
    assert core.on_odometry(odom(0.0, body=5)).command is None


def test_latency_is_reported_in_status():
    core = AgentCore(AgentParams(agent_id=0))
    core.on_odometry(odom(0.0))
    b1 = Beacon(src=1, seq=0, t=0.0, kind="single_integrator", position=(1.0, 0.0),
                velocity=(0.0, 0.0), heading=None, wall_ns=1_000_000)
    core.receive_beacon(b1, wall_ns=3_000_000)
    s = core.status()
    assert s.latency_p50_ms == pytest.approx(2.0)
    assert core.status().latency_p50_ms is None           # reset each status period
    assert math.isinf(s.impairment.range_m)


def test_next_instant_is_on_the_agents_grid_and_a_reached_instant_counts():
    from rdv.agent.core import next_instant

    assert next_instant(0.0, 0.03, 0.1) == pytest.approx(0.03)
    assert next_instant(0.03, 0.03, 0.1) == pytest.approx(0.13)
    assert next_instant(0.13 - 1e-9, 0.03, 0.1) == pytest.approx(0.23)   # float shy of 0.13
    assert next_instant(0.07, 0.0618, 0.1) == pytest.approx(0.1618)


def test_agents_are_spread_over_the_control_period_by_id():
    phases = sorted(AgentParams(agent_id=i).control_phase_s for i in range(10))
    assert all(0.0 <= p < 0.1 for p in phases)
    assert min(b - a for a, b in itertools.pairwise(phases)) > 0.003
    assert AgentParams(agent_id=3, phase_s=0.25).control_phase_s == pytest.approx(0.05)
    # It acts at once on its first odometry, then on its own grid.
    core = AgentCore(AgentParams(agent_id=1))
    phi = core.p.control_phase_s
    assert core.on_odometry(odom(0.0, body=1)).command is not None
    cmd = core.last_command
    assert cmd.next_t == pytest.approx(phi)
    assert core.on_odometry(odom(round(phi - 0.01, 2), body=1)).command is None
    assert core.on_odometry(odom(round(phi + 0.005, 2), body=1)).command is not None


def test_agent_process_config_takes_a_beacon_drain_period_in_0_to_1_s():
    from rdv.agent.node import RX_PERIOD_S, AgentProcessConfig

    agents = (AgentParams(agent_id=0),)
    assert AgentProcessConfig(swarm="s", agents=agents).rx_period_s == RX_PERIOD_S == 0.01
    assert AgentProcessConfig(swarm="s", agents=agents, rx_period_s=1.0).rx_period_s == 1.0
    for bad in (0.0, -0.01, 1.5, math.nan, math.inf):
        with pytest.raises(ConfigError, match="--rx-period"):
            AgentProcessConfig(swarm="s", agents=agents, rx_period_s=bad)


def test_missed_odometry_is_counted_from_the_worlds_sequence_numbers():
    """A gap in the world's odometry sequence is odometry lost on the way or replaced
    before the process got to it: each is a control period the agent may have skipped."""
    core = AgentCore(AgentParams(agent_id=0))

    def at(seq, t):
        return Odometry(src=WORLD_ID, seq=seq, t=t, body=0, kind="single_integrator",
                        position=(0.0, 0.0), velocity=(0.0, 0.0), heading=None, aux=())

    for seq in range(3):
        core.on_odometry(at(seq, seq * 0.1))
    assert core.missed_odometry == 0
    core.on_odometry(at(5, 0.5))                 # 3 and 4 never came
    assert core.missed_odometry == 2
    core.on_odometry(at(4, 0.4))                 # late, out of order: counted once, not again
    core.on_odometry(at(6, 0.6))
    assert core.missed_odometry == 2
    assert core.status().missed_odometry == 2 and core.counters()["missed_odometry"] == 2
    core.on_odometry(Odometry(src=WORLD_ID, seq=0, t=0.7, body=1, kind="single_integrator",
                              position=(0.0, 0.0), velocity=(0.0, 0.0), heading=None, aux=()))
    assert core.missed_odometry == 2                 # another body's odometry is not ours
    restarted = AgentCore(AgentParams(agent_id=0))
    for seq in (100, 101, 0, 1, 3):              # the world restarted its sequence at 0
        restarted.on_odometry(at(seq, 0.1 * seq))
    assert restarted.missed_odometry == 1        # only 2


def test_sequence_gap_by_hand():
    assert sequence_gap(None, 7) == (0, (7, None))           # the first message
    assert sequence_gap((7, None), 8) == (0, (8, None))
    assert sequence_gap((7, None), 10) == (2, (10, None))    # 8 and 9 missed
    assert sequence_gap((10, None), 9) == (0, (10, None))    # late, already counted
    assert sequence_gap((10, None), 10) == (0, (10, None))   # a duplicate
    assert sequence_gap((100, None), 36) == (0, (100, None)) # 64 back: still late
    # 65 back: perhaps a restart; it is one only if the next message follows on
    assert sequence_gap((100, None), 35) == (0, (100, 35))
    assert sequence_gap((100, 20), 22) == (1, (22, None))    # restarted at 20; 21 missed
    assert sequence_gap((100, 20), 101) == (0, (101, None))  # 20 was a stray
    # a jump beyond 2**16 is a resync, not loss (a forged or broken number)
    assert sequence_gap((5, None), 2**62) == (0, (2**62, None))
    assert sequence_gap((5, None), 5 + 2**16 + 1) == (2**16, (5 + 2**16 + 1, None))



def test_missed_beacons_on_the_way_are_counted_per_sender_before_the_impairment():
    """Gaps in each sender's beacon sequence are beacons lost before the receive path;
    the simulated loss is counted apart (dropped_loss), a late beacon is not a gap, a
    sender far back has restarted, and a departed sender's absence is not loss."""
    core = AgentCore(AgentParams(agent_id=0))
    core.on_odometry(odom(0.0))
    for seq in (0, 1, 4):                       # 2 and 3 lost on the way
        core.receive_beacon(beacon(1, 0.0, (1.0, 0.0), seq=seq))
    for seq in (10, 11):
        core.receive_beacon(beacon(2, 0.0, (2.0, 0.0), seq=seq))
    assert core.missed_beacons == 2
    core.receive_beacon(beacon(1, 0.0, (1.0, 0.0), seq=3))    # late: no new gap
    core.receive_beacon(beacon(1, 0.0, (1.0, 0.0), seq=5))
    assert core.missed_beacons == 2
    core.receive_beacon(beacon(2, 0.0, (2.0, 0.0), seq=200))  # 188 lost (a burst)
    assert core.missed_beacons == 190
    core.receive_beacon(beacon(2, 0.0, (2.0, 0.0), seq=0))    # sender 2 restarted
    core.receive_beacon(beacon(2, 0.0, (2.0, 0.0), seq=1))
    assert core.missed_beacons == 190
    core.peer_departed(1)
    core.receive_beacon(beacon(1, 0.0, (1.0, 0.0), seq=50))   # back after leaving
    assert core.missed_beacons == 190
    core.link.set_config(ImpairmentConfig(loss=1.0, seed=1))  # every beacon lost, simulated
    for seq in (2, 3, 4):
        core.receive_beacon(beacon(2, 0.0, (2.0, 0.0), seq=seq))
    assert core.dropped_loss == 3 and core.missed_beacons == 190
    assert core.status().missed_beacons == 190 == core.counters()["missed_beacons"]


def test_a_rejected_beacon_arrived_so_it_is_not_also_missed():
    core = AgentCore(AgentParams(agent_id=0))
    core.on_odometry(odom(0.0))
    core.receive_beacon(beacon(1, 0.0, (1.0, 0.0), seq=0))
    assert core.receive_beacon(beacon(1, 0.0, (1.0, 0.0, 5.0), seq=1)) == "rejected"  # 3-D
    core.receive_beacon(beacon(1, 0.0, (1.0, 0.0), seq=2))
    assert core.rejected == 1 and core.missed_beacons == 0


def test_a_message_that_cannot_be_encoded_is_skipped_and_described_once():
    class Recorder:
        def __init__(self):
            self.payloads = []

        def put(self, payload):
            self.payloads.append(payload)

    core = AgentCore(AgentParams(agent_id=0))
    core.on_odometry(odom(0.0))
    pub, out = Recorder(), Outbox(core.faults.append)    # as the agent process does
    assert out.send(pub, core.status()) is not None and len(pub.payloads) == 1
    core.sent = 2**64                      # beyond what the codec carries
    assert out.send(pub, core.status()) is None
    assert out.send(pub, core.status()) is None
    assert len(pub.payloads) == 1 and len(core.faults) == 1 and out.unsent == {"status": 2}
    assert core.faults[0].startswith("a status message cannot be encoded")


def clock(t):
    return Clock(src=WORLD_ID, seq=round(t * 10), t=t, tick=round(t * 100), dt=0.01,
                 speed=0.0, rate=1.0, wall_ns=0)


def test_a_stamp_far_ahead_cannot_pin_the_agent():
    """One odometry or beacon stamped t = 1e9 would make every later genuine one look
    old; it is refused against the world clock, and changes nothing."""
    core = AgentCore(AgentParams(agent_id=0))          # future_s = 1 s at 10 Hz
    assert core.p.future_s == 1.0
    assert core.on_clock(clock(5.0))
    assert core.on_odometry(odom(1e9, (50.0, 50.0)), key="k").command is None
    assert core.on_odometry(odom(5.0, (1.0, 0.0))).command is not None
    assert core.now == 5.0 and core.odom.position == (1.0, 0.0)
    assert core.receive_beacon(beacon(1, 1e9, (9.0, 9.0), seq=10**9)) == "rejected"
    assert core.receive_beacon(beacon(1, 5.0, (2.0, 0.0), seq=3)) == "new"
    assert core.missed_beacons == 0                   # the forged seq touched nothing
    assert core.on_odometry(odom(5.1, (1.0, 0.0))).command.u == pytest.approx((1.0, 0.0))
    assert not core.on_clock(clock(1e9))              # a clock too: refused, and counted
    assert core.world_clock.t == 5.0
    assert core.rejections.by_reason == {"future": 3}


def test_a_forged_first_odometry_is_given_up_once_the_world_clock_is_heard():
    core = AgentCore(AgentParams(agent_id=0))
    core.on_odometry(odom(1e6, (50.0, 50.0)))          # no clock yet: taken as it came
    core.on_clock(clock(0.2))
    out = core.on_odometry(odom(0.2, (1.0, 1.0)))      # older, but the world says 0.2
    assert out.command is not None and core.now == 0.2
    assert core.on_odometry(odom(0.3, (1.0, 1.0))).command is not None


def test_a_two_second_delay_is_carried_by_a_two_second_stale_time():
    """Figs. 26-27: a 2 s delay with stale = 2 s. Staleness counts from the arrival, so
    the delayed neighbour stays in the table and the guidance uses its delayed position."""
    core = AgentCore(AgentParams(agent_id=0, stale_s=2.0,
                                 impairment=ImpairmentConfig(delay_s=2.0)))
    seen = []
    for k in range(60):
        t = round(0.1 * k, 2)
        core.on_clock(clock(t))
        core.receive_beacon(beacon(1, t, (10.0 + t, 0.0), seq=k))
        out = core.on_odometry(odom(t))
        seen.append(out.links.neighbours if out.links else None)
    assert seen[:20] == [()] * 20                      # nothing has arrived before 2 s
    assert all(n == (1,) for n in seen[21:]), seen
    assert core.expired == 0
    held = core.table.get(1)
    assert held.t == pytest.approx(core.now - 2.0)     # the delayed position is used
    # at t = 6 the position it sent at t = 4
    assert core.on_odometry(odom(6.0)).command.u == pytest.approx((10.0 + 4.0, 0.0))


def test_an_agent_that_keeps_a_separation_limits_its_guidance_by_every_agent_it_hears():
    """Agent 0 follows agent 2 (5 m away, outside ε) but agent 1, heard 1.5 m ahead on
    the way, is within the barrier (D = 1, γ = 2: it may close on 1 at 0.5 m/s)."""
    core = AgentCore(AgentParams(agent_id=0, eps_m=2.0, keep_m=1.0, keep_rate_per_s=2.0))
    core.on_odometry(odom(0.0))
    core.receive_beacon(beacon(1, 0.05, (1.5, 0.0)))
    core.receive_beacon(beacon(2, 0.05, (5.0, 1.0)))
    out = core.on_odometry(odom(0.1))
    assert out.links.neighbours == (2,)                 # eq. 4 still follows agent 2
    np.testing.assert_allclose(out.command.u, (0.5, 1.0))   # U_x ≤ 0.5, U_y kept
    np.testing.assert_allclose(out.links.guidance, out.command.u)


def test_separation_parameters_are_checked():
    with pytest.raises(ConfigError, match="must exceed the distance"):
        AgentParams(agent_id=0, eps_m=0.5, keep_m=0.7)
    with pytest.raises(ConfigError, match="γ·T"):
        AgentParams(agent_id=0, eps_m=2.0, keep_m=0.7, keep_rate_per_s=20.0)
