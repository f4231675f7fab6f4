"""docs/tutorial.md runs top to bottom, as myst-nb executes it in the docs build: its code cells
in order, in one namespace, ``!`` lines through the shell, the ``skip-execution`` cells shown
only; within the build's 2 minutes."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest

TUTORIAL = Path(__file__).resolve().parents[1] / "docs" / "tutorial.md"
CELL = re.compile(r"^```\{code-cell\}[^\n]*\n(.*?)^```$", re.S | re.M)


def cells(text: str) -> list[tuple[bool, str]]:
    """Each code cell's (executed, source): its ``:key: value`` options dropped."""
    out = []
    for m in CELL.finditer(text):
        lines = m.group(1).splitlines()
        options = [ln for ln in lines if ln.startswith(":")]
        source = "\n".join(ln for ln in lines if not ln.startswith(":")).strip()
        out.append((not any("skip-execution" in o for o in options), source))
    return out


def test_the_tutorials_cells_are_found_and_the_window_ones_are_not_executed() -> None:
    found = cells(TUTORIAL.read_text())
    assert len(found) >= 10
    skipped = [src for run, src in found if not run]
    assert skipped == ["!mjhop run --case A --live", "!mjhop view --case A --slowmo 0.5"]
    text = " ".join(src for _, src in found)
    for step in ("mjhop run", "floquet", "sweep", "gym.make", "make_reader", "mjhop view"):
        assert step in text


@pytest.mark.slow
def test_the_tutorial_executes_top_to_bottom_within_two_minutes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    if "IPython" not in sys.modules:  # the docs build has IPython; a test run may not
        try:
            import IPython  # noqa: F401
        except ImportError:
            shown: list[str] = []

            def image(path: str) -> str:
                assert Path(path).stat().st_size > 1000
                shown.append(path)
                return path

            display = types.ModuleType("IPython.display")
            display.Image = image  # type: ignore[attr-defined]
            monkeypatch.setitem(sys.modules, "IPython", types.ModuleType("IPython"))
            monkeypatch.setitem(sys.modules, "IPython.display", display)
    namespace: dict[str, object] = {"__name__": "__tutorial__"}
    t0 = time.perf_counter()
    for run, source in cells(TUTORIAL.read_text()):
        if not run:
            continue
        python: list[str] = []
        for line in source.splitlines():
            if line.startswith("!"):
                r = subprocess.run(line[1:], shell=True, env=env, capture_output=True, text=True)
                assert r.returncode == 0, f"{line}: {r.stderr}"
            else:
                python.append(line)
        exec(compile("\n".join(python), str(TUTORIAL), "exec"), namespace)
    assert time.perf_counter() - t0 < 120
    assert (tmp_path / "sweep.png").stat().st_size > 1000
    assert list(namespace["log"].strides["speed"])  # type: ignore[attr-defined]
    assert namespace["counts"]["/hopper/state"] > 1000  # type: ignore[index]
