"""Write a rendered build into its directory atomically.

Files go into a fresh temporary directory beside the target, which then replaces the target
by rename: a reader (or a crash) sees either the old directory or the new one, never a mix.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from .codegen import RenderedOutput
from .errors import Location, UserError


def _refuse_symlinks(path: Path) -> None:
    for part in [path, *path.parents]:
        if part.is_symlink():
            raise UserError(f"output path goes through the symbolic link '{part}'; refusing to write there",
                            Location(str(path)))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_output(rendered: RenderedOutput, directory: Path) -> None:
    """Replace `directory` by exactly the files of `rendered`."""
    directory = Path(os.path.abspath(directory))
    _refuse_symlinks(directory)
    if directory.exists() and not directory.is_dir():
        raise UserError("output path exists and is not a directory", Location(str(directory)))
    directory.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{directory.name}.new-", dir=directory.parent))
    os.chmod(staging, 0o777 & ~_umask())  # mkdtemp makes 0700; a build directory is an ordinary one
    try:
        for name, text in rendered.files:
            (staging / name).write_text(text, encoding="utf-8", newline="\n")
        if directory.exists():
            retired = Path(tempfile.mkdtemp(prefix=f".{directory.name}.old-", dir=directory.parent))
            os.rename(directory, retired / directory.name)
            os.rename(staging, directory)
            shutil.rmtree(retired)
        else:
            os.rename(staging, directory)
    finally:
        if staging.exists():
            shutil.rmtree(staging)
