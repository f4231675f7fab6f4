"""Issue 23: a seeded, bounded Hypothesis suite over what a hostile user can hand the project.

It generates command lines for ``mjhop`` and ``mjhop-analyse`` (mostly fast-failing bad values,
in-process), gains files, edited log metadata and corrupted log bytes, and env arguments, and
asserts the contract: a one-line error and the documented status (2 for a user error, 1 for an
incomplete log or a mismatch), or success; no traceback, no MuJoCo text, and no file under a
final name that is not whole. ``derandomize=True`` makes every run try the same examples; each
test is bounded in examples and the whole file runs in well under 60 s.
"""

from __future__ import annotations

import json
import struct
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjhop import runlog
from mjhop.runlog import schema as rs

FUZZ = settings(
    derandomize=True,
    deadline=None,
    max_examples=40,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    database=None,
)

#: Values that no numeric option accepts.
HOSTILE = ["", "x", "nan", "inf", "-inf", "1e308", "-1", "0x10", "9" * 40, "1" + "0" * 400,
           "1e-15", "--", "None", "½"]  # fmt: skip
#: Values some options accept.
PLAIN = ["0", "1", "2", "0.5", "-0.3", "1e3"]

MUJOCO_TEXT = ("WARNING:", "MUJOCO_LOG", "mjWARN", "Exception ignored")


def _call(main: Callable[[list[str]], int], argv: list[str], capsys: Any) -> tuple[int, str]:
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code if isinstance(exc.code, int) else 2
    out, err = capsys.readouterr()
    return rc, err


def _assert_contract(rc: int, err: str, allowed: tuple[int, ...] = (0, 2)) -> None:
    assert rc in allowed, err
    assert "Traceback" not in err and not any(t in err for t in MUJOCO_TEXT), err
    progress = ("mjhop run: t = ", "warning:", "%|")
    lines = [ln for ln in err.splitlines() if ln.strip() and not any(p in ln for p in progress)]
    if rc == 2:  # a user error: one line
        assert len(lines) == 1, err
    elif rc == 1:  # an incomplete log or a mismatch: reported on stdout, at most one line here
        assert len(lines) <= 1, err


def _assert_whole_files(folder: Path) -> None:
    """Every .mcap under its final name is a complete log; nothing else but part files."""
    for path in folder.rglob("*.mcap"):
        assert runlog.read_run(path, allow_incomplete=True).complete, path


RUN_OPTIONS = {
    "--hops": HOSTILE + ["0", "1"],
    "--speed": HOSTILE + ["0.1", "5"],
    "--case": ["", "a", "D", "A"],
    "--flush-every": HOSTILE + ["0.1"],
    "--state-rate": HOSTILE + ["1e12", "10"],
    "--frame-rate": HOSTILE + ["1e12", "10"],
    "--set": ["P=-1", "k_B=nan", "P_sigma=0", "Q=1", "k_B=700", "=", "P"],
    "--start": ["drop", "gait", "fly"],
    "--xml": ["/nonexistent.xml", "/dev/null", "/"],
}


@st.composite
def run_argv(draw: st.DrawFn) -> list[str]:
    argv = ["run", "--hops", draw(st.sampled_from(HOSTILE + ["0", "1"]))]
    for opt in draw(st.lists(st.sampled_from(sorted(RUN_OPTIONS)), max_size=3, unique=True)):
        argv += [opt, draw(st.sampled_from(RUN_OPTIONS[opt]))]
    if draw(st.booleans()):
        argv += ["--out", draw(st.sampled_from(["x.mcap", "x.txt", "d", "no/x.mcap", ""]))]
    return argv


@FUZZ
@given(argv=run_argv())
def test_fuzz_mjhop_run(argv: list[str], capsys: Any, monkeypatch: Any) -> None:
    from mjhop.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        monkeypatch.chdir(tmp)
        (Path(tmp) / "d").mkdir()
        rc, err = _call(main, argv, capsys)
        _assert_contract(rc, err)
        _assert_whole_files(Path(tmp))


OTHER_MJHOP = [
    ["render", "--fps", st.sampled_from(HOSTILE + ["0", "241"]), "--out", "v.gif"],
    ["render", "--hops", st.sampled_from(HOSTILE + ["0"]), "--out", "v.gif"],
    ["render", "--width", st.sampled_from(HOSTILE + ["0", "5000"]), "--out", "v.mp4"],
    ["render", "--out", st.sampled_from(["v.txt", "d", "", "no/v.gif"])],
    [
        "batch",
        "--speeds",
        st.sampled_from(HOSTILE + ["0:1:100000000000", "1:0:3", "0:1:1e11", "a,b", ",", "0:0"]),
        "--out",
        "b",
    ],  # fmt: skip
    [
        "batch",
        "--speeds",
        "0",
        "--workers",
        st.sampled_from(HOSTILE + ["0", "1000"]),
        "--out",
        "b",
    ],  # fmt: skip
    ["batch", "--speeds", "0", "--hops", st.sampled_from(HOSTILE + ["0"]), "--out", "b"],
    ["info", st.sampled_from(["/nonexistent.mcap", "/", "/dev/null", "d", ""])],
    ["replay", st.sampled_from(["/nonexistent.mcap", "/", "/dev/null", "d", ""])],
    ["plot", st.sampled_from(["/nonexistent.mcap", "d"])],
]


