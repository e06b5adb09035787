"""``python -m gapflyt`` runs the command line tool."""

from .cli import app

app()
