"""`python -m goalrl.cli`: the same as the `goalrl` console script."""

import sys

from goalrl.cli import main

sys.exit(main())
