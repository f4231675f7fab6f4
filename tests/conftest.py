"""Test-wide setup: headless off-screen rendering (must precede the first ``import mujoco``),
and the ``--margins`` report of the tolerance checks (see ``margins.py``)."""

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from margins import RECORDS, ratio  # noqa: E402


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("margins")
    group.addoption(
        "--margins",
        action="store_true",
        help="after the run, list the tolerance checks whose value came within --margins-factor "
        "of their tolerance, closest first",
    )
    group.addoption(
        "--margins-factor",
        type=float,
        default=10.0,
        metavar="F",
        help="list checks with value >= tolerance / F (default 10; 0 lists all)",
    )


@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config: pytest.Config) -> None:
    """``--margins`` runs the tests in this process: the margins are recorded where the checks
    run, and pytest-xdist's workers would keep them."""
    if config.getoption("--margins") and getattr(config.option, "numprocesses", None):
        config.option.numprocesses = 0


def pytest_terminal_summary(terminalreporter, config: pytest.Config) -> None:  # noqa: ANN001
    if not config.getoption("--margins"):
        return
    factor = config.getoption("--margins-factor")
    rows = sorted(
        ((ratio(v, t), test, what, v, t) for (test, what), (v, t) in RECORDS.items()),
        key=lambda r: -r[0],
    )
    shown = [r for r in rows if factor <= 0 or r[0] * factor >= 1]
    tr = terminalreporter
    within = f"within {factor:g}x" if factor > 0 else "all"
    tr.write_sep("=", f"tolerance margins: {len(shown)} of {len(rows)} checks, {within}")
    tr.write_line(f"{'value/tol':>10} {'value':>11} {'tolerance':>11}  test :: check")
    for r, test, what, v, t in shown:
        tr.write_line(f"{r:10.3g} {v:11.3e} {t:11.3e}  {test} :: {what}")
