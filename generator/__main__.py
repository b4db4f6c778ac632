"""`python -m vsagen` entry point.

May import: cli.
"""

import sys

from .cli import main

sys.exit(main())
