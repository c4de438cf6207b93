"""The kinds of agent, one module each, and their one registry :data:`KINDS`.

Each module defines, once, everything the software knows about its kind (the record is
:class:`rdv.kinds.base.Kind`): the state layout of its body as named columns, the
parsing of its parameter tables (a scenario's ``control`` and ``[world.bodies.<kind>]``,
with a ConfigError naming the key), the body's init, step, odometry and failsafe (over
:mod:`rdv.math.dynamics`), its controller (over :mod:`rdv.math.control`), and what the
whole-swarm simulator needs besides (:mod:`rdv.kinds.base` is the record and its
helpers, :mod:`rdv.kinds.integrators` what the two integrators share). The world process,
the agent processes and the simulator all use these entries, so a body has one state
layout and one name everywhere:

=======================  =============================================  ========================
kind                     body                                           controller
=======================  =============================================  ========================
``single_integrator``    Ẋ = U                                          U = Uc
``double_integrator``    Ẍ = U, saturation, drift (eq. 33)              NADF (eq. 36)
``car``                  kinematic bicycle (eqs. 47-48)                 eqs. 49-50, or gathering
``pointmass_aircraft``   eq. 58                                         eqs. 61-64
``fixed_wing``           a MAVLink vehicle (``rdv uav-bridge``)          eqs. 61-64 → setpoints
=======================  =============================================  ========================
"""

from rdv.kinds import car, double_integrator, fixed_wing, pointmass_aircraft, single_integrator
from rdv.kinds.base import Body, InitialPose, Kind, Layout, OdomRows, OdomView

__all__ = ["KINDS", "Body", "InitialPose", "Kind", "Layout", "OdomRows", "OdomView"]

KINDS: dict[str, Kind] = {k.name: k for k in (single_integrator.KIND, double_integrator.KIND,
                                              car.KIND, pointmass_aircraft.KIND,
                                              fixed_wing.KIND)}

