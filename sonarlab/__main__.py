"""``python -m sonarlab``: the command line, as the ``sonarlab`` script runs it."""

from __future__ import annotations

import sys

from sonarlab.cli import main

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
