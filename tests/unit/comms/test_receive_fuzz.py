"""Property-based fuzzing (hypothesis, derandomized) of every decode path.

Three kinds of input, for every message type: random bytes, valid encodings mutated
(bytes flipped, cut, inserted), and well-formed msgpack of the right shape with wrong
types and values (NaN, ±inf, huge integers and arrays, nested containers, ext types,
map keys that are not strings, another version, another type). They go to the codec and
to the real receive paths, through the typed inbox as Zenoh would deliver them: the
agent's (beacons, odometry, world clock, netem: also the fixed-wing agent's, which
shares it), the world's commands, ``rdv up``'s and ``rdv status``'s handlers, the
monitor's newest-valid-per-key selection, and the MAVLink input of the bridge's vehicle
and of the agent's vehicle link. The properties: no exception escapes; a refused message
changes nothing but the refusal counters; a message stamped far ahead does not keep the
newest genuine one out.
"""

from __future__ import annotations

import math
from typing import Any

import msgpack
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from rdv.agent.core import AgentCore
from rdv.agent.fixed_wing import odometry_from_telemetry
from rdv.agent.node import AgentReceiver
from rdv.comms import codec, keys
from rdv.comms.impairment import GilbertElliott, ImpairmentConfig, ImpairmentUpdate
from rdv.comms.inbox import Inbox
from rdv.comms.messages import (
    MESSAGE_TYPES,
    ROUTER_ID,
    TOOL_ID,
    WORLD_ID,
    AgentStatus,
    Beacon,
    Clock,
    Command,
    Links,
    Metrics,
    Netem,
    Odometry,
    VehicleStatus,
    Voices,
)
from rdv.comms.messages import Rejections as RejectionCounts
from rdv.comms.receive import ClockFollower, Rejections, receive
from rdv.comms.session import Bus, SessionOptions
from rdv.deploy.status import _View
from rdv.deploy.up import _Events
from rdv.kinds import InitialPose
from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink.io import MavEndpoint
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.link import VehicleLink
from rdv.monitor.watch import newest_valid as _newest_valid
from rdv.scenario import AgentParams, load_scenario
from rdv.uav_bridge.arduplane import ArduPlane
from rdv.uav_bridge.pointmass_backend import PointMassBackend
from rdv.uav_bridge.state import InitialCondition
from rdv.uav_bridge.vehicle import VehicleConfig
from rdv.world.core import BodyInit, WorldParams
from rdv.world.node import WorldConfig, _World

pytestmark = pytest.mark.unit

