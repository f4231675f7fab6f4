"""``mjhop run --live``: the run's channels served over the Foxglove SDK's WebSocket server on
localhost, received by a plain WebSocket client; the same schemas and messages as the log."""

from __future__ import annotations

import base64
import json
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from foxglove_client import MJHOP, receive, start
from mcap.reader import make_reader

from mjhop.pacing import Pacer
from mjhop.runlog.schema import CHANNELS, STATE_TOPIC, decode_states


def _advertised_schema(channel: dict[str, Any]) -> bytes:
    if channel["schemaEncoding"] == "protobuf":
        return base64.b64decode(channel["schema"])
    return str(channel["schema"]).encode()


def test_a_live_run_is_received_on_localhost_with_the_logs_schemas_and_messages(
    tmp_path: Path,
) -> None:
    out = tmp_path / "live.mcap"
    proc, port = start(["run", "--case", "B", "--hops", "12", "--live", "--live-port", "0",
                         "--out", str(out), "--json"])  # fmt: skip
    try:
        channels, got = receive(port, STATE_TOPIC, 20)
    finally:
        stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    # one schema: every channel as the log declares it
    assert set(channels) == set(CHANNELS)
    for topic, spec in CHANNELS.items():
        ch = channels[topic]
        assert (ch["schemaName"], ch["schemaEncoding"], ch["encoding"]) == (
            spec.schema_name,
            spec.schema_encoding,
            spec.message_encoding,
        )
        assert _advertised_schema(ch) == spec.schema_data
    # the states received: decodable, consecutive, and byte for byte the log's
    assert len(got) == 20
    states = decode_states(b"".join(data for _, data in got))
    assert len(states["time"]) == 20 and states["q"].shape == (20, 6)
    assert [t for t, _ in got] == sorted(t for t, _ in got)
    with out.open("rb") as f:
        logged = {m.log_time: m.data for _, _, m in make_reader(f).iter_messages([STATE_TOPIC])}
    assert all(logged[t] == data for t, data in got)
    # the run's result is that of a run without --live
    plain = subprocess.run([*MJHOP, "run", "--case", "B", "--hops", "12", "--json"],
                           capture_output=True, text=True, check=True)  # fmt: skip
    assert json.loads(stdout) == json.loads(plain.stdout)


def test_a_live_run_without_a_file_is_paced_to_real_time(tmp_path: Path) -> None:
    t0 = time.perf_counter()
    proc, port = start(["run", "--case", "B", "--hops", "4", "--live", "--live-port", "0"])
    stdout, stderr = proc.communicate(timeout=60)
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, stderr
    assert "wrote" not in stderr and not list(tmp_path.iterdir())
    # 4 strides from the drop are about 1.1 s simulated; unpaced they take about 0.1 s
    assert wall > 1.0
    assert "fell: no" in stdout


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--live-port", "9000"], "--live-port 9000: only with --live"),
        (["--live", "--live-port", "70000"], "70000 is not a port number (0-65535"),
        (["--live", "--live-port", "x"], "'x' is not a port number"),
    ],
)
def test_live_argument_errors_are_one_line(argv: list[str], says: str) -> None:
    r = subprocess.run([*MJHOP, "run", "--hops", "1", *argv], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and says in r.stderr


def test_a_port_in_use_is_one_line() -> None:
    # about a minute of real time: still serving however slowly the second process starts
    proc, port = start(["run", "--case", "B", "--hops", "200", "--live", "--live-port", "0"])
    try:
        r = subprocess.run([*MJHOP, "run", "--hops", "1", "--live", "--live-port", str(port)],
                           capture_output=True, text=True, timeout=60)  # fmt: skip
    finally:
        proc.terminate()
        proc.communicate(timeout=60)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1
    assert f"cannot serve on 127.0.0.1:{port}" in r.stderr


def test_the_pacer_sleeps_while_ahead_and_forgets_a_long_lag() -> None:
    now = [0.0]
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        now[0] += s

    pacer = Pacer(0.5, clock=lambda: now[0], sleep=sleep)
    assert pacer.wait(1.0) == 0.0  # the first call starts the clock at t = 1
    assert pacer.wait(1.1) == pytest.approx(0.2)  # 0.1 s simulated at half speed
    now[0] += 5.0  # far behind (a slow frame, a debugger)
    assert pacer.wait(1.2) == 0.0
    assert pacer.wait(1.3) == pytest.approx(0.2)  # rebased: no rush to catch up
    with pytest.raises(ValueError, match="positive"):
        Pacer(0.0)