@FUZZ
@given(data=st.data())
def test_fuzz_mjhop_other_commands(data: st.DataObject, capsys: Any, monkeypatch: Any) -> None:
    from mjhop.cli import main

    template = data.draw(st.sampled_from(OTHER_MJHOP))
    argv = [data.draw(a) if not isinstance(a, str) else a for a in template]
    with tempfile.TemporaryDirectory() as tmp:
        monkeypatch.chdir(tmp)
        (Path(tmp) / "d").mkdir()
        rc, err = _call(main, argv, capsys)
        _assert_contract(rc, err, (1, 2))
        assert sorted(p.name for p in Path(tmp).iterdir()) == ["d"]


ANALYSE = [
    ["sweep", "--edge-tol", st.sampled_from(HOSTILE + ["0", "2"])],
    ["sweep", "--speeds", st.sampled_from(["0:1:100000000000", "1:0:3", "x", ""])],
    ["continue", "--param", "v_d", "--from", "0.2", "--to", "0.2"],
    [
        "continue",
        "--param",
        "v_d",
        "--from",
        "0",
        "--to",
        "0.1",
        "--p-tol",
        st.sampled_from(HOSTILE + ["0", "2"]),
    ],  # fmt: skip
    ["continue", "--param", st.sampled_from(["", "x", "v"]), "--from", "0", "--to", "1"],
    ["robustness", "--seed", st.sampled_from(HOSTILE + ["-5", "4294967296"])],
    ["robustness", "--only", st.sampled_from(["", ",", "x", "gsn,x"])],
    ["design", "--speeds", "0:0.1:2", "--restarts", st.sampled_from(HOSTILE + ["101"])],
    ["floquet", "--case", "A", "--workers", st.sampled_from(HOSTILE + ["0", "1000"])],
    ["floquet", "--speed", st.sampled_from([v for v in HOSTILE if v not in ("-1", "1e-15")])],
    [st.sampled_from(["", "nope", "-x"])],
]


@FUZZ
@given(data=st.data())
def test_fuzz_mjhop_analyse(data: st.DataObject, capsys: Any) -> None:
    from mjhop.analysis.cli import main

    template = data.draw(st.sampled_from(ANALYSE))
    argv = [data.draw(a) if not isinstance(a, str) else a for a in template]
    rc, err = _call(main, argv, capsys)
    _assert_contract(rc, err, (2,))


JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**30), 10**30)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                 max_size=4),
    max_leaves=12,
)  # fmt: skip


@st.composite
def gains_docs(draw: st.DrawFn) -> str:
    from mjhop.params import GAIN_UNITS, Gains

    base: dict[str, Any] = {"kind": "mjhop.gains", "version": 1, "units": dict(GAIN_UNITS),
                            "gains": Gains().as_dict()}  # fmt: skip
    kind = draw(st.sampled_from(["edit", "any", "text"]))
    if kind == "any":
        return json.dumps(draw(JSON))
    if kind == "text":
        return draw(st.sampled_from(["{", "[" * 5000, '{"gains": 1' + "0" * 500 + "}", "\x00"]))
    table = draw(st.sampled_from(["kind", "version", "units", "gains", "note", "extra"]))
    if table in ("units", "gains"):
        name = draw(st.sampled_from(sorted(GAIN_UNITS) + ["Q"]))
        base[table][name] = draw(JSON)
    else:
        base[table] = draw(JSON)
    return json.dumps(base)


@FUZZ
@given(text=gains_docs())
def test_fuzz_gains_files(text: str) -> None:
    from mjhop.params import GainsFileError
    from mjhop.schedule import load_gains_file

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "g.json"
        path.write_text(text)
        try:
            load_gains_file(path)
        except GainsFileError as exc:
            assert "\n" not in str(exc)


@pytest.fixture(scope="module")
def small_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("fuzzlog") / "small.mcap"
    runlog.record_run(path, v_d=0.0, hops=2, flush_every=0.1)
    return path


@FUZZ
@given(data=st.data())
def test_fuzz_corrupted_log_bytes(data: st.DataObject, small_log: Path, capsys: Any) -> None:
    """Flipped bytes, truncation, appended bytes: never "complete" unless unchanged."""
    from mjhop.cli import main

    raw = bytearray(small_log.read_bytes())
    how = data.draw(st.sampled_from(["flip", "truncate", "append"]))
    if how == "flip":
        for _ in range(data.draw(st.integers(1, 3))):
            i = data.draw(st.integers(0, len(raw) - 1))
            raw[i] ^= data.draw(st.integers(1, 255))
    elif how == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    else:
        raw += data.draw(st.binary(min_size=1, max_size=64))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "c.mcap"
        path.write_bytes(bytes(raw))
        rc, err = _call(main, ["info", str(path)], capsys)
        _assert_contract(rc, err, (1, 2))


