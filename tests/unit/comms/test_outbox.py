"""The one publish helper: what cannot be encoded or put is counted and dropped, the first
of each type and cause said once, and nothing is ever raised."""

from __future__ import annotations

import pytest

from rdv.comms import codec
from rdv.comms.messages import Command, Links
from rdv.comms.outbox import Outbox

pytestmark = pytest.mark.unit


class Sink:
    def __init__(self, fail: Exception | None = None) -> None:
        self.got: list[bytes] = []
        self.fail = fail

    def put(self, payload: bytes) -> None:
        if self.fail is not None:
            raise self.fail
        self.got.append(payload)


def cmd(u):
    return Command(src=3, seq=0, t=1.0, kind="single_integrator", u=u, next_t=1.1)


def test_a_good_message_is_encoded_and_put():
    said: list[str] = []
    out, sink = Outbox(said.append), Sink()
    payload = out.send(sink, cmd((1.0, 2.0)))
    assert sink.got == [payload] and codec.decode(payload, Command).u == (1.0, 2.0)
    assert out.total_unsent == 0 and said == []


def test_unencodable_messages_are_counted_dropped_and_said_once_per_type():
    said: list[str] = []
    out, sink = Outbox(said.append), Sink()
    for _ in range(3):                               # 2e7: past the codec's command limit
        assert out.send(sink, cmd((2e7, 0.0))) is None
    assert out.send(sink, Links(src=3, seq=0, t=1.0, neighbours=(1,),
                                guidance=(float("nan"), 0.0))) is None
    assert sink.got == []
    assert out.unsent == {"cmd": 3, "links": 1} and out.total_unsent == 4
    assert len(said) == 2 and "cmd message cannot be encoded" in said[0] and "absurd" in said[0]
    assert "nonfinite" in said[1]


def test_a_session_that_refuses_a_put_is_counted_not_raised():
    said: list[str] = []
    out = Outbox(said.append)
    closed = Sink(fail=RuntimeError("session closed"))
    assert out.send(closed, cmd((1.0, 0.0))) is None
    assert not out.put(closed, b"x", "odom") and not out.put(closed, b"x", "odom")
    assert out.unsent == {"cmd": 1, "odom": 2}
    assert len(said) == 2 and "could not be put (RuntimeError: session closed)" in said[0]
