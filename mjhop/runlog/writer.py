"""An MCAP file with a run log's channels (:data:`~mjhop.runlog.schema.CHANNELS`), written
with the Foxglove SDK's writer (Rust): chunked, lz4.

The SDK writes a message in 1.2 us, against 7 us for the ``mcap`` package's Python ``Writer``,
which alone made a 1 kHz state log cost 0.2 of the simulation's time (bench/bench_log.py); the
``mcap`` package reads the files. The SDK reports a failed write (disk full, file too large) as
a RuntimeError at the next flush or metadata write (messages are written with their chunk); it
is raised as an ``OSError`` naming the file, and ``failed`` stays set: the file takes no more
writes. A chunk written while a message is logged cannot raise: the SDK logs the failure, for
every message after it too, which the writer collects (:class:`~mjhop.runlog.sdk.SinkErrors`)
rather than print, and names in the error (``No space left on device``).
"""

from __future__ import annotations

import contextlib
import re
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from foxglove.mcap import MCAPCompression, MCAPWriteOptions, MCAPWriter
from foxglove.websocket import WebSocketServer

from mjhop.runlog import sdk
from mjhop.runlog.schema import CHANNELS, STATE_SIZE, STATE_TOPIC, dumps, encode_states

#: Chunks are closed at every flush; this only bounds a chunk if flushes are rare.
CHUNK_SIZE = 4 << 20
#: lz4. On the case-A run of bench/bench_log.py: 0.25 MB per simulated second, against 0.23
#: with zstd level 1 and 0.35 uncompressed; the logged run executes 1.161 times the
#: instructions of the plain run, against 1.174 with zstd and 1.135 uncompressed.
COMPRESSION = MCAPCompression.Lz4


class StateBatch:
    """``mjhop.State`` messages of sampler ``rows``, encoded together, published in order:
    :meth:`publish` writes the next n, from ``next`` on.

    Parameters
    ----------
    log
        The state channel's ``log(data, log_time in ns)``.
    rows
        Sampler rows (time first), shape (N, 22) (:func:`~mjhop.runlog.schema.encode_states`).
    """

    def __init__(self, log: Callable[[bytes, int], None], rows: np.ndarray) -> None:
        self.next, self._log = 0, log
        self._data, self._times = encode_states(rows)

    def publish(self, n: int) -> None:
        """Write the next ``n`` messages, in order, at their rows' times.

        Parameters
        ----------
        n
            How many messages to write (fewer if fewer are left).
        """
        start, end, size = self.next, self.next + n, STATE_SIZE
        messages = [self._data[i : i + size] for i in range(start * size, end * size, size)]
        deque(map(self._log, messages, self._times[start:end]), maxlen=0)  # no loop in Python
        self.next = end


