"""The Foxglove SDK as a run log uses it: one ``Context`` per log, an MCAP writer on it, and
channels with mjhop's schemas on that context.

Such a channel is made by ``Context._create_channel``, the one private name of foxglove-sdk
(0.30) mjhop relies on; it is typed in the SDK's stub, and ``foxglove.Channel(...,
context=...)`` calls it inside. The public ``foxglove.Channel`` puts each channel into a
process-wide registry that closing does not empty (15 kB per log, schemas included, in a batch
worker that writes thousands), and its ``log`` dispatches on the message type (1 us per
message); the typed ``foxglove.channels.*Channel`` take a ``context=`` but carry only the
SDK's own schemas. ``tests/runlog/test_runlog.py`` checks this module against the installed SDK.
"""

from __future__ import annotations

import logging
import re
from importlib import metadata
from pathlib import Path
from typing import Any, Protocol

import foxglove
from foxglove.mcap import MCAPWriteOptions, MCAPWriter

from mjhop.runlog.schema import ChannelSpec


class SdkChannel(Protocol):
    """What a run log uses of the SDK's channel (``BaseChannel``)."""

    def log(self, msg: bytes, log_time: int | None = None) -> None:
        """Log one message.

        Parameters
        ----------
        msg
            The encoded message.
        log_time
            Its log time (ns; None: the current time).
        """
        ...

    def close(self) -> None:
        """Close the channel."""
        ...


class SdkError(RuntimeError):
    """The installed foxglove-sdk lacks what this module needs."""


#: The logger the SDK reports a sink's failed write on, one record per message logged (its
#: Rust side cannot raise from ``log``): "error logging message: McapError(Io(Os {...}))".
SINK_LOGGER = "foxglove.log_sink_set"


class SinkErrors(logging.Handler):
    """Collects the SDK's reports of failed sink writes (:data:`SINK_LOGGER`) instead of letting
    them reach stderr; the first one gives the reason of the failure the writer raises later.

    Attributes
    ----------
    first
        The first report's text, or None.
    count
        The reports collected.
    """

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.first: str | None = None
        self.count = 0

    def emit(self, record: logging.LogRecord) -> None:
        """Keep the record's text if it is the first (nothing is printed).

        Parameters
        ----------
        record
            The SDK's log record.
        """
        self.count += 1
        if self.first is None:
            self.first = record.getMessage()

    def reason(self) -> str | None:
        """The operating system's reason in the first report (``"No space left on device"``),
        else the report itself; None if there was none.

        Returns
        -------
        str or None
            The reason.
        """
        if self.first is None:
            return None
        found = re.search(r'message: "([^"]+)"|error: (.+?) \(os error \d+\)', self.first)
        if found:
            return found.group(1) or found.group(2)
        return self.first.removeprefix("error logging message: ")


def capture_sink_errors() -> SinkErrors:
    """Start collecting the SDK's sink-write reports (they no longer reach stderr).

    Returns
    -------
    SinkErrors
        The handler; give it to :func:`release_sink_errors` when the writer is closed.
    """
    handler = SinkErrors()
    logger = logging.getLogger(SINK_LOGGER)
    logger.addHandler(handler)
    logger.propagate = False
    return handler


def release_sink_errors(handler: SinkErrors) -> None:
    """Stop collecting with ``handler`` (the logger propagates again when no handler is left).

    Parameters
    ----------
    handler
        From :func:`capture_sink_errors`.
    """
    logger = logging.getLogger(SINK_LOGGER)
    logger.removeHandler(handler)
    if not logger.handlers:
        logger.propagate = True


def open_mcap(path: Path, options: MCAPWriteOptions) -> tuple[foxglove.Context, MCAPWriter]:
    """A new context and an MCAP writer on it (overwriting ``path``); checks first that
    channels can be made on it, so that no file is opened that could not be written.

    Parameters
    ----------
    path
        The MCAP file (overwritten if it exists).
    options
        The MCAP writer's options.

    Returns
    -------
    context : foxglove.Context
        The new context.
    writer : foxglove.mcap.MCAPWriter
        The MCAP writer on it.

    Raises
    ------
    SdkError
        The installed foxglove-sdk cannot make channels on a context.
    """
    context = foxglove.Context()
    _channel_factory(context)
    writer = foxglove.open_mcap(path, allow_overwrite=True, context=context, writer_options=options)
    return context, writer


def new_context() -> foxglove.Context:
    """A new context with no sink yet (a live run without a file); checks, as
    :func:`open_mcap` does, that channels can be made on it.

    Returns
    -------
    foxglove.Context
        The new context.

    Raises
    ------
    SdkError
        The installed foxglove-sdk cannot make channels on a context.
    """
    context = foxglove.Context()
    _channel_factory(context)
    return context


#: Where a live run is served: the local machine only (Foxglove connects to
#: ``ws://127.0.0.1:PORT``).
LIVE_HOST = "127.0.0.1"
#: Foxglove's default WebSocket port.
LIVE_PORT = 8765


def start_live(context: foxglove.Context, port: int = LIVE_PORT) -> foxglove.WebSocketServer:
    """The Foxglove SDK's WebSocket server on ``context``, bound to :data:`LIVE_HOST`: it
    advertises the context's channels, with their schemas, to every client that connects.

    Parameters
    ----------
    context
        The context whose channels are served (the run log's, if the run is also logged).
    port
        The TCP port; 0 picks a free one (the server's ``port()`` says which).

    Returns
    -------
    foxglove.WebSocketServer
        The running server; ``stop()`` it when the run ends.

    Raises
    ------
    OSError
        If the port cannot be bound (in use, or not allowed).
    """
    try:
        return foxglove.start_server(
            name="mjhop", host=LIVE_HOST, port=port, context=context, session_id="mjhop"
        )
    except RuntimeError as exc:  # "FoxgloveError: IO error: Address already in use (os error 98)"
        reason = re.sub(r" \(os error \d+\)$", "", str(exc).removeprefix("FoxgloveError: "))
        raise OSError(f"cannot serve on {LIVE_HOST}:{port}: {reason}") from None


def create_channel(context: foxglove.Context, topic: str, spec: ChannelSpec) -> SdkChannel:
    """A channel on ``context`` only, with ``spec``'s schema and message encoding.

    Parameters
    ----------
    context
        The context the channel belongs to.
    topic
        The channel's topic.
    spec
        Its schema and message encoding.

    Returns
    -------
    SdkChannel
        The channel.

    Raises
    ------
    SdkError
        The installed foxglove-sdk cannot make such a channel.
    """
    schema = foxglove.Schema(
        name=spec.schema_name, encoding=spec.schema_encoding, data=spec.schema_data
    )
    make = _channel_factory(context)
    try:
        channel: SdkChannel = make(topic, message_encoding=spec.message_encoding, schema=schema)
    except TypeError as exc:
        raise SdkError(
            _changed(f"Context._create_channel(topic, message_encoding=, schema=) ({exc})")
        ) from None
    return channel


def _channel_factory(context: foxglove.Context) -> Any:
    make = getattr(context, "_create_channel", None)
    if make is None:
        raise SdkError(_changed("Context._create_channel is gone"))
    return make


def _changed(what: str) -> str:
    version = metadata.version("foxglove-sdk")
    return (
        f"foxglove-sdk {version}: {what}; mjhop.runlog.sdk needs it to give a channel its own "
        "context: install foxglove-sdk 0.30 (pyproject.toml) or adapt mjhop/runlog/sdk.py"
    )
