"""``python -m rdv``: the same command as the ``rdv`` console script."""

import sys

from rdv.deploy.cli import main

sys.exit(main())
