"""rdv up's convergence criterion for the world's bodies (rdv.deploy.judge.ground_met): the
paper's diameter ≤ δ for points, "gathered" for bodies with a size; and the judge holding
it."""

from __future__ import annotations

import math

import pytest

from rdv.comms.messages import WORLD_ID, Metrics, Rejections
from rdv.deploy.judge import CONVERGED, Judge, View, ground_met, judge_params
from rdv.scenario import load_scenario

pytestmark = pytest.mark.unit


def metrics(positions, diameter=1.0, gap=None, new_contacts=(), t=1.0):
    n = len(positions)
    return Metrics(src=WORLD_ID, seq=0, t=t, alive=n, ids=tuple(range(n)),
                   positions=tuple(map(tuple, positions)), travelled=(0.0,) * n,
                   diameter=diameter, dxm=0.0, eps=1.0, rejected=Rejections(), gap=gap,
                   min_gap=gap, contacts=len(new_contacts) // 2, new_contacts=new_contacts)


def test_points_meet_by_the_diameter():
    ten = judge_params(load_scenario("ten"), 100.0)
    pos = [(0.0, 0.0)] * 10
    assert ground_met(metrics(pos, diameter=0.05), ten)
    assert not ground_met(metrics(pos, diameter=0.2), ten)


def test_bodies_gather_within_r_g_with_no_contact():
    cars = judge_params(load_scenario("cars"), 100.0)   # 20 bodies of 0.3 m, R_g = 2.21 m
    r_g = cars.gather_radius_m
    ring = [(2.0 * math.cos(2 * math.pi * k / 20), 2.0 * math.sin(2 * math.pi * k / 20))
            for k in range(20)]                  # neighbours 0.63 m apart: no contact
    assert 2.0 < r_g and ground_met(metrics(ring, diameter=4.0, gap=0.03), cars)
    wide = [(0.53 * r_g * x, 0.53 * r_g * y) for x, y in ring]          # radius 1.06 R_g
    assert not ground_met(metrics(wide, gap=0.03), cars)                  # beyond R_g
    tight = [(x / 2.0, y / 2.0) for x, y in ring]                         # 0.31 m apart
    assert not ground_met(metrics(tight, gap=-0.3), cars)                 # in contact
    # A contact that began and ended between two metrics still breaks the hold.
    assert not ground_met(metrics(ring, gap=0.03, new_contacts=(3, 4)), cars)


def test_the_judge_holds_gathered_and_a_contact_restarts_the_hold():
    scn = load_scenario("cars")                   # hold 2 s
    judge = Judge(judge_params(scn, 100.0))
    ring = [(2.0 * math.cos(2 * math.pi * k / 20), 2.0 * math.sin(2 * math.pi * k / 20))
            for k in range(20)]
    ids = frozenset(range(20))

    def view(t, **kw):
        return View(t_s=t, wall_s=t, metrics=metrics(ring, gap=0.03, t=t, **kw),
                    expected=ids, alive=ids, ever_alive=ids)

    assert judge.step(view(1.0)) is None
    assert judge.step(view(2.0, new_contacts=(3, 4))) is None      # a contact: again
    assert judge.step(view(3.5)) is None
    assert judge.step(view(5.5)) == CONVERGED and judge.below_since == 3.5
