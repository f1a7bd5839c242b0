"""``python -m vtdata ...``: the same command line as the ``vtdata`` script."""

import sys

from vtdata.cli import main

sys.exit(main())
