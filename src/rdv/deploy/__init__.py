"""The operator's tools for running swarms: ``rdv up`` (launch a scenario and judge its
convergence), ``rdv netem`` (change the impairment at run time), ``rdv status`` and
``rdv router``."""
