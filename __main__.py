"""``python -m stairloc``: the command line."""

import sys

from stairloc.cli import main

sys.exit(main())