FUZZ = settings(derandomize=True, max_examples=250, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
SWARM = "fz"
_IMP = ImpairmentConfig(loss=0.3, ge=GilbertElliott(0.05, 0.3, 0.01, 0.9), delay_s=0.5,
                        jitter_s=0.1, range_m=15.0, seed=9)
# Valid messages of every type, the seeds of the mutations below.
SAMPLES = [
    Beacon(src=3, seq=10, t=1.5, kind="single_integrator", position=(1.0, -2.0),
           velocity=(0.5, 0.25), heading=None, wall_ns=123),
    Beacon(src=0, seq=0, t=0.0, kind="car", position=(1.0, 2.0, 3.0), velocity=(0.0,) * 3,
           heading=-3.0, wall_ns=0),
    Command(src=4, seq=2, t=0.2, kind="single_integrator", u=(0.1, 0.2), next_t=0.3),
    Odometry(src=WORLD_ID, seq=5, t=0.1, body=4, kind="pointmass_aircraft",
             position=(1.0, 2.0, 100.0), velocity=(20.0, 0.0, 0.0), heading=0.5,
             aux=(20.0, 0.0, 0.5)),
    Links(src=1, seq=3, t=0.3, neighbours=(4, 2), guidance=(0.3, -0.1)),
    AgentStatus(src=1, seq=3, t=0.3, kind="single_integrator", sent=4, received=30,
                dropped_loss=9, dropped_range=1, rejected=2, outdated=1, expired=0,
                missed_beacons=5, missed_odometry=3, table=(0, 2, 5), neighbours=(2,),
                latency_p50_ms=0.4, latency_p99_ms=2.5, impairment=_IMP, netem_nonce=77,
                final=False, rejections=RejectionCounts(by_reason=(("malformed", 2),)),
                stale_s=2.0, rate_hz=10.0),
    Clock(src=WORLD_ID, seq=1, t=2.0, tick=200, dt=0.01, speed=0.0, rate=37.5, wall_ns=5),
    Metrics(src=WORLD_ID, seq=1, t=2.0, alive=2, ids=(0, 3), positions=((1.0, 2.0), (3.0, 4.0)),
            travelled=(1.5, 0.0), diameter=2.83, dxm=2.83, eps=1.0, rejected=RejectionCounts()),
    Netem(src=TOOL_ID, seq=0, t=3.0, nonce=2, target=5, reset=True,
          update=ImpairmentUpdate(ge=GilbertElliott(0.1, 0.2), range_off=True)),
    VehicleStatus(src=3, seq=7, t=12.5, interface="reposition", mode="guided",
                  commands_sent=12, command_rate_hz=1.0, expected_rate_hz=1.0, refused=0,
                  failsafe_entries=0, silences=0, final=False),
    Voices(src=ROUTER_ID, seq=4, t=3.5, conflicted=(3, 7), sessions=(2, 3)),
]

# ---------------------------------------------------------------------------- inputs

_scalars = (st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1)
            | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=24)
            | st.binary(max_size=24)
            | st.builds(msgpack.ExtType, st.integers(0, 127), st.binary(max_size=8)))
values = st.recursive(_scalars, lambda inner: (
    st.lists(inner, max_size=5)
    | st.dictionaries(st.text(max_size=8) | st.integers(-5, 5), inner, max_size=5)),
    max_leaves=12)
_ENCODED = {type(s): [codec.encode(x) for x in SAMPLES if type(x) is type(s)] for s in SAMPLES}


@st.composite
def mutated(draw: Any, good: bytes) -> bytes:
    """A valid encoding with bytes flipped, cut or inserted."""
    buf = bytearray(good)
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(("flip", "cut", "insert")))
        i = draw(st.integers(0, max(0, len(buf) - 1)))
        if op == "flip" and buf:
            buf[i] = draw(st.integers(0, 255))
        elif op == "cut":
            del buf[i:]
        else:
            buf[i:i] = draw(st.binary(min_size=1, max_size=8))
    return bytes(buf)


@st.composite
def reshaped(draw: Any, good: bytes) -> bytes:
    """Well-formed msgpack of a valid message's shape, with fields given wrong values,
    dropped or added, and the tag changed."""
    d = msgpack.unpackb(good, raw=False, strict_map_key=False)
    names = [n for n in d if n != "T"]      # the tag has an operation of its own
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(("value", "number", "number", "drop", "add", "tag", "huge")))
        name = draw(st.sampled_from(names))
        number = (st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1.0, 2**64 - 1])
                  | st.floats(allow_nan=True, allow_infinity=True)
                  | st.integers(-2**63, 2**64 - 1))
        if op == "number":           # the right type, a wrong value (NaN, ±inf, out of range)
            old = d.get(name)
            if isinstance(old, list) and old and not isinstance(old[0], list | dict):
                d[name] = [*old]
                d[name][draw(st.integers(0, len(old) - 1))] = draw(number)
            elif isinstance(old, dict) and old:
                d[name] = {**old, draw(st.sampled_from(list(old))): draw(number)}
            else:
                d[name] = draw(number)
        elif op == "value":
            d[name] = draw(values)
        elif op == "drop":
            d.pop(name, None)
        elif op == "add":
            d[draw(st.text(max_size=6) | st.integers(-3, 3))] = draw(values)
        elif op == "tag":
            d["T"] = draw(st.sampled_from(["beacon/1", "odom/9", "status/3", "cmd", "", "x/2"])
                          | values)
        else:
            d[name] = [draw(st.floats())] * draw(st.integers(4, 5000))
    return msgpack.packb(d, use_bin_type=True)


