"""Recording every message of a vehicle's topics into MCAP (and, optionally, Foxglove live).

Each topic is an MCAP channel with ``message_encoding = "json"`` and its JSON Schema
(:data:`hybridauv.runtime.messages.SCHEMAS`, ``encoding = "jsonschema"``), so Foxglove
opens the file and plots any field out of the box. ``log_time`` is the recorder's
receipt time (ns since the UNIX epoch), ``publish_time`` the message's ``stamp`` (ns of
the sender's clock). The file is written under a temporary name and renamed when closed.

The recorder also keeps what it received in memory, with its monotonic receipt time, for
the analysis of the run (:mod:`hybridauv.sil.session`).
"""

from __future__ import annotations

import json
import os
import tempfile
import threading
import time
from pathlib import Path

from ..runtime.messages import KINDS, SCHEMAS, MessageError, decode, topic


class Recorder:
    """Receives ``(kind, payload)`` (any thread), writes MCAP, keeps decoded messages.

    Parameters
    ----------
    path : Path
        The MCAP file (written as ``.<name>.*.tmp`` until :meth:`close`).
    node_id : str
        The vehicle id of the topics (channel names are the Zenoh keys).
    live_port : int, optional
        Also serve the channels over the Foxglove WebSocket protocol (``foxglove-sdk``) on
        this port of 127.0.0.1.
    """

    def __init__(self, path: Path, node_id: str, live_port: int | None = None):
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, self._tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        self._file = os.fdopen(fd, "wb")
        self._writer = Writer(self._file)
        self._writer.start(profile="", library="hybridauv")
        self._channels = {}
        for kind in KINDS:
            schema = self._writer.register_schema(name=SCHEMAS[kind]["title"], encoding="jsonschema",
                                                  data=json.dumps(SCHEMAS[kind]).encode())
            self._channels[kind] = self._writer.register_channel(topic=topic(node_id, kind), message_encoding="json",
                                                                 schema_id=schema)
        self._lock = threading.Lock()
        self.messages: dict[str, list[tuple[float, dict]]] = {k: [] for k in KINDS}
        self.refused = 0
        self._closed = False
        self._live = None if live_port is None else _LiveView(node_id, live_port)

    def receive(self, kind: str, payload: bytes) -> None:
        arrived, wall_ns = time.monotonic(), time.time_ns()
        if kind not in self._channels:
            return
        try:
            msg = decode(kind, payload)
        except MessageError:
            with self._lock:
                self.refused += 1
            return
        with self._lock:
            if self._closed:
                return
            self._writer.add_message(channel_id=self._channels[kind], log_time=wall_ns, data=payload,
                                     publish_time=max(0, int(msg["stamp"] * 1e9)), sequence=msg["seq"] & 0xFFFFFFFF)
            self.messages[kind].append((arrived, msg))
        if self._live is not None:
            self._live.log(kind, payload)

    def close(self) -> Path:
        """Finish the file and move it to its name (fsync first)."""
        with self._lock:
            if self._closed:
                return self.path
            self._closed = True
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            os.replace(self._tmp, self.path)
        if self._live is not None:
            self._live.stop()
        return self.path

    def discard(self) -> None:
        """Abandon the recording (no file left behind)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._file.close()
            os.unlink(self._tmp)
        if self._live is not None:
            self._live.stop()


class _LiveView:
    """The same channels over the Foxglove WebSocket protocol (optional ``foxglove-sdk``)."""

    def __init__(self, node_id: str, port: int):
        try:
            import foxglove
        except ImportError:
            from ..core.errors import ConfigError

            raise ConfigError("--foxglove needs the optional foxglove-sdk: pip install 'hybridauv[foxglove]'") from None
        self._server = foxglove.start_server(host="127.0.0.1", port=port)
        self._channels = {k: foxglove.Channel(topic(node_id, k), schema=SCHEMAS[k], message_encoding="json")
                          for k in KINDS}

    def log(self, kind: str, payload: bytes) -> None:
        self._channels[kind].log(payload)

    def stop(self) -> None:
        self._server.stop()
