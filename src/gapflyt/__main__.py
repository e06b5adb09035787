"""``python -m gapflyt`` runs the command line tool."""

from gapflyt.cli.app import main

main()
