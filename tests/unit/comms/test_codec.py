"""The msgpack codec: round trips for every message, and strict rejection of bad input
(the property-based fuzzing of it is in test_receive_fuzz.py)."""

from __future__ import annotations

import math
import random

import msgpack
import msgspec
import numpy as np
import pytest

from rdv.comms import codec
from rdv.comms import messages as m
from rdv.comms.impairment import GilbertElliott, ImpairmentConfig, ImpairmentUpdate

pytestmark = pytest.mark.unit

IMP = ImpairmentConfig(loss=0.3, ge=GilbertElliott(0.05, 0.3, 0.01, 0.9), delay_s=0.5,
                       jitter_s=0.1, range_m=15.0, seed=9)
SAMPLES = [
    m.Beacon(src=3, seq=10, t=1.5, kind="single_integrator", position=(1.0, -2.0),
             velocity=(0.5, 0.25), heading=None, wall_ns=123),
    m.Beacon(src=0, seq=0, t=0.0, kind="car", position=(1.0, 2.0, 3.0),
             velocity=(0.0, 0.0, 0.0), heading=-3.0, wall_ns=0),
    m.Command(src=4, seq=2, t=0.2, kind="single_integrator", u=(0.1, 0.2), next_t=0.3),
    m.Odometry(src=m.WORLD_ID, seq=5, t=0.1, body=4, kind="pointmass_aircraft",
               position=(1.0, 2.0, 100.0), velocity=(20.0, 0.0, 0.0), heading=0.5,
               aux=(20.0, 0.0, 0.5)),
    m.Links(src=1, seq=3, t=0.3, neighbours=(4, 2), guidance=(0.3, -0.1)),
    m.AgentStatus(src=1, seq=3, t=0.3, kind="single_integrator", sent=4, received=30,
                  dropped_loss=9, dropped_range=1, rejected=2, outdated=1, expired=0,
                  missed_beacons=5, missed_odometry=3, table=(0, 2, 5), neighbours=(2,),
                  latency_p50_ms=0.4, latency_p99_ms=2.5, impairment=IMP, netem_nonce=77,
                  final=False, rejections=m.Rejections(by_reason=(("malformed", 2), ("future", 1)),
                                                       by_source=(("rdv/s/agent/4/beacon", 3),)),
                  stale_s=2.0, rate_hz=10.0),
    m.AgentStatus(src=1, seq=3, t=0.3, kind="single_integrator", sent=0, received=0,
                  dropped_loss=0, dropped_range=0, rejected=0, outdated=0, expired=0,
                  missed_beacons=0, missed_odometry=0, table=(), neighbours=(), latency_p50_ms=None,
                  latency_p99_ms=None,
                  impairment=ImpairmentConfig(), netem_nonce=0, final=True,
                  rejections=m.Rejections(), stale_s=0.5, rate_hz=20),
    m.Clock(src=m.WORLD_ID, seq=1, t=2.0, tick=200, dt=0.01, speed=0.0, rate=37.5, wall_ns=5),
    m.Metrics(src=m.WORLD_ID, seq=1, t=2.0, alive=2, ids=(0, 3),
              positions=((1.0, 2.0), (3.0, 4.0)), travelled=(1.5, 0.0), diameter=2.83,
              dxm=2.83, eps=1.0, rejected=m.Rejections(by_reason=(("src", 1),))),
    m.Metrics(src=m.WORLD_ID, seq=0, t=0.0, alive=0, ids=(), positions=(), travelled=(),
              diameter=0.0, dxm=0.0, eps=1.0, rejected=m.Rejections()),
    m.Metrics(src=m.WORLD_ID, seq=2, t=3.0, alive=2, ids=(0, 3),
              positions=((1.0, 2.0), (1.5, 2.0)), travelled=(1.5, 0.0), diameter=0.5,
              dxm=0.5, eps=1.0, rejected=m.Rejections(), gap=-0.1, min_gap=-0.1,
              contacts=2, new_contacts=(0, 3)),
    m.Netem(src=m.TOOL_ID, seq=0, t=3.0, nonce=1, target=None, reset=False,
            update=ImpairmentUpdate(loss=0.3, delay_s=0.5)),
    m.Netem(src=m.TOOL_ID, seq=0, t=3.0, nonce=2, target=5, reset=True,
            update=ImpairmentUpdate(ge=GilbertElliott(0.1, 0.2), range_off=True)),
    m.VehicleStatus(src=3, seq=7, t=12.5, interface="reposition", mode="guided",
                    commands_sent=11, command_rate_hz=1.0, expected_rate_hz=1.0, refused=0,
                    failsafe_entries=0, silences=0, final=False),
    m.VehicleStatus(src=3, seq=8, t=13.5, interface="reposition", mode="guided",
                    commands_sent=12, command_rate_hz=1.0, expected_rate_hz=1.0, refused=0,
                    failsafe_entries=0, silences=0, final=False, vehicle_t=138.2),
    m.Voices(src=m.ROUTER_ID, seq=4, t=3.5, conflicted=(3, 7), sessions=(2, 3)),
]


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda s: type(s).__name__)
def test_round_trip(msg):
    payload = codec.encode(msg)
    assert isinstance(payload, bytes)
    assert codec.decode(payload, type(msg)) == msg
    assert codec.decode_any(payload) == msg