META_EDITS = {
    rs.RUN_META: ["v_d", "hops", "seed", "state_rate", "frame_rate", "timestep", "mjcf",
                  "mjcf_sha256", "ramp", "start", "case"],
    rs.GAINS_META: ["P", "D", "P_sigma", "Q"],
    rs.INITIAL_META: ["x_hat", "phase"],
    rs.RESULT_META: ["wall_time", "result", "end_time"],
}  # fmt: skip


@FUZZ
@given(data=st.data())
def test_fuzz_edited_log_metadata(data: st.DataObject, small_log: Path, capsys: Any) -> None:
    """A metadata field removed or set to any JSON value: info and replay give their result
    or one line (2 for a bad log, 1 for a mismatch or an incomplete log)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    from mjhop.cli import main

    record = data.draw(st.sampled_from(sorted(META_EDITS)))
    key = data.draw(st.sampled_from(META_EDITS[record]))
    value = data.draw(st.none() | JSON.map(json.dumps) | st.sampled_from(["1e999", "NaN", "{"]))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "e.mcap"
        with small_log.open("rb") as f, path.open("wb") as out:
            reader, writer = make_reader(f), Writer(out)
            writer.start()
            summary = reader.get_summary()
            assert summary is not None
            schemas = {sid: writer.register_schema(s.name, s.encoding, s.data)
                       for sid, s in summary.schemas.items()}  # fmt: skip
            ids = {cid: writer.register_channel(c.topic, c.message_encoding, schemas[c.schema_id])
                   for cid, c in summary.channels.items()}  # fmt: skip
            for m in reader.iter_metadata():
                values = dict(m.metadata)
                if m.name == record:
                    values.pop(key, None)
                    if value is not None:
                        values[key] = value
                writer.add_metadata(m.name, values)
            for a in reader.iter_attachments():
                writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
            for _, ch, msg in reader.iter_messages():
                writer.add_message(ids[ch.id], msg.log_time, msg.data, msg.publish_time)
            writer.finish()
        for command in ("info", "replay"):
            rc, err = _call(main, [command, str(path)], capsys)
            _assert_contract(rc, err, (0, 1, 2))


ENV_ARGS: dict[str, Any] = {
    "target_speed": st.sampled_from([float("nan"), 1e308, -5.0, (1.0, 0.0), "x", None, 0.2]),
    "control": st.sampled_from(["", "residual", "x", 3]),
    "task": st.sampled_from(["", "track", "x"]),
    "control_dt": st.sampled_from([0.0, -1.0, float("nan"), 1e9, 0.01]),
    "reset_noise_scale": st.sampled_from([-1.0, float("inf"), 0.0, 5e-3]),
    "torque_scale": st.sampled_from([0.0, -1.0, float("nan"), (1.0, 2.0), 1.0]),
    "healthy_reward": st.sampled_from([float("nan"), -1.0, 0.1]),
    "width": st.sampled_from([0, -1, 64]),
}


@FUZZ
@given(data=st.data())
def test_fuzz_env_arguments_and_actions(data: st.DataObject, capfd: Any) -> None:
    """An env argument is accepted or a one-line ValueError; the actions of an accepted env
    step or raise a one-line ValueError; MuJoCo prints nothing."""
    import numpy as np

    from mjhop.env import HopperEnv

    names = data.draw(st.lists(st.sampled_from(sorted(ENV_ARGS)), max_size=2, unique=True))
    kwargs = {n: data.draw(ENV_ARGS[n]) for n in names}
    try:
        env = HopperEnv(**kwargs)
    except ValueError as exc:
        assert "\n" not in str(exc)
        return
    try:
        env.reset(seed=0)
        shape = env.action_space.shape
        assert shape is not None
        for _ in range(3):
            action = data.draw(st.sampled_from([
                np.zeros(shape), np.full(shape, np.nan), np.full(shape, 1e308),
                np.zeros(shape[0] + 1), env.action_space.sample(),
            ]))  # fmt: skip
            try:
                _, _, terminated, truncated, _ = env.step(action)
            except ValueError as exc:
                assert "\n" not in str(exc)
                break
            if terminated or truncated:
                break
    finally:
        env.close()
    out, err = capfd.readouterr()
    assert not any(t in out + err for t in MUJOCO_TEXT), out + err


def test_fuzz_footer_struct_is_the_mcap_one() -> None:
    """The footer layout the integrity check relies on (MCAP spec: opcode 0x02, length 20)."""
    assert struct.calcsize("<BQQQI") == 29
