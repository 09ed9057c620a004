"""``python -m leader_console.cli``: the same as ``leader-console``."""

import sys

from leader_console.cli import main

sys.exit(main())
