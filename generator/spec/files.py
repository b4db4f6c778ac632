"""Reading input files that a pull request may have written: no link out of the working tree, bounded.

In CI the working directory is a checkout whose every file, symbolic links included, a pull request
controls. A committed `models/f.yaml -> ~/.git-credentials` would make any reader print the secret
in its first error message. So every input file (model, experiment, URDF, CSV, manifest) is read
through `read_input`, and every directory vsagen compares or writes through `escaping_link`:

- a symbolic link that lives inside the working directory's tree, or inside the git checkout that
  holds it (the nearest directory above it with a `.git`: CI may run `vsagen check
  "$WORKSPACE"/models/*.yaml` from elsewhere), and whose target leaves that tree is refused,
  whichever component of the path it is (`generated -> ../outside` too);
- links inside the tree that stay inside it (`models/arm.yaml -> panda.yaml`) are followed, and so
  are links outside the tree, which the pull request cannot have made (the user typed that path);
- a file is read no further than its limit plus one byte (a device or a huge file is refused unread).

Error messages name the file and the link, never the content of the target.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from ..errors import Location, UserError


def _inside(path: Path, tree: Path) -> bool:
    return path == tree or tree in path.parents


def _checkout(directory: Path) -> Path | None:
    """The nearest directory at or above `directory` (resolved) holding a `.git`, or None."""
    for candidate in (directory, *directory.parents):
        if (candidate / ".git").exists():
            return candidate
    return None


def escaping_link(path: Path, tree: Path | None = None) -> Path | None:
    """The first component of `path` that is a symbolic link inside `tree` (default: the working
    directory) or inside its own git checkout, with a target outside that tree; None when there is none."""
    tree = (tree or Path.cwd()).resolve()
    whole = Path(os.path.abspath(path))  # lexical: '..' folded, no link followed
    current = Path(whole.anchor)
    for part in whole.parts[1:]:
        current = current / part
        if not current.is_symlink():
            continue
        where, target = current.parent.resolve(), current.resolve()
        checkout = _checkout(where)
        if any(t is not None and _inside(where, t) and not _inside(target, t) for t in (tree, checkout)):
            return current
    return None


def refuse_escaping_link(path: Path, what: str) -> None:
    """Raise a `UserError` when `path` goes through a link out of the working tree (`escaping_link`)."""
    link = escaping_link(path)
    if link is not None:
        raise UserError(f"the {what} is reached through the symbolic link {link}, whose target is outside the "
                        "working directory (or the git checkout that holds the link); vsagen does not follow such a link", Location(str(path)),
                        hint="Replace the link by the file itself, or run vsagen where the target is.")


def read_input(path: Path, limit: int, what: str = "file") -> bytes:
    """The bytes of `path`, refused past `limit` without reading more than limit + 1 of them, and
    refused when a symbolic link on its way leaves the working tree."""
    refuse_escaping_link(path, what)
    try:
        with os.fdopen(os.open(path, os.O_RDONLY | os.O_NONBLOCK), "rb") as stream:  # a FIFO: not waited on
            if not stat.S_ISREG(os.fstat(stream.fileno()).st_mode):
                raise UserError(f"the {what} is not a regular file", Location(str(path)))
            data = stream.read(limit + 1)
    except OSError as exc:
        raise UserError(f"cannot read the {what}: {exc.strerror}", Location(str(path))) from None
    if len(data) > limit:
        raise UserError(f"{what} is larger than the limit of {limit} bytes", Location(str(path)))
    return data
