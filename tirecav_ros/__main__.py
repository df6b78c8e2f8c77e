"""``python -m tirecav_ros``: the ``tirecav`` command line."""

import sys

from tirecav_ros.cli import main

if __name__ == '__main__':
    sys.exit(main())
