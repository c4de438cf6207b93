"""``rdv world``: the world process. It owns the ground and holonomic bodies (the only
process that integrates them), publishes the sim clock, odometry and ground-truth
metrics. :mod:`rdv.world.core` is its pure state and rules, :mod:`rdv.world.node` the
process around it."""
