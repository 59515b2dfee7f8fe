"""``python -m edf_ros.cli``: the same as the ``edf`` command."""

import sys

from edf_ros.cli import main

sys.exit(main())
