"""``python -m benchmarks.experiments.paper_table``: the paper table's command line under its old name (see ``cli``)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
