"""``python -m stairloc``: the command line."""

import sys

from stairloc.inference.cli import main

sys.exit(main())
