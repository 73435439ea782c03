"""``python -m ibmflow``: the same as the ``ibmflow`` command."""

import sys

from ibmflow.cli import main

sys.exit(main())