def payloads_for(cls: type) -> st.SearchStrategy[bytes]:
    goods = _ENCODED[cls]
    good = st.sampled_from(goods)
    return (st.binary(max_size=200) | good.flatmap(mutated) | good.flatmap(reshaped)
            | st.sampled_from(goods))


any_payload = st.sampled_from(MESSAGE_TYPES).flatmap(payloads_for)


# ---------------------------------------------------------------------------- the codec


@FUZZ
@given(payload=any_payload)
def test_decode_gives_a_message_or_its_own_error_whatever_the_bytes(payload):
    for cls in MESSAGE_TYPES:
        try:
            msg = codec.decode(payload, cls)
        except codec.DecodeError as err:
            assert err.reason in codec.DECODE_REASONS
            event(err.reason)
            continue
        assert type(msg) is cls
        # whatever is accepted can be sent on, and reads back the same
        assert codec.decode(codec.encode(msg), cls) == msg


@FUZZ
@given(payload=any_payload)
def test_decode_any_agrees_with_decode(payload):
    try:
        msg = codec.decode_any(payload)
    except codec.DecodeError:
        return
    assert codec.decode(payload, type(msg)) == msg


# ---------------------------------------------------------------------------- the agent


def clock(t: float, seq: int = 0) -> bytes:
    return codec.encode(Clock(src=WORLD_ID, seq=seq, t=t, tick=round(t * 100), dt=0.01,
                              speed=0.0, rate=1.0, wall_ns=0))


def odom(i: int, t: float, seq: int, pos=(0.0, 0.0)) -> bytes:
    return codec.encode(Odometry(src=WORLD_ID, seq=seq, t=t, body=i, kind="single_integrator",
                                 position=pos, velocity=(0.0, 0.0), heading=None, aux=()))


def beacon(src: int, t: float, seq: int, pos=(5.0, 5.0)) -> bytes:
    return codec.encode(Beacon(src=src, seq=seq, t=t, kind="single_integrator", position=pos,
                               velocity=(0.0, 0.0), heading=None, wall_ns=0))


class Agents:
    """Two local agents (0, 1) behind one receive side, having heard the world's clock at
    1 s, their odometry and a beacon from agent 5."""

    def __init__(self) -> None:
        self.inbox = Inbox(stop_signals=False)
        self.cores = [AgentCore(AgentParams(agent_id=i)) for i in (0, 1)]
        self.rx = AgentReceiver(self.cores, self.inbox)
        inbox, rx = self.inbox, self.rx
        self.feed = {
            "clock": (keys.clock(SWARM), inbox.messages(Clock, rx.on_clock, rx.reject)),
            "netem": (keys.netem(SWARM), inbox.messages(Netem, rx.on_netem, rx.reject)),
            "replay": (keys.netem_replay(SWARM), inbox.messages(Netem, rx.on_netem,
                                                                 rx.reject)),
            "odom": (keys.odom(SWARM, 0), inbox.messages(
                Odometry, rx.odometry_handler(self.cores[0]), rx.rejecter(self.cores[0]))),
            "beacon": (keys.beacon(SWARM, 5), rx.on_beacon),
            "alias": (keys.beacon(SWARM, 6), rx.on_beacon),
            "voices": (keys.router_voices(SWARM), inbox.messages(Voices, rx.on_voices,
                                                                 rx.reject)),
        }
        self.send("clock", clock(1.0))
        for c in self.cores:
            self.act(c, odom(c.id, 1.0, 0))
        self.send("beacon", beacon(5, 1.0, 0))
        self.act(self.cores[0], odom(0, 1.1, 1))

    def send(self, what: str, payload: bytes) -> None:
        key, cb = self.feed[what]
        cb(key, payload)
        self.inbox.drain()

    def act(self, core: AgentCore, payload: bytes) -> None:
        receive(keys.odom(SWARM, core.id), payload, Odometry, self.rx.rejecter(core))
        msg = codec.decode(payload, Odometry)
        if core.admit_odometry(msg):
            core.on_odometry(msg)

    def state(self) -> list:
        out = [dict(self.rx.pending)]
        for c in self.cores:
            out.append((c.now, c.odom, c.world_clock.t, c.link.config, c.netem_nonce,
                        c.received, c.missed_beacons, c.missed_odometry, c.table.ids(),
                        c.voices.conflicted,
                        [(c.table.get(i), c.table.arrived(i)) for i in c.table.ids()],
                        len(c.delay)))
        return out

    def refused(self) -> list[int]:
        return [c.rejected for c in self.cores]


