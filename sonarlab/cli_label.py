"""The `sonarlab label` command(s); registered on :data:`sonarlab.cli.main` on import."""

from __future__ import annotations
