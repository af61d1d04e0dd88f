"""``python -m millsim``: the command line (the same as ``millsim``)."""

import sys

from millsim.cli import main

sys.exit(main())
