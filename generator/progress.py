"""A progress bar on standard error for the long commands, only where a person watches it.

`bar(total, label)` is a context manager that yields a `Bar` of `total` steps: drawn by tqdm when
standard error is a terminal, silent otherwise (a pipe, a file, a CI log, pytest's capture), so
that only a terminal sees it. tqdm is imported on first use, by a bar that is drawn: a command that
shows none never loads it. The bar is cleared when it closes (`leave=False`), so that the
command's own output stays as it is without one.
Used by verify (`vsagen check`), tools (simulate and its rate sweeps, identify, firmware-report).
May import: nothing.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator


class Bar:
    """The steps of a long job; every method does nothing on a bar that is not drawn."""

    def __init__(self, drawn=None):
        self._drawn = drawn  # a tqdm bar, or None

    @property
    def shown(self) -> bool:
        return self._drawn is not None

    def advance(self, steps: int = 1) -> None:
        if self._drawn is not None:
            self._drawn.update(steps)

    def advance_to(self, done: int) -> None:
        """Move to `done` steps of the total (never back)."""
        if self._drawn is not None and done > self._drawn.n:
            self._drawn.update(done - self._drawn.n)

    def note(self, text: str) -> None:
        """What the job does now, after the bar (e.g. the check or the model at work)."""
        if self._drawn is not None:
            self._drawn.set_postfix_str(text, refresh=False)


@contextlib.contextmanager
def bar(total: int, label: str, unit: str = "step", enabled: bool = True) -> Iterator[Bar]:
    """A `Bar` of `total` steps labelled `label`: drawn on standard error when it is a terminal and
    `enabled` (a --quiet option turns it off), else silent."""
    if not (enabled and sys.stderr.isatty()):
        yield Bar()
        return
    from tqdm import tqdm
    sized = _columns() > 0  # a terminal that reports no size (a fresh pseudo-terminal) gets 80 x 24
    fixed = {} if sized else {"ncols": 80, "nrows": 24}
    with tqdm(total=total, desc=label, unit=unit, file=sys.stderr, leave=False, dynamic_ncols=sized,
              **fixed) as drawn:
        yield Bar(drawn)


def _columns() -> int:
    try:
        return os.get_terminal_size(sys.stderr.fileno()).columns
    except (OSError, ValueError):
        return 0
