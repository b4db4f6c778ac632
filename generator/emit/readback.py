"""Reading back what vsagen wrote (a generated file's banner, a manifest, a run's record, a file's
sha256): regular files only, no symbolic link followed, no FIFO waited on, within a size limit, so a
committed link to /dev/zero or to a secret is never read through."""

from __future__ import annotations

import contextlib
import hashlib
import os
import stat
from pathlib import Path

MAX_OWN_BYTES = 64 << 20  # a generated file read back (its banner, the manifest): 12 MB of C at most


@contextlib.contextmanager
def _regular(path: Path):
    """The regular file at `path` opened for reading, no link followed and no FIFO waited on; None for
    anything else."""
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        yield None
        return
    with os.fdopen(descriptor, "rb") as stream:
        yield stream if stat.S_ISREG(os.fstat(stream.fileno()).st_mode) else None


def own_bytes(path: Path, limit: int) -> bytes | None:
    """The bytes of the regular file at `path` (`_regular`), or None: for anything else, and for a file of
    more than `limit` bytes (read no further)."""
    with _regular(path) as stream:
        data = stream.read(limit + 1) if stream is not None else None
    return data if data is not None and len(data) <= limit else None


def sha256_of(path: Path) -> str | None:
    """The sha256 of the regular file at `path` (`_regular`), None for anything else."""
    with _regular(path) as stream:
        if stream is None:
            return None
        digest = hashlib.sha256()
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
