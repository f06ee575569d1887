"""``python -m lasercal``: the same as the ``lasercal`` command."""

from lasercal.cli.main import main

main()
