"""``python -m mmots`` is the ``mmots`` console script."""

import sys

try:
    from mmots.cli import main
except KeyboardInterrupt:  # Ctrl-C before the command line is even read: the same one line and exit status
    print("mmots: interrupted; run the same command again to resume", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
