"""The ``gapflyt`` command line tool."""

from gapflyt.cli.app import app

__all__ = ["app"]