@FUZZ
@given(what=st.sampled_from(["clock", "netem", "replay", "odom", "beacon", "alias",
                             "voices"]),
       data=st.data())
def test_the_agents_receive_side_survives_anything_and_refusals_change_nothing(what, data):
    cls = {"clock": Clock, "netem": Netem, "replay": Netem, "odom": Odometry,
           "beacon": Beacon, "alias": Beacon, "voices": Voices}[what]
    payload = data.draw(payloads_for(cls) | any_payload)
    a = Agents()
    before, refused = a.state(), a.refused()
    a.send(what, payload)
    event("refused" if a.refused()[0] > refused[0] else "accepted")
    if a.refused()[0] > refused[0]:          # refused (by agent 0: every path counts there)
        assert a.state() == before


@FUZZ
@given(t=st.floats(1.1 + 1.0 + 1e-6, 1e9), what=st.sampled_from(["clock", "odom", "beacon"]))
def test_a_stamp_far_ahead_does_not_keep_the_genuine_newest_out(t, what):
    """A forged message stamped t, more than the 1 s bound after the agent's clocks (its
    odometry is at 1.1 s, the world clock at 1 s): the genuine messages that follow are
    still the ones held. (One within the bound may hold an entry until its stamp.)"""
    a = Agents()
    forged = {"clock": clock(t, 99), "odom": odom(0, t, 99, (50.0, 50.0)),
              "beacon": beacon(5, t, 99, (50.0, 50.0))}[what]
    a.send(what, forged)
    a.send("clock", clock(1.2, 1))
    a.send("beacon", beacon(5, 1.2, 1, (6.0, 6.0)))
    a.send("odom", odom(0, 1.2, 2, (1.0, 1.0)))
    core = a.cores[0]
    assert a.rx.pending[0].t == 1.2
    core.on_odometry(a.rx.pending[0])
    assert core.now == 1.2 and core.odom.position == (1.0, 1.0)
    assert core.world_clock.t == 1.2
    assert core.table.get(5).position == (6.0, 6.0)
    assert core.rejections.by_reason.get("future", 0) >= 1


@FUZZ
@given(position=st.tuples(st.floats(), st.floats(), st.floats()) | st.none(),
       velocity=st.tuples(st.floats(), st.floats(), st.floats()) | st.none(),
       t=st.floats())
def test_the_fixed_wing_agents_odometry_from_telemetry_is_valid_or_none(position, velocity, t):
    o = odometry_from_telemetry(3, 7, t, position, velocity)
    if o is not None:
        assert codec.decode(codec.encode(o), Odometry) == o


# ---------------------------------------------------------------------------- the world


@pytest.fixture(scope="module")
def bus():
    b = Bus(SessionOptions(multicast=False))        # an isolated session: nobody to hear
    yield b
    b.close()


