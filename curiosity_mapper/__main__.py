"""``python -m curiosity_mapper``: the console script, for subprocesses."""

import sys

from curiosity_mapper.cli import main

if __name__ == "__main__":  # importing the module (docs tools, inspection) runs nothing
    sys.exit(main())
