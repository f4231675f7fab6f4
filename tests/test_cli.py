"""`mjhop run`: the JSON layout scripts rely on, and one-line errors for bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from margins import assert_within

from mjhop.params import MODEL_XML
from mjhop.sim import FALL_KINDS


def mjhop(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mjhop.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_run_json_has_the_documented_keys() -> None:
    out = mjhop("run", "--case", "C", "--hops", "3", "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert set(doc) == {"v_d", "hops", "fell", "fall", "split_stances", "strides", "impacts",
                        "summary", "parameters"}  # fmt: skip
    assert doc["parameters"]["P_sigma"] == 0.2 and doc["parameters"]["k_B"] == 600.0
    assert doc["v_d"] == -0.3 and doc["hops"] == 3 and doc["fell"] is False
    assert [s["index"] for s in doc["strides"]] == [1, 2, 3]
    assert {"index", "t_liftoff", "period", "toe_apex", "com_apex", "speed", "sigma",
            "K_v"} <= set(doc["strides"][0])  # fmt: skip
    assert set(doc["impacts"][0]) >= {"rebound_speed", "slip", "penetration"}
    assert set(doc["summary"]) >= {"mean_speed", "speed_error", "toe_apex_spread",
                                   "speed_spread", "settled_impacts"}  # fmt: skip
    # sigma and K_v obey eqs. (18), (22) stride by stride
    for prev, s in zip(doc["strides"], doc["strides"][1:]):
        # derived: both sides are <= 3 roundings of numbers below 1 (|speed|, |v_d|, period,
        # |K_v|), so within a few 1e-16 of each other (measured: equal); v_d is the stride's own
        # (the ramp from the drop moves it)
        sigma = (s["speed"] - s["v_d"]) * s["period"]
        assert_within(abs(s["sigma"] - sigma), 1e-15, "sigma (eq. 18)")
        assert_within(abs(s["K_v"] - (prev["K_v"] - 0.2 * s["sigma"])), 1e-15, "K_v (eq. 22)")


def test_run_table_prints_a_row_per_stride() -> None:
    out = mjhop("run", "--speed", "0.2", "--hops", "2")
    assert out.returncode == 0, out.stderr
    rows = [line for line in out.stdout.splitlines() if line.strip()[:1].isdigit()]
    assert len(rows) == 2


def _bad_xml(tmp_path: Path, old: str, new: str) -> str:
    path = tmp_path / f"m{len(list(tmp_path.iterdir()))}.xml"
    path.write_text(MODEL_XML.read_text().replace(old, new))
    return str(path)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--case", "D"], "unknown case 'D'"),
        (["--speed", "inf"], "'inf' is not a finite number"),
        (["--hops", "0"], "0 must be an integer in 1..100000"),
        (["--xml", "/nonexistent/hopper.xml"], "not found"),
    ],
)
def test_bad_input_exits_nonzero_with_one_line(args: list[str], needle: str) -> None:
    out = mjhop("run", *args)
    assert out.returncode != 0
    assert needle in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr  # argparse's usage dump too


def test_bad_models_exit_nonzero_with_one_line(tmp_path: Path) -> None:
    cases = [
        (_bad_xml(tmp_path, "</mujoco>", ""), "malformed MJCF"),
        (_bad_xml(tmp_path, 'site name="D"', 'site name="hip"'), "site 'D'"),
        (_bad_xml(tmp_path, 'mass="3.3"', 'mass="-3.3"'), "mass"),
        (_bad_xml(tmp_path, 'name="M_C"', 'name="knee"'), "actuator 'M_C'"),
    ]
    for path, needle in cases:
        out = mjhop("run", "--xml", path, "--hops", "1")
        assert out.returncode != 0, needle
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], out.stderr


def test_a_speed_outside_the_supported_range_warns_and_runs() -> None:
    """v_d = 5 m/s is outside the analysed stable range: a warning, and the run's result (a
    fall is a valid outcome; MuJoCo says nothing)."""
    out = mjhop("run", "--speed", "5", "--hops", "150", "--json")
    assert out.returncode == 0
    assert out.stderr.startswith("mjhop: warning: v_d = +5 m/s lies outside")
    assert len(out.stderr.splitlines()) == 1
    doc = json.loads(out.stdout)
    assert doc["fell"] and doc["fall"]["kind"] in FALL_KINDS


def test_no_ramp_tracks_v_d_from_the_first_stride() -> None:
    ramped = json.loads(mjhop("run", "--speed", "0.3", "--hops", "3", "--json").stdout)
    plain = json.loads(mjhop("run", "--speed", "0.3", "--hops", "3", "--json", "--no-ramp").stdout)
    assert [s["v_d"] for s in ramped["strides"]] == [0.0, 0.02, 0.04]
    assert [s["v_d"] for s in plain["strides"]] == [0.3, 0.3, 0.3]


def test_a_bad_log_output_fails_before_the_run_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 23, findings 2 and 12: a directory, a wrong extension or an unwritable folder
    at --out is one line before any simulation (no progress line was printed)."""
    from mjhop.cli import main

    (tmp_path / "d.mcap").mkdir()
    cases = [
        (tmp_path / "d.mcap", "it is a directory"),
        (tmp_path / "x.txt", "unsupported log extension '.txt'"),
        (tmp_path / "no" / "x.mcap", "does not exist"),
    ]
    locked = tmp_path / "ro"
    locked.mkdir(mode=0o500)
    if os.geteuid() != 0:  # root writes anywhere
        cases.append((locked / "x.mcap", "permission denied"))
    for out, message in cases:
        assert main(["run", "--hops", "1", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err and str(out) in err, err
    assert list(locked.iterdir()) == []


def test_two_runs_to_one_log_the_second_refuses_and_the_first_completes(tmp_path: Path) -> None:
    """Issue 23, finding 1: the second run names the first's pid; the first's log is whole."""
    out = tmp_path / "x.mcap"
    cmd = [sys.executable, "-m", "mjhop.cli", "run", "--case", "A", "--hops", "300",
           "--out", str(out)]  # fmt: skip
    first = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert first.stderr is not None
    assert "t = " in first.stderr.readline()  # it is writing
    second = subprocess.run(cmd[:-5] + ["C", "--hops", "5", "--out", str(out)],
                            capture_output=True, text=True, timeout=60)  # fmt: skip
    assert second.returncode == 2
    assert second.stderr.count("\n") == 1 and f"pid {first.pid}" in second.stderr, second.stderr
    first.stderr.read()
    assert first.wait(120) == 0
    info = subprocess.run([sys.executable, "-m", "mjhop.cli", "info", str(out)],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert info.returncode == 0 and "status: complete" in info.stdout
    assert "case A" in info.stdout


def _variant(tmp_path: Path, name: str, edit: object, encoding: str = "utf-8") -> Path:
    path = tmp_path / name
    text = MODEL_XML.read_text()
    path.write_bytes(edit(text).encode(encoding))  # type: ignore[operator]
    return path


def _logged_k_b(out: Path) -> float:
    from mjhop.params import HopperParams, load_model
    from mjhop.runlog import read_run

    log = read_run(out)
    return HopperParams.from_model(load_model(log.mjcf, "logged")).k_B


def test_spring_settings_go_through_the_mjcf_parser_not_text_search(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 23, finding 4: a comment naming the joint, single-quoted attributes: the logged
    model has the --set value; a latin-1 file is one line."""
    from mjhop.cli import main

    joint = '<joint name="th12" type="hinge"'
    commented = _variant(tmp_path, "c.xml", lambda t: t.replace(
        "<worldbody>", f'<!-- {joint} stiffness="1"/> --><worldbody>', 1))  # fmt: skip
    quoted = _variant(
        tmp_path, "q.xml", lambda t: t.replace(joint, "<joint name='th12' type='hinge'")
    )
    for xml in (commented, quoted):
        out = tmp_path / f"{xml.stem}.mcap"
        argv = ["run", "--hops", "1", "--xml", str(xml), "--set", "k_B=700", "--out", str(out)]
        assert main(argv) == 0, capsys.readouterr().err
        assert _logged_k_b(out) == 700.0
        assert main(["replay", str(out)]) == 0
    latin = _variant(tmp_path, "l.xml", lambda t: t.replace("<worldbody>", "<!-- é --><worldbody>"),
                     "latin-1")  # fmt: skip
    capsys.readouterr()
    assert main(["run", "--hops", "1", "--xml", str(latin), "--set", "k_B=700"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "l.xml is not UTF-8 text (byte 0xe9" in err, err


def test_a_log_carries_its_included_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 23, finding 5: an MJCF with a relative <include> is logged with --out (run from
    another folder), and changing the included file afterwards changes neither replay nor
    info's check."""
    import re

    from mjhop.cli import main

    text = MODEL_XML.read_text()
    option = re.search(r"<option\b.*?</option>", text, re.S)
    assert option is not None
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "option.xml").write_text(f"<mujoco>{option.group(0)}</mujoco>")
    include = '<include file="option.xml"/>'
    (tmp_path / "sub" / "main.xml").write_text(text.replace(option.group(0), include))
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "inc.mcap"
    assert main(["run", "--hops", "2", "--xml", "sub/main.xml", "--out", str(out)]) == 0
    (tmp_path / "sub" / "option.xml").write_text(
        f"<mujoco>{option.group(0).replace('1e-4', '2e-4')}</mujoco>")  # fmt: skip
    capsys.readouterr()
    assert main(["replay", str(out)]) == 0
    assert "MATCH" in capsys.readouterr().out
    assert main(["info", str(out)]) == 0
    assert "sha256 matches" in capsys.readouterr().out


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/stat").exists() and " Z " not in Path(f"/proc/{pid}/stat").read_text()


@pytest.mark.parametrize(
    "argv",
    [
        ["-m", "mjhop.cli", "batch", "--speeds", "0,0.1,0.2,0.3", "--hops", "300",
         "--workers", "2", "--out", "{tmp}/b"],
        ["-m", "mjhop.analysis.cli", "continue", "--param", "v_d", "--from", "0", "--to", "0.3",
         "--workers", "2"],
    ],
    ids=["batch", "continue"],
)  # fmt: skip
def test_sigterm_stops_the_workers_in_one_line_rc_143(argv: list[str], tmp_path: Path) -> None:
    """Issue 23, finding 7: SIGTERM ends a command with workers as Ctrl-C does: the workers
    stopped (none survives the parent), no summary written, one line, rc 143."""
    import signal
    import time

    cmd = [sys.executable, *(a.format(tmp=tmp_path) for a in argv)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path)  # fmt: skip
    deadline = time.monotonic() + 60
    kids: list[int] = []
    while time.monotonic() < deadline and len(kids) < 2 and proc.poll() is None:
        time.sleep(0.2)
        kids = _children(proc.pid)
    time.sleep(1.5)  # the workers are busy
    assert proc.poll() is None, proc.communicate()
    workers = _children(proc.pid)
    assert workers, "no worker started"
    proc.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    out, err = proc.communicate(timeout=60)
    assert time.monotonic() - t0 < 10, "the workers went on with their runs"
    assert proc.returncode == 143, err
    lines = [line for line in err.splitlines() if line.strip() and "%|" not in line]
    assert len(lines) == 1 and "terminated" in lines[-1], err
    time.sleep(0.5)
    assert not [pid for pid in workers if _alive(pid)]
    assert not (tmp_path / "b" / "summary.json").exists()


BIG = "9" * 40
SCHEDULE_FILE = str(MODEL_XML.parent / "gains_schedule.json")


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "--flush-every", "1e-15", "--out", "x.mcap"],
         "--flush-every: '1e-15' must be a number in [0.001, 10000]"),
        (["run", "--state-rate", "1e12", "--out", "x.mcap"],
         "--state-rate: '1e12' must be a number in (0, 10000]"),
        (["run", "--frame-rate", "1e12", "--out", "x.mcap"],
         "--frame-rate: '1e12' must be a number in (0, 1000]"),
        (["run", "--hops", BIG], "is not an integer in 1..100000"),
        (["run", "--hops", "1" + "0" * 400], "(401 characters)"),
        (["run", "--case", ""], "unknown case ''"),
        (["run", "--flush-every", "1"], "--flush-every needs --out"),
        (["run", "--state-rate", "10"], "--state-rate needs --out"),
        (["render", "--fps", "0", "--out", "v.gif"], "--fps: '0' must be a number in [1, 240]"),
        (["render", "--hops", BIG, "--out", "v.gif"], "is not an integer in 1..1000"),
        (["batch", "--speeds", "0:1:100000000000", "--out", "d"], "at most 10000"),
        (["batch", "--speeds", "0", "--workers", "1000", "--out", "d"],
         "--workers: 1000 must be an integer in 1.."),
    ],
)  # fmt: skip
def test_every_numeric_option_is_bounded_with_the_bound_in_the_error(
    argv: list[str], needle: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    """Issue 23, findings 9, 10, 11: each of these hung, raised or ran silently; now one line
    naming the value and the bound, rc 2, before any work."""
    from mjhop.cli import main

    monkeypatch.chdir(tmp_path)
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = int(exc.code or 0)
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and needle in err, err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["sweep", "--edge-tol=-1"], "--edge-tol: '-1' must be a number in [1e-09, 1]"),
        (["continue", "--param", "v_d", "--from", "0.2", "--to", "0.2"], "--to 0.2 equals --from"),
        (["continue", "--param", "v_d", "--from", "0", "--to", "0.2", "--p-tol", "0"],
         "--p-tol: '0' must be"),
        (["continue", "--param", "v_d", "--from", "0", "--to", "0.2", "--p-tol=-1"],
         "--p-tol: '-1' must be"),
        (["robustness", "--seed=-1"], "--seed: -1 must be an integer in 0..4294967295"),
        (["robustness", "--only", ""], "--only '' names no part"),
        (["design", "--speeds", "0:0.1:2", "--restarts=-1"],
         "--restarts: -1 must be an integer in 0..100"),
        (["chart", "--x", "v_d:0:0.1:1000000000", "--y", "P:1:2:3"], "must be at most 1000"),
        (["design", "--speeds", "0:0.1:2", "--start", SCHEDULE_FILE],
         "--start takes a gains file of one gain set"),
        (["floquet", "--speed", "1e308"], "--speed: '1e308' must be a number in [-5, 5]"),
        (["floquet", "--case", "A", "--workers", "1000"],
         "--workers: 1000 must be an integer in 1.."),
    ],
)  # fmt: skip
def test_analysis_options_are_bounded_with_the_bound_in_the_error(
    argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from mjhop.analysis.cli import main

    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = int(exc.code or 0)
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and needle in err, err


def test_floquet_with_p_sigma_0_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 23, finding 10: the orbit is not isolated without speed feedback: one line, rc 1
    (the analysis CLI's "no orbit" status), not a LinAlgError traceback."""
    from mjhop.analysis.cli import main

    assert main(["floquet", "--case", "A", "--set", "P_sigma=0"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no isolated periodic orbit" in err, err