def world(bus: Bus) -> _World:
    bodies = tuple(BodyInit(i, "single_integrator", InitialPose((float(i), 0.0)))
                   for i in range(3))
    w = _World(WorldConfig(swarm=SWARM, params=WorldParams(dim=2, bodies=bodies)), bus,
               Inbox(stop_signals=False))
    for i in range(3):
        w.core.add_body(i)
    for _ in range(10):
        w.core.step()
    return w


@FUZZ
@given(data=st.data(), target=st.integers(0, 4))
def test_the_worlds_command_handler_survives_anything(bus, data, target):
    w = world(bus)
    cb = w.inbox.messages(Command, w.on_command)
    genuine = codec.encode(Command(src=1, seq=0, t=w.core.t, kind="single_integrator",
                                   u=(0.5, 0.5), next_t=w.core.t + 0.1))
    cb(keys.cmd(SWARM, 1), genuine)
    w.inbox.drain()
    g = w.core.groups["single_integrator"]

    def state():
        return (g.commands.tolist(), g.cmd_t.tolist(), g.next_due.tolist(), g.late.tolist())

    before, refused = state(), w.rejections.total
    payload = data.draw(payloads_for(Command) | any_payload)
    cb(keys.cmd(SWARM, target), payload)
    w.inbox.drain()
    event("refused" if w.rejections.total > refused else "accepted")
    if w.rejections.total > refused:
        assert state() == before
    assert codec.decode(codec.encode(Metrics(
        src=WORLD_ID, seq=0, t=w.core.t, alive=3, ids=(0, 1, 2),
        positions=((0.0, 0.0),) * 3, travelled=(0.0,) * 3, diameter=0.0, dxm=0.0, eps=1.0,
        rejected=w.rejections.counts())), Metrics)      # its counts can be published


@FUZZ
@given(payload=payloads_for(Netem) | any_payload)
def test_the_worlds_netem_handler_survives_anything(bus, payload):
    w = world(bus)
    w.inbox.messages(Netem, w.on_netem)(keys.netem(SWARM), payload)
    w.inbox.drain()


# ---------------------------------------------------------------------------- the tools


def genuine_up(ev: _Events, inbox: Inbox) -> dict:
    feed = {"clock": (keys.clock(SWARM), inbox.messages(Clock, ev.on_clock)),
            "metrics": (keys.metrics(SWARM), inbox.messages(Metrics, ev.on_metrics)),
            "status": (keys.status(SWARM, 3), inbox.messages(AgentStatus, ev.on_status)),
            "beacon": (keys.beacon(SWARM, 3), inbox.messages(Beacon, ev.on_beacon))}
    feed["clock"][1](feed["clock"][0], clock(1.0))
    feed["metrics"][1](feed["metrics"][0], _ENCODED[Metrics][0])
    inbox.drain()
    return feed


@FUZZ
@given(what=st.sampled_from(["clock", "metrics", "status", "beacon"]), data=st.data())
def test_rdv_ups_handlers_survive_anything_and_refusals_change_nothing(what, data):
    scn = load_scenario("aircraft" if what == "beacon" else "ten")
    inbox = Inbox(stop_signals=False)
    ev = _Events(scn, inbox)
    feed = genuine_up(ev, inbox)
    cls = {"clock": Clock, "metrics": Metrics, "status": AgentStatus, "beacon": Beacon}[what]
    st_ = ev.st

    def state():
        return (st_.metrics, st_.clock, dict(st_.statuses), dict(st_.beacons),
                dict(st_.travelled), ev.clock.t)

    before, refused = state(), inbox.rejections.total
    key, cb = feed[what]
    cb(key, data.draw(payloads_for(cls) | any_payload))
    inbox.drain()
    event("refused" if inbox.rejections.total > refused else "accepted")
    if inbox.rejections.total > refused:
        assert state() == before


