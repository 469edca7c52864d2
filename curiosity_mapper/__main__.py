"""``python -m curiosity_mapper``: the console script, for subprocesses."""

import sys

from curiosity_mapper.cli import main

sys.exit(main())
