"""``python -m peg_envs.robots.server``: the ``peg-robot-server`` command of :mod:`peg_envs.robots.server_cli`."""

import sys

from peg_envs.robots.server_cli import main

if __name__ == "__main__":
    sys.exit(main())
