"""vsagen: symbolic-to-C code generation for robots with elastic joints and variable stiffness.

The package is the pipeline of DESIGN.md section 2, one sub-package per stage, lowest first:
spec, dynamics, linearize, families, emit, verify, tools; `cli` and `api` on top. `import vsagen`
is light: the API (`api`: load, Model, Report, import_urdf, UserError) is imported on first use.
May import: version, api, errors.
"""

from .version import __version__

_API = ("load", "Model", "Report", "import_urdf")
__all__ = ["__version__", "UserError", *_API]


def __getattr__(name: str):
    if name in _API:
        from . import api
        return getattr(api, name)
    if name == "UserError":
        from .errors import UserError
        return UserError
    raise AttributeError(f"module 'vsagen' has no attribute '{name}'")
