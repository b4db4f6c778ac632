"""vsagen: symbolic-to-C code generation for robots with elastic joints and variable stiffness.

The package is the pipeline of DESIGN.md section 2, one sub-package per stage, lowest first:
spec, dynamics, linearize, families, emit, verify, tools; `cli` and `api` on top.
May import: version.
"""

from .version import __version__

__all__ = ["__version__"]
