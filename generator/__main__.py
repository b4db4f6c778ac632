"""`python -m vsagen` entry point."""

import sys

from vsagen.cli import main

sys.exit(main())
