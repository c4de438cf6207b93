"""The suite's plugins and process hygiene.

* The skip rule: a skip fails a CI run (:mod:`ci_skips`).
* Every process a test starts knows the test run as its launcher (``RDV_PARENT_PID``, as
  ``rdv up`` sets it for its children): if pytest is killed (a hard timeout, ^C twice),
  the agents, worlds, bridges, routers and monitors it left exit by themselves within a
  second instead of running on.
"""

import os

from rdv.comms.proc import PARENT_ENV

pytest_plugins = ["ci_skips"]

os.environ[PARENT_ENV] = str(os.getpid())
