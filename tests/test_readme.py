"""The README's code blocks run.

Every command of a ``bash`` block is parsed by its own command line's parser (a renamed or
removed option fails here); the quick commands run for real, in a temporary folder, and must
exit 0; the ``python`` block runs as written. The two quick-start lines are what ``.ci/run``
itself does (a fresh venv, the install, the run and the test suite), and the analyses that take
minutes (design, schedule, robustness, continuation) and ``floquet`` are parsed only: their
results are the JSON under docs/ that ``tests/test_docs.py`` ties to the pages, and its slow
test runs ``floquet --json`` and the continuation again and compares.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from mjhop.analysis.cli import build_parser as analyse_parser
from mjhop.cli import build_parser as mjhop_parser

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
BLOCK = re.compile(r"^([ \t]*)```(bash|python)\n(.*?)^[ \t]*```$", re.S | re.M)
#: The subcommands that run for real (seconds each); the others are parsed only.
RUN = {
    ("mjhop", "run"),
    ("mjhop", "info"),
    ("mjhop-analyse", "figure"),
}


def blocks(kind: str) -> list[str]:
    """The bodies of the README's ``kind`` blocks, those inside a list item dedented."""
    out = []
    for indent, k, body in BLOCK.findall(README):
        if k == kind:
            out.append("\n".join(line[len(indent) :] for line in body.splitlines()))
    return out


def commands() -> list[list[str]]:
    """Each command of the bash blocks, as argv (continued lines joined, comments dropped)."""
    out = []
    for body in blocks("bash"):
        for line in body.replace("\\\n", " ").splitlines():
            argv: list[str] = []
            for word in [*shlex.split(line, comments=True), "&&"]:
                if word != "&&":
                    argv.append(word.removeprefix(".venv/bin/"))
                elif argv:
                    out.append(argv)
                    argv = []
    return out


def test_the_readme_has_its_blocks() -> None:
    argvs = commands()
    assert len(blocks("python")) == 1 and len(argvs) >= 10
    assert {(a[0], a[1]) for a in argvs if a[0] in ("mjhop", "mjhop-analyse")} >= RUN


@pytest.mark.parametrize("argv", commands(), ids=lambda a: " ".join(a)[:60])
def test_each_readme_command_parses(argv: list[str]) -> None:
    if argv[0] in ("python3", "pip", "python"):  # venv, installs, pytest: what .ci/run does
        assert argv[1:3] in (["-m", "venv"], ["install", "-q"], ["-m", "pytest"]), argv
        return
    if argv[0] == "sphinx-build":
        assert "-W" in argv and Path(ROOT, argv[-2]).is_dir()  # .ci/run builds it strictly
        return
    parser = {"mjhop": mjhop_parser, "mjhop-analyse": analyse_parser}[argv[0]]()
    parser.parse_args(argv[1:])  # exits 2 on an option the command does not have


@pytest.mark.parametrize(
    "argv",
    [a for a in commands() if (a[0], a[1]) in RUN],
    ids=lambda a: " ".join(a)[:60],
)
def test_the_quick_readme_commands_run(argv: list[str], tmp_path: Path) -> None:
    bindir = Path(sys.executable).parent
    env = {**os.environ, "PATH": f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}"}
    if argv[:2] == ["mjhop", "info"]:  # the log of the run before it in the README
        subprocess.run(["mjhop", "run", "--case", "A", "--hops", "40", "--out", "runA.mcap"],
                       cwd=tmp_path, env=env, check=True, capture_output=True)  # fmt: skip
    proc = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_the_readme_python_block_runs(tmp_path: Path) -> None:
    (code,) = blocks("python")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