@FUZZ
@given(what=st.sampled_from(["status", "clock", "metrics"]), data=st.data())
def test_rdv_status_handlers_survive_anything(what, data):
    inbox = Inbox(stop_signals=False)
    view = _View(inbox.rejections)
    cls, handler, key = {"status": (AgentStatus, view.on_status, keys.status(SWARM, 1)),
                         "clock": (Clock, view.on_clock, keys.clock(SWARM)),
                         "metrics": (Metrics, view.on_metrics, keys.metrics(SWARM))}[what]
    inbox.messages(cls, handler)(key, data.draw(payloads_for(cls) | any_payload))
    inbox.drain()
    held = {"status": view.statuses.get(1), "clock": view.clock, "metrics": view.metrics}
    assert held[what] is None or type(held[what]) is cls


@FUZZ
@given(cls=st.sampled_from([Beacon, Links, Command, AgentStatus]), data=st.data())
def test_the_monitor_keeps_the_newest_valid_sample_per_key(cls, data):
    """Junk after a genuine sample on its key never hides it, and nothing is raised."""
    genuine = next(s for s in SAMPLES if type(s) is cls and s.src >= 0)
    key = {Beacon: keys.beacon, Links: keys.links, Command: keys.cmd,
           AgentStatus: keys.status}[cls](SWARM, genuine.src)
    junk = data.draw(st.lists(payloads_for(cls) | any_payload, max_size=5))
    rej = Rejections()
    junk = [p for p in junk if receive(key, p, cls, rej) is None]   # keep only refused ones
    follower = ClockFollower(1.0, start_s=genuine.t)
    got = _newest_valid(key, cls, [codec.encode(genuine), *junk], Rejections(), follower)
    assert got == genuine
    forged = data.draw(st.floats(genuine.t + 1.01, 1e9))
    ahead = codec.encode(msgspec_replace(genuine, t=forged))
    assert _newest_valid(key, cls, [codec.encode(genuine), ahead], Rejections(),
                         follower) == genuine


def msgspec_replace(msg: Any, **kw: Any) -> Any:
    import msgspec

    return msgspec.structs.replace(msg, **kw)


# ---------------------------------------------------------------------------- MAVLink


class _Null:
    def write(self, data: bytes) -> None:
        pass


_GCS = mv.MAVLink(_Null(), 255, 190)
_AP = mv.MAVLink(_Null(), 7, 1)


