"""``python -m dcpp_sumo.cli``: the ``dcpp-sumo`` console script."""

import sys

from dcpp_sumo.cli import main

sys.exit(main())
