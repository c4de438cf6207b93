"""``rdv paper``: the paper's figures and tables, re-run with the whole-swarm simulator."""