def test_every_message_type_is_covered():
    assert {type(s) for s in SAMPLES} == set(m.MESSAGE_TYPES)


def test_numpy_values_encode_as_plain_numbers():
    b = m.Beacon(src=1, seq=np.int64(4), t=np.float64(0.5), kind="single_integrator",
                 position=np.array([1.0, 2.0]), velocity=np.zeros(2), heading=None, wall_ns=1)
    out = codec.decode(codec.encode(b), m.Beacon)
    assert out.position == (1.0, 2.0) and out.seq == 4 and type(out.t) is float


def _mutated(msg, **fields):
    d = msgpack.unpackb(codec.encode(msg))
    d.update(fields)
    return msgpack.packb(d)


B = SAMPLES[0]


@pytest.mark.parametrize(("payload", "reason"), [
    (b"", "malformed"),
    (b"\xc1garbage", "malformed"),
    (b"\x92\x01\x02", "malformed"),                 # an array, not a map
    (msgpack.packb({"T": "beacon"}) + b"x", "malformed"),  # trailing bytes
    (b"\x00" * (codec.MAX_PAYLOAD + 1), "malformed"),
    (_mutated(B, T="nope"), "type"),
    (_mutated(B, T="cmd", v=1), "type"),            # a cmd tag on a beacon
    (_mutated(B, T="beacon/1"), "version"),
    (_mutated(B, T="beacon/99"), "version"),
    (_mutated(B, T="beacon/x", seq="not even a number"), "version"),
    (msgpack.packb({"T": "beacon", "v": 1, "src": 3}), "version"),   # another build's envelope
    (msgpack.packb({"T": "beacon", "v": True}), "version"),
    (msgpack.packb({"T": 7}), "type"),
    (msgpack.packb({"src": 3}), "type"),
    (_mutated(B, v=2), "field"),
    (_mutated(B, extra=1), "field"),
    (_mutated(B, position=[math.nan, 1.0]), "nonfinite"),
    (_mutated(B, velocity=[1.0, math.inf]), "nonfinite"),
    (_mutated(B, heading=math.nan), "nonfinite"),
    (_mutated(B, t=math.inf), "nonfinite"),
    (_mutated(B, position=[1e12, 0.0]), "absurd"),
    (_mutated(B, velocity=[0.0, -1e9]), "absurd"),
    (_mutated(B, t=-1.0), "absurd"),
    (_mutated(B, seq=-5), "absurd"),
    (_mutated(B, src=2**40), "absurd"),
    (_mutated(B, position=[1.0, 2.0, 3.0, 4.0], velocity=[0.0] * 4), "absurd"),
    (_mutated(B, position=[], velocity=[]), "absurd"),
    (_mutated(B, position=[1.0, 2.0, 3.0]), "field"),     # dims of position ≠ velocity
    (_mutated(B, position=[True, 1.0]), "field"),
    (_mutated(B, position="12"), "field"),
    (_mutated(B, seq=1.5), "field"),
    (_mutated(B, kind="Not A Kind"), "field"),
    (_mutated(B, kind=7), "field"),
    (_mutated(B, kind=[1]), "field"),                    # unhashable: once a TypeError
    (_mutated(B, kind={"a": 1}), "field"),
    (_mutated(B, kind="x" * 100_000), "field"),
    (_mutated(B, position=[[[[1.0]]]]), "field"),
    (_mutated(B, position=list(range(10_000))), "absurd"),
    (_mutated(B, wall_ns=2**64 - 1), "absurd"),
    (_mutated(B, src=-4), "absurd"),
    (_mutated(B, heading=7.0), "absurd"),
    (msgpack.packb({**msgpack.unpackb(codec.encode(B)), 5: 1}), "field"),      # an int key
    (msgpack.packb({**msgpack.unpackb(codec.encode(B)), "position": msgpack.ExtType(5, b"x")}),
     "field"),
    (b"\x91" * 1_000_000, "malformed"),                  # nested a million deep
    (b"\x81\xa1T" + b"\x91" * 100_000 + b"\x01", "malformed"),
    (b"\xdd\xff\xff\xff\xff", "malformed"),             # an array of 2**32 - 1: claimed
    (b"\x83\xa1T\xa8beacon/2\xa3src\x01\xa8position\xdd\xff\xff\xff\xff", "malformed"),
    (b"\xdf\xff\xff\xff\xff", "malformed"),
    (b"\xd4\x05\x00", "malformed"),                       # an ext type, not a map
    (b"\xcf" + b"\xff" * 8, "malformed"),                  # the largest uint64
    (_mutated(B, wall_ns=None), "field"),
])
def test_bad_payloads_raise_decode_error(payload, reason):
    with pytest.raises(codec.DecodeError) as info:
        codec.decode(payload, m.Beacon)
    assert info.value.reason == reason


