"""The version of vsagen, named in every generated file's banner.

May import: nothing.
"""

__version__ = "0.1.0"
