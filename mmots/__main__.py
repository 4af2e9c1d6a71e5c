"""``python -m mmots`` is the ``mmots`` console script."""

import sys

from mmots.cli import main

sys.exit(main())
