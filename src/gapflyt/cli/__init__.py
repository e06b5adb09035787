"""The ``gapflyt`` command line tool (``app``) and its exit statuses."""

from gapflyt.cli._common import EXIT_BAD_INPUT, EXIT_MISSION_FAILED, EXIT_NO_GAP, EXIT_OK
from gapflyt.cli.app import app

__all__ = ["app", "EXIT_OK", "EXIT_MISSION_FAILED", "EXIT_BAD_INPUT", "EXIT_NO_GAP"]
