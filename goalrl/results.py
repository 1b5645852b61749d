"""`python -m goalrl.results [--check | --render-md]`: the entry point; the code is in goalrl.core.results."""

from __future__ import annotations

import sys

from goalrl.core.results import main

if __name__ == "__main__":
    sys.exit(main())
