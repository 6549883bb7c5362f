"""``python -m depthloop``: the ``depthloop`` command."""

from depthloop.cli import main

main()
