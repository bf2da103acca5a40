"""The paper table's command, ``python benchmarks/paper_table.py [flags]``: a file-form entry point of
``benchmarks.experiments`` (``python -m benchmarks.experiments`` takes the same flags; ``--help`` lists them)."""

import sys
from pathlib import Path

if not __package__:
    # Run as a file, Python puts benchmarks/ first on the path; the package lives one level up, as under
    # `python -m` from the repository root.
    sys.path[0] = str(Path(__file__).resolve().parents[1])

from benchmarks.experiments.cli import main

if __name__ == "__main__":
    sys.exit(main())
