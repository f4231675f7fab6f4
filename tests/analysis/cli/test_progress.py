"""Progress bars of the long ``mjhop-analyse`` commands: on a terminal only, never with
``--quiet`` or ``--json``, and ctrl-C leaves no output file behind."""

from __future__ import annotations

import argparse
import fcntl
import io
import os
import signal
import struct
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import pytest

from mjhop.analysis.cli import _shared, build_parser

#: The commands that show progress, each with the smallest arguments its parser accepts.
LONG = {
    "sweep": ["sweep", "--speeds", "0.0"],
    "continue": ["continue", "--param", "v_d", "--from", "0", "--to", "0.1"],
    "chart": ["chart", "--x", "k_B:1:2:2", "--y", "v_d:0:0.1:2"],
    "design": ["design", "--speeds", "0:0.1:2"],
    "schedule": ["schedule", "--check", "0"],
    "robustness": ["robustness"],
    "step-response": ["step-response"],
    "feedback": ["feedback"],
}
CLI_DIR = Path(_shared.__file__).parent
ANALYSE = [sys.executable, "-m", "mjhop.analysis.cli"]
#: What a tqdm bar writes (its label is the command's name, then the counter).
BAR = "sweep reference"


class _Stream(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


@pytest.mark.parametrize(
    ("tty", "quiet", "json", "shown"),
    [
        (True, False, False, True),
        (False, False, False, False),
        (True, True, False, False),
        (True, False, True, False),
    ],
)
def test_bar_only_on_a_terminal_without_quiet_or_json(
    monkeypatch: pytest.MonkeyPatch, tty: bool, quiet: bool, json: bool, shown: bool
) -> None:
    err = _Stream(tty)
    monkeypatch.setattr(sys, "stderr", err)
    args = argparse.Namespace(quiet=quiet, json=json)
    assert _shared.show_progress(args) is shown
    with _shared.progress_bar(args, 3, "work") as bar:
        for _ in range(3):
            bar.update()
    text = err.getvalue()
    if shown:
        assert "work:" in text and "/3 [" in text
    else:
        assert text == ""


def test_closed_stderr_shows_no_bar(monkeypatch: pytest.MonkeyPatch) -> None:
    err = io.StringIO()
    err.close()
    monkeypatch.setattr(sys, "stderr", err)
    assert not _shared.show_progress(argparse.Namespace())


@pytest.mark.parametrize("name", sorted(LONG))
def test_every_long_command_takes_quiet_and_uses_the_one_helper(name: str) -> None:
    args = build_parser().parse_args([*LONG[name], "--quiet"])
    assert args.quiet is True
    module = {"continue": "continuation", "step-response": "step_response"}.get(name, name)
    text = (CLI_DIR / f"{module}.py").read_text()
    assert "progress_bar(" in text
    assert "tqdm(" not in text  # no bar of its own, which would ignore the terminal test


def _default_ctrl_c() -> None:
    """In the child: Ctrl-C's default action, even when the tests run ignoring SIGINT (as a
    background job of a non-interactive shell does; the child would inherit SIG_IGN)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _run_on_pty(argv: list[str], cwd: Path, stop_on: str | None = None) -> tuple[int, str]:
    """Run ``argv`` with stderr a pseudo-terminal; with ``stop_on``, send SIGINT as soon as
    that text appears on it. Returns the exit status and what stderr received."""
    master, slave = os.openpty()
    # a terminal of 0 x 0 (a fresh pty's size) gets an empty bar: give it 24 x 100
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    proc = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.DEVNULL, stderr=slave,
                            preexec_fn=_default_ctrl_c)  # fmt: skip
    os.close(slave)
    seen: list[bytes] = []
    interrupted = threading.Event()

    def read() -> None:
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # EIO: the child closed the terminal
                return
            if not chunk:
                return
            seen.append(chunk)
            if stop_on and not interrupted.is_set() and stop_on in b"".join(seen).decode():
                interrupted.set()
                time.sleep(0.3)
                proc.send_signal(signal.SIGINT)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        rc = proc.wait(timeout=60)
    finally:
        proc.kill()
        reader.join(timeout=5)
        os.close(master)
    return rc, b"".join(seen).decode(errors="replace")


SWEEP = [*ANALYSE, "sweep", "--speeds", "0.0", "--model", "reference"]


@pytest.mark.slow
def test_sweep_shows_its_bar_on_a_terminal(tmp_path: Path) -> None:
    rc, err = _run_on_pty(SWEEP, tmp_path)
    assert rc == 0
    assert BAR in err and "1/1" in err


@pytest.mark.slow
def test_sweep_shows_no_bar_when_stderr_is_piped(tmp_path: Path) -> None:
    piped = subprocess.run(SWEEP, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert piped.returncode == 0
    assert piped.stderr == ""  # no bar, nothing else either
    assert "stable range" in piped.stdout


@pytest.mark.slow
def test_sweep_shows_no_bar_with_json_even_on_a_terminal(tmp_path: Path) -> None:
    rc, err = _run_on_pty([*SWEEP, "--json"], tmp_path)
    assert rc == 0
    assert BAR not in err and "%|" not in err


@pytest.mark.slow
def test_ctrl_c_mid_sweep_leaves_no_output_file(tmp_path: Path) -> None:
    png = tmp_path / "stability.png"
    argv = [*ANALYSE, "sweep", "--speeds", "0.0,0.2,0.4", "--model", "reference",
            "--png", str(png)]  # fmt: skip
    rc, err = _run_on_pty(argv, tmp_path, stop_on=BAR)
    assert rc == 130
    assert "interrupted; no output written" in err
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # neither the PNG nor a .part