def _frames() -> list[bytes]:
    autopilot = (
        _AP.heartbeat_encode(mv.MAV_TYPE_FIXED_WING, mv.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 15, 4),
        _AP.global_position_int_encode(1000, 470000000, 80000000, 500000, 100000, 100, -20, 3,
                                       9000),
        _AP.attitude_encode(1000, 0.1, 0.05, 1.0, 0.0, 0.0, 0.0),
        _AP.vfr_hud_encode(50.0, 50.0, 90, 70, 500.0, 0.1),
        _AP.sys_status_encode(0, 0, 0, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0),
        _AP.command_ack_encode(mv.MAV_CMD_COMPONENT_ARM_DISARM, 0))
    companion = (
        _GCS.command_long_encode(7, 1, mv.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
        _GCS.set_position_target_local_ned_encode(0, 7, 1, mv.MAV_FRAME_LOCAL_NED,
                                                  0b0000_1111_1100_0111,
                                                  0, 0, 0, 40.0, 10.0, -1.0, 0, 0, 0, 0, 0.1),
        _GCS.set_mode_encode(7, 1, 15))
    return [m.pack(_AP) for m in autopilot] + [m.pack(_GCS) for m in companion]


FRAMES = _frames()
_floats = st.floats(allow_nan=True, allow_infinity=True, width=32)


@st.composite
def datagrams(draw: Any) -> bytes:
    """Random bytes, valid frames mutated or cut, several frames run together, and valid
    frames whose fields carry NaN, ±inf and extreme integers."""
    kind = draw(st.sampled_from(("random", "mutated", "joined", "values")))
    if kind == "random":
        return draw(st.binary(max_size=300))
    if kind == "mutated":
        return draw(st.sampled_from(FRAMES).flatmap(mutated))
    if kind == "joined":
        return b"".join(draw(st.lists(st.sampled_from(FRAMES), min_size=2, max_size=5)))
    u32 = st.integers(0, 2**32 - 1)
    i32 = st.integers(-2**31, 2**31 - 1)
    i16 = st.integers(-2**15, 2**15 - 1)
    msg = draw(st.sampled_from((
        st.builds(_AP.global_position_int_encode, u32, i32, i32, i32, i32, i16, i16, i16,
                  st.integers(0, 65535)),
        st.builds(_AP.attitude_encode, u32, _floats, _floats, _floats, _floats, _floats,
                  _floats),
        st.builds(_AP.vfr_hud_encode, _floats, _floats, i16, st.integers(0, 65535), _floats,
                  _floats),
        st.builds(_GCS.set_position_target_local_ned_encode, u32, st.just(7), st.just(1),
                  st.integers(0, 255), st.integers(0, 65535), _floats, _floats, _floats,
                  _floats, _floats, _floats, _floats, _floats, _floats, _floats, _floats),
        st.builds(_GCS.command_long_encode, st.just(7), st.just(1), st.integers(0, 65535),
                  st.integers(0, 255), _floats, _floats, _floats, _floats, _floats, _floats,
                  _floats),
        st.builds(_GCS.set_attitude_target_encode, u32, st.just(7), st.just(1),
                  st.integers(0, 255), st.lists(_floats, min_size=4, max_size=4), _floats,
                  _floats, _floats, _floats),
        st.builds(_GCS.set_mode_encode, st.just(7), st.integers(0, 255), u32))))
    return draw(msg).pack(_GCS)


@pytest.fixture(scope="module")
def vehicle_link():
    link = VehicleLink("udpin:127.0.0.1:0", origin=GeodeticPoint.from_degrees(47.0, 8.0, 0.0))
    yield link
    link.close()


@pytest.fixture(scope="module")
def bridge_side():
    """The bridge's side: its endpoint and an ArduPlane personality on a point mass."""
    ep = MavEndpoint("udpin:127.0.0.1:0", source_system=7, source_component=1)
    backend = PointMassBackend(InitialCondition(math.radians(47.0), math.radians(8.0), 1000.0,
                                                0.0, 50.0))
    cfg = VehicleConfig(7, GeodeticPoint.from_degrees(47.0, 8.0, 400.0), 50.0,
                        min_interval_s=backend.dt_s)
    yield ep, ArduPlane(cfg, ep.mav, backend.envelope, backend.state), backend.state
    ep.close()


@FUZZ
@given(data=datagrams())
def test_the_agents_vehicle_link_survives_any_datagram(vehicle_link, data):
    out: list[Any] = []
    before = vehicle_link.endpoint.counters.datagrams
    vehicle_link.endpoint._decode_datagram(data, out)
    for m in out:
        vehicle_link._digest(m)
    assert vehicle_link.endpoint.counters.datagrams == before    # (recv counts datagrams)
    tel = vehicle_link.telemetry
    if tel.position_time_s is not None:
        o = odometry_from_telemetry(7, 0, tel.position_time_s, tel.position_enu_m,
                                    tel.velocity_enu_mps)
        assert o is None or codec.decode(codec.encode(o), Odometry) == o


@FUZZ
@given(data=datagrams())
def test_the_bridges_vehicle_survives_any_datagram_and_flies_only_finite_targets(
        bridge_side, data):
    ep, vehicle, state = bridge_side
    out: list[Any] = []
    ep._decode_datagram(data, out)
    for m in out:
        vehicle.handle(m, 1.0, state)
        vehicle.replies()
    target = vehicle.control_target(1.0, state)
    for name in ("roll_rad", "pitch_rad", "gamma_rad", "airspeed_mps", "throttle"):
        value = getattr(target, name)
        assert value is None or math.isfinite(value), (name, value)
    vehicle.outgoing(1.0, state)
