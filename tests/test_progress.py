"""The progress bar of the long commands: drawn (tqdm) on standard error only when it is a terminal;
on a pipe nothing is written and tqdm is never imported."""

from __future__ import annotations

import os
import pty
import subprocess
import sys

from conftest import ROOT

PROBE = """
import sys, time
from vsagen.progress import bar
with bar(3, "probing", "step") as shown:
    for _ in range(3):
        shown.note("at work")
        shown.advance()
        time.sleep(0.05)
print(shown.shown, "tqdm" in sys.modules)
"""
SIMULATE = [sys.executable, "-m", "vsagen", "simulate", str(ROOT / "models" / "planar2_rigid.yaml"), "--duration",
            "0.5", "--no-plots"]


def _on_a_terminal(argv: list[str], cwd) -> tuple[int, str, str]:
    """Run with standard error on a pseudo-terminal (of no size, as a fresh one), stdout on a pipe:
    (exit code, stdout, what the terminal received)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=slave, cwd=cwd)
    os.close(slave)
    received = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        received += chunk
    os.close(master)
    out = proc.stdout.read().decode()
    return proc.wait(timeout=300), out, received.decode(errors="replace")


def test_no_bar_and_no_tqdm_on_a_pipe():
    result = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, check=True, timeout=120)
    assert result.stderr == "" and result.stdout.split() == ["False", "False"]


def test_a_bar_on_a_terminal(tmp_path):
    code, out, terminal = _on_a_terminal([sys.executable, "-c", PROBE], tmp_path)
    assert code == 0 and out.split() == ["True", "True"]
    assert "probing:   0%|" in terminal and "/3 [" in terminal and "at work" in terminal


def test_simulate_draws_its_bar_on_a_terminal_only(tmp_path):
    code, out, terminal = _on_a_terminal(SIMULATE + ["-o", str(tmp_path / "tty")], tmp_path)
    assert code == 0 and "simulating planar2_rigid:" in terminal and "/500 [" in terminal
    assert "\r" not in out and "max |q - q_d|" in out  # the summary on stdout is as without a terminal
    piped = subprocess.run(SIMULATE + ["-o", str(tmp_path / "pipe")], capture_output=True, text=True, cwd=tmp_path,
                           timeout=300)
    assert piped.returncode == 0 and "simulating" not in piped.stderr and "\r" not in piped.stderr
    assert piped.stdout.splitlines()[1:4] == out.splitlines()[1:4]
