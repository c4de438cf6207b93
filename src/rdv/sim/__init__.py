"""The whole-swarm simulator: every agent of a swarm in one process, for the paper's
experiments (``rdv sim``, ``rdv paper``). Pure: no middleware, no processes."""
