"""`python -m vsagen` entry point.

May import: cli.
"""

from .cli import run

run()