def test_expected_type_is_enforced():
    with pytest.raises(codec.DecodeError) as info:
        codec.decode(codec.encode(SAMPLES[2]), m.Beacon)
    assert info.value.reason == "type"


def test_metrics_lengths_must_agree():
    d = msgpack.unpackb(codec.encode(SAMPLES[8]))
    d["travelled"] = [1.0]
    with pytest.raises(codec.DecodeError):
        codec.decode(msgpack.packb(d), m.Metrics)


def test_metrics_contacts_come_in_pairs():
    sized = next(x for x in SAMPLES if isinstance(x, m.Metrics) and x.new_contacts)
    assert sized.contact_pairs == ((0, 3),)
    d = msgpack.unpackb(codec.encode(sized))
    d["new_contacts"] = [0, 3, 5]
    with pytest.raises(codec.DecodeError, match="pairs"):
        codec.decode(msgpack.packb(d), m.Metrics)


def test_encode_refuses_what_decode_would_reject():
    for bad in (dict(position=(math.nan, 0.0)), dict(t=-1.0), dict(kind="Bad Kind"),
                dict(seq=2**70), dict(position=(1.0, 2.0, 3.0)), dict(kind=object())):
        with pytest.raises(codec.EncodeError):
            codec.encode(msgspec.structs.replace(B, **bad))
    with pytest.raises(codec.EncodeError):
        codec.encode({"T": "beacon/2"})


def test_nested_values_are_checked_too():
    s = SAMPLES[5]
    d = msgpack.unpackb(codec.encode(s))
    for where, value, reason in (("loss", math.nan, "nonfinite"), ("loss", 2.0, "absurd"),
                                 ("seed", -1, "absurd"), ("zz", 1, "field")):
        bad = {**d, "impairment": {**d["impairment"], where: value}}
        with pytest.raises(codec.DecodeError) as info:
            codec.decode(msgpack.packb(bad), m.AgentStatus)
        assert info.value.reason == reason, (where, info.value)
    bad = {**d, "rejections": {"by_reason": [["Not A Reason", 1]], "by_source": []}}
    with pytest.raises(codec.DecodeError) as info:
        codec.decode(msgpack.packb(bad), m.AgentStatus)
    assert info.value.reason == "field"


def test_tag_anywhere_in_the_map():
    d = msgpack.unpackb(codec.encode(B))
    tag = d.pop("T")
    assert codec.decode(msgpack.packb({**d, "T": tag}), m.Beacon) == B


def test_random_garbage_only_ever_raises_decode_error():
    rng = random.Random(1234)
    good = [codec.encode(s) for s in SAMPLES]
    for _ in range(3000):
        if rng.random() < 0.5:
            payload = bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 64)))
        else:            # flip a few bytes of a valid message
            buf = bytearray(rng.choice(good))
            for _ in range(rng.randrange(1, 4)):
                buf[rng.randrange(len(buf))] = rng.getrandbits(8)
            payload = bytes(buf)
        for cls in (m.Beacon, m.Odometry, m.Command, m.Netem):
            try:
                out = codec.decode(payload, cls)
            except codec.DecodeError:
                continue
            assert isinstance(out, cls)     # a mutation that is still a valid message
