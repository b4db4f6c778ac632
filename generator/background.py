"""A computation in a forked child process while the caller goes on: the build's second core.

`Background(fn)` forks; the child evaluates fn() and sends the pickled result (or the exception it
raised) through a pipe; `result()` reads it, reaps the child and returns it (or raises the child's
exception in the caller); `cancel()` kills and reaps the child instead. The child starts as a copy
of the caller, so fn may read anything the caller holds (CasADi Functions included) without
serializing it, and nothing fn does changes what the caller sees. The result must pickle.

Where fork is unsafe or missing (not Linux) or with VSAGEN_JOBS=1, fn runs at once in the caller:
either way `result()` is the same value, so the output of a build never depends on the route.
Used by the families (the modal and disturbance analyses, `families.build_model`) and by emit
(bodies printed apart, `emit.codegen.render`).
May import: nothing.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


def forking() -> bool:
    """Whether `Background` forks here: Linux (fork with CasADi and numpy loaded is tested there)
    unless VSAGEN_JOBS=1 asks for one process."""
    return sys.platform.startswith("linux") and hasattr(os, "fork") and os.environ.get("VSAGEN_JOBS") != "1"


class Background(Generic[T]):
    """fn() evaluated in a forked child (`forking()`), else at once; `result()` gives its value."""

    def __init__(self, fn: Callable[[], T]):
        self._pid = None
        if not forking():
            self._outcome = _evaluate(fn)
            return
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: evaluate, send, and leave without running the caller's exit handlers
            try:
                os.close(read)
                data = pickle.dumps(_evaluate(fn), protocol=pickle.HIGHEST_PROTOCOL)
                with os.fdopen(write, "wb") as pipe:
                    pipe.write(data)
            finally:
                os._exit(0)
        os.close(write)
        self._pid, self._read = pid, read

    def result(self) -> T:
        if self._pid is not None:
            with os.fdopen(self._read, "rb") as pipe:
                data = pipe.read()
            os.waitpid(self._pid, 0)
            self._pid = None
            if not data:
                raise RuntimeError("a forked build step ended without a result")
            self._outcome = pickle.loads(data)
        failed, value = self._outcome
        if failed:
            raise value
        return value

    def cancel(self) -> None:
        """Stop and reap the child without its result (the caller failed or was interrupted)."""
        if self._pid is not None:
            os.kill(self._pid, signal.SIGKILL)
            os.waitpid(self._pid, 0)
            os.close(self._read)
            self._pid = None


def _evaluate(fn: Callable[[], T]) -> tuple[bool, object]:
    """(False, fn()) or (True, the exception it raised, if that pickles; else a RuntimeError of its text)."""
    try:
        return False, fn()
    except Exception as error:  # noqa: BLE001 - re-raised in the caller by `result`
        try:
            pickle.dumps(error)
            return True, error
        except Exception:  # noqa: BLE001
            return True, RuntimeError(f"{type(error).__name__}: {error}")
