"""``rdv uav-bridge``: a simulated fixed-wing vehicle (JSBSim or the eq. 58 point mass,
inner loops, ArduPlane-like MAVLink semantics) behind a MAVLink 2 endpoint. It knows
nothing of the rendezvous protocol; see README.md here."""