class LogWriter:
    """The MCAP file ``path`` with every channel of :data:`CHANNELS`; a context manager that
    writes the summary and closes the file. The SDK context is kept with it: dropping the
    context closes its channels.

    With ``live_port`` the same context is also served by the SDK's WebSocket server
    (:func:`~mjhop.runlog.sdk.start_live`): the file and the live stream get the same channels,
    schemas and messages. ``path`` None: no file (a live run only; metadata and attachments,
    which the WebSocket protocol does not carry, are dropped).

    Parameters
    ----------
    path
        The MCAP file, overwritten (None: no file).
    live_port
        Serve the channels live on this TCP port too (None: no server; 0: a free port).

    Raises
    ------
    OSError
        Naming the file if it cannot be written, or if the live port cannot be bound.
    mjhop.runlog.sdk.SdkError
        The installed foxglove-sdk cannot make the channels.
    """

    def __init__(self, path: Path | None, live_port: int | None = None) -> None:
        self.path = path
        self.failed = False
        self.writer: MCAPWriter | None = None
        self.server: WebSocketServer | None = None
        self._sink_errors: sdk.SinkErrors | None = None
        options = MCAPWriteOptions(
            compression=COMPRESSION,
            chunk_size=CHUNK_SIZE,
            compression_threads=0,  # single-threaded: deterministic and no extra cores
            profile="",
        )
        if path is None:
            self.context = sdk.new_context()
        else:
            try:
                self.context, self.writer = sdk.open_mcap(path, options)
            except OSError as exc:  # "No such file or directory (os error 2)"
                reason = exc.strerror or re.sub(r" \(os error \d+\)$", "", str(exc))
                raise OSError(f"cannot write {path}: {reason}") from None
            self._sink_errors = sdk.capture_sink_errors()
        if live_port is not None:
            try:
                self.server = sdk.start_live(self.context, live_port)
            except OSError:
                if self.writer is not None:
                    self.writer.close()
                self._release()
                raise
        self.channels = {
            topic: sdk.create_channel(self.context, topic, spec) for topic, spec in CHANNELS.items()
        }
        #: topic -> log(data, log_time in ns)
        self.publish: dict[str, Callable[[bytes, int], None]] = {
            topic: ch.log for topic, ch in self.channels.items()
        }

    def message(self, topic: str, t: float, payload: dict[str, Any]) -> None:
        """A JSON message at simulated time t.

        Parameters
        ----------
        topic
            A topic of :data:`CHANNELS` with JSON messages.
        t
            Simulated time (s), the message's log time.
        payload
            The message (:func:`~mjhop.runlog.schema.dumps` encodes it).
        """
        self.write(topic, t, dumps(payload))

    def write(self, topic: str, t: float, data: bytes) -> None:
        """An encoded message at simulated time t.

        Parameters
        ----------
        topic
            A topic of :data:`CHANNELS`.
        t
            Simulated time (s), the message's log time.
        data
            The message, encoded as the channel's message encoding says.
        """
        self.publish[topic](data, round(t * 1e9))

    def states(self, rows: np.ndarray) -> StateBatch:
        """``mjhop.State`` messages of sampler rows (time first), encoded together, to be
        published in order.

        Parameters
        ----------
        rows
            Sampler rows (time first), shape (N, 22).

        Returns
        -------
        StateBatch
            The encoded messages, to publish with :meth:`StateBatch.publish`.
        """
        return StateBatch(self.publish[STATE_TOPIC], rows)

    def metadata(self, name: str, values: dict[str, Any]) -> None:
        """A metadata record; the values as JSON texts (nothing without a file).

        Parameters
        ----------
        name
            The record's name (``mjhop.run``, ``mjhop.gains``, ...).
        values
            Key -> a JSON-serializable value.

        Raises
        ------
        OSError
            Naming the file, if the write fails (then ``failed`` is set).
        """
        if self.writer is None:
            return
        with self._writing():
            self.writer.write_metadata(name, {k: dumps(v).decode() for k, v in values.items()})

    def attach(self, name: str, media_type: str, data: bytes) -> None:
        """An attachment, at log time 0 (nothing without a file).

        Parameters
        ----------
        name
            The attachment's name (the MJCF's file name).
        media_type
            Its media type.
        data
            Its bytes.

        Raises
        ------
        OSError
            Naming the file, if the write fails (then ``failed`` is set).
        """
        if self.writer is None:
            return
        with self._writing():
            self.writer.attach(
                log_time=0, create_time=0, name=name, media_type=media_type, data=data
            )

    def flush(self) -> None:
        """Close the open chunk and flush the file.

        Raises
        ------
        OSError
            Naming the file, if the write fails (then ``failed`` is set).
        """
        if self.writer is None:
            return
        with self._writing():
            self.writer.flush()

    @contextlib.contextmanager
    def _writing(self) -> Iterator[None]:
        try:
            yield
        except RuntimeError as exc:  # "FoxgloveError: MCAP error: I/O error from writing..."
            self.failed = True
            reason = str(exc).removeprefix("FoxgloveError: ").removeprefix("MCAP error: ")
            logged = None if self._sink_errors is None else self._sink_errors.reason()
            raise OSError(f"cannot write {self.path}: {logged or reason}") from None

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: Any) -> None:
        """Write the summary and close the file (also after an error: then a failure to close
        does not hide that error), then the channels."""
        try:
            if self.writer is not None:
                with self._writing():
                    self.writer.close()
        except OSError:
            if exc_type is None:
                raise
        finally:
            if self.server is not None:
                self.server.stop()
            for channel in self.channels.values():
                channel.close()
            self._release()

    def _release(self) -> None:
        """Stop collecting the SDK's sink-write reports (after the file is closed)."""
        if self._sink_errors is not None:
            sdk.release_sink_errors(self._sink_errors)
            self._sink_errors = None
