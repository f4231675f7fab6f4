"""Regenerate the result files of the docs that no other command writes.

- ``docs/floquet.json``: ``mjhop-analyse floquet --case X --json`` for A, B, C;
- ``docs/continuation_vd.json``: the bifurcations and ends of the reference model's v_d
  continuation from 0 to +-0.9 m/s (``mjhop-analyse continue ... --json``, without the points).

``python docs/regenerate.py`` rewrites both; ``tests/test_docs.py`` (slow) compares fresh runs
against them. The wall-clock ``seconds`` fields are dropped: the rest is deterministic.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
FLOQUET_JSON = HERE / "floquet.json"
CONTINUATION_JSON = HERE / "continuation_vd.json"
CONTINUATION = "continue --param v_d --from 0 --to 0.9 --to=-0.9 --model reference --workers 2"
CASES = ("A", "B", "C")


def without_seconds(value: Any) -> Any:
    """``value`` with every ``seconds`` key removed, at any depth."""
    if isinstance(value, dict):
        return {k: without_seconds(v) for k, v in value.items() if k != "seconds"}
    if isinstance(value, list):
        return [without_seconds(v) for v in value]
    return value


def analyse_command() -> list[str]:
    """The ``mjhop-analyse`` of the running interpreter's environment."""
    script = Path(sys.executable).parent / "mjhop-analyse"
    return [str(script)] if script.exists() else ["mjhop-analyse"]


def analyse(*args: str) -> Any:
    """The ``--json`` output of one ``mjhop-analyse`` command."""
    command = [*analyse_command(), *args, "--json"]
    return json.loads(subprocess.run(command, check=True, capture_output=True, text=True).stdout)


def continuation_summary(output: dict[str, Any]) -> dict[str, Any]:
    """The bifurcations and branch ends of a ``continue --json`` output, without the points."""
    bifurcations, ends = [], []
    for run in output["runs"]:
        for branch in run["branches"]:
            ends.append({"target": run["to"], "end": branch["end"]})
            for found in branch["bifurcations"]:
                mu = found["multiplier"] or {}
                bifurcations.append(
                    {
                        "target": run["to"],
                        "name": found["name"],
                        "p": found["p"],
                        "re": mu.get("re"),
                        "im": mu.get("im"),
                        "angle": found["angle"],
                    }
                )
    return {
        "command": f"mjhop-analyse {CONTINUATION} --json",
        "bifurcations": bifurcations,
        "ends": ends,
    }


def continuation() -> dict[str, Any]:
    """``docs/continuation_vd.json`` from a fresh run."""
    return continuation_summary(analyse(*CONTINUATION.split()))


def floquet() -> dict[str, Any]:
    """The Floquet results of cases A, B, C as ``docs/floquet.json`` holds them."""
    cases = {case: without_seconds(analyse("floquet", "--case", case)) for case in CASES}
    return {"command": "mjhop-analyse floquet --case A|B|C --json", "cases": cases}


def write(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    write(FLOQUET_JSON, floquet())
    write(CONTINUATION_JSON, continuation())
