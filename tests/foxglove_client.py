"""A plain WebSocket client of the Foxglove SDK's server, for the live-stream tests."""

from __future__ import annotations

import json
import re
import struct
import subprocess
import sys
import time
from typing import Any

import pytest

from mjhop.runlog.schema import CHANNELS

MJHOP = [sys.executable, "-m", "mjhop.cli"]

#: The Foxglove WebSocket protocol's subprotocol as the SDK 0.30 server speaks it.
SUBPROTOCOL = "foxglove.sdk.v1"
#: Server-to-client binary opcode: a message on a subscription.
MESSAGE_DATA = 0x01


def start(argv: list[str]) -> tuple[subprocess.Popen[str], int]:
    """``mjhop ARGV`` started with its stderr read up to the line naming the live port."""
    proc = subprocess.Popen(
        [*MJHOP, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stderr is not None
    line = proc.stderr.readline()
    m = re.search(r"serving live on ws://127\.0\.0\.1:(\d+) ", line)
    assert m, line
    return proc, int(m.group(1))


def receive(port: int, topic: str, n: int) -> tuple[dict[str, Any], list[tuple[int, bytes]]]:
    """Connect, read the advertisement, subscribe to ``topic``, take ``n`` messages, close.
    Returns the advertised channels by topic and the (log time, payload) received."""
    sync_client = pytest.importorskip("websockets.sync.client")
    channels: dict[str, Any] = {}
    got: list[tuple[int, bytes]] = []
    with sync_client.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL]) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        deadline = time.monotonic() + 20
        while len(channels) < len(CHANNELS) and time.monotonic() < deadline:
            frame = ws.recv(timeout=10)
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "advertise":
                    channels.update({c["topic"]: c for c in msg["channels"]})
        subscription = {"id": 7, "channelId": channels[topic]["id"]}
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [subscription]}))
        while len(got) < n and time.monotonic() < deadline:
            frame = ws.recv(timeout=10)
            if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                assert sub == 7
                got.append((log_time, frame[13:]))
    return channels, got
