"""The MAVLink contract between a fixed-wing agent and its vehicle.

:mod:`rdv.mavlink.io` is the one pymavlink adapter (the endpoint: robust decoding, signing)
over the transports of :mod:`rdv.mavlink.transports` (connection strings, UDP) and
:mod:`rdv.mavlink.streams` (TCP, serial ports; packets cut by :mod:`rdv.mavlink.framing`);
:mod:`rdv.mavlink.wire` the SI ↔ MAVLink field scalings; :mod:`rdv.mavlink.protocol` what
both ends agree on beyond the common message set (ArduPlane's mode numbers, type masks,
the force-disarm magic, the failsafe health bit); :mod:`rdv.mavlink.link` the
companion-computer client an agent flies its vehicle with, reading
:mod:`rdv.mavlink.telemetry`; :mod:`rdv.mavlink.timesync` the vehicle's clock (TIMESYNC);
:mod:`rdv.mavlink.readiness` when its position is usable and when it flies;
:mod:`rdv.mavlink.intervals` the telemetry streams asked for; :mod:`rdv.mavlink.launch` the
explicit launch step (mode TAKEOFF).
"""
