"""``python -m sampling.cli``: the ``roa`` command."""

import sys

from . import main

sys.exit(main())
