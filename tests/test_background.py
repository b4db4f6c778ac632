"""The build's second core (`emit.background`): a forked child's result, its errors, and a render that
is the same either way."""

from __future__ import annotations

import os
import sys

import pytest
from conftest import ROOT, built
from vsagen import background
from vsagen.background import Background
from vsagen.emit.codegen import render

LINUX = sys.platform.startswith("linux")


def test_the_result_comes_from_a_child_process_on_linux():
    """On Linux the value is computed in another process (its pid), and a result far larger than a
    pipe's buffer (64 KiB) arrives whole."""
    parent = os.getpid()
    pid, text = Background(lambda: (os.getpid(), "x" * 5_000_000)).result()
    assert text == "x" * 5_000_000
    assert (pid != parent) == LINUX


def test_the_caller_goes_on_while_the_child_works():
    """Two children at once, collected in the other order: each gives its own value."""
    first, second = Background(lambda: sum(range(10**6))), Background(lambda: "second")
    assert second.result() == "second"
    assert first.result() == sum(range(10**6))


def test_an_error_in_the_child_is_raised_in_the_caller():
    with pytest.raises(ZeroDivisionError):
        Background(lambda: 1 / 0).result()

    class Local(Exception):  # a local class does not pickle: its type and text still arrive
        pass

    def fail():
        raise Local("the reason")
    with pytest.raises(RuntimeError, match="Local: the reason"):
        Background(fail).result()


def test_one_process_when_asked(monkeypatch):
    monkeypatch.setenv("VSAGEN_JOBS", "1")
    assert not background.forking()
    assert Background(os.getpid).result() == os.getpid()


def test_a_render_is_the_same_forked_and_in_one_process(monkeypatch):
    """The Panda elastic's files (its laws shared while the other bodies print in the child) are
    identical whether the bodies are printed in a child or not."""
    model = built(ROOT / "models" / "panda_elastic.yaml")
    assert background.forking() == LINUX
    forked = render(model).files
    monkeypatch.setenv("VSAGEN_JOBS", "1")
    assert render(model).files == forked


def test_a_model_is_the_same_with_its_analyses_forked_and_in_one_process(monkeypatch):
    """`build_model` takes the modal and disturbance analyses from a child while the laws stage adds the
    sampled controller and the declared laws: the same model data either way (the Panda elastic: sampled,
    observer, a load model, seven laws)."""
    from vsagen.laws import build_model
    from vsagen.spec.schema import load_spec
    spec = load_spec(ROOT / "models" / "panda_elastic.yaml")
    forked = build_model(spec)
    monkeypatch.setenv("VSAGEN_JOBS", "1")
    alone = build_model(spec)
    assert forked.modes == alone.modes and forked.disturbance == alone.disturbance
    assert forked.disturbance is not None and forked.modes is not None and forked.has("controller_continuous")
    assert render(forked).files == render(alone).files


@pytest.mark.skipif(not LINUX, reason="without fork the function runs in the caller")
def test_a_cancelled_child_is_stopped_and_reaped():
    """`cancel` (the caller failed while the child works) ends the child at once: no process is left."""
    def forever():
        while True:
            pass
    running = Background(forever)
    pid = running._pid
    running.cancel()
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)  # reaped already: no such child
