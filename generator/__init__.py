"""vsagen: symbolic-to-C code generation for robots with elastic joints and variable stiffness."""

__version__ = "0.1.0"
