"""``python -m lasercal``: the same as the ``lasercal`` command."""

import sys

from lasercal.cli.main import main

sys.exit(main())
