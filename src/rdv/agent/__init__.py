"""``rdv agent``: agent processes. :mod:`rdv.agent.core` is one agent's logic (receive
path, neighbour table, guidance, command), :mod:`rdv.agent.node` the process that runs
one or more of them over Zenoh, :mod:`rdv.agent.fixed_wing` an agent that flies a
MAVLink vehicle."""
