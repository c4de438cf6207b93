"""``python -m rdv``: the same command as the ``rdv`` console script."""

import sys

from rdv.cli import main

sys.exit(main())
