"""Recording every message of a vehicle's topics into MCAP (and, optionally, Foxglove live).

The channels are those of :class:`hybridauv.sil.channels.ChannelSet`: each topic with
``message_encoding = "json"`` and its JSON Schema (``encoding = "jsonschema"``), plus the
vehicle's pose in Foxglove's ``foxglove.FrameTransform`` and ``foxglove.PoseInFrame`` and
the reference in use; the live view (``live_port``) serves the same channels. ``log_time``
is the message's ``stamp`` (ns; simulated time in ``sil``), so Foxglove's timeline is the
run's time; ``publish_time`` is the recorder's receipt time, ns since the UNIX epoch: the
wall clock when the recorder started plus the monotonic time since, so it never steps (an
NTP correction during the run does not move a latency computed from it). A ``metadata`` record named ``hybridauv`` says what was run (``metadata``). The
file is written as ``<name>.partial`` (beside it, not hidden), given the mode a plain
``open`` would (0666 minus the umask) and renamed when closed; it is written in small
chunks, so after a ``kill -9`` the finished prefix of a ``.partial`` file reads with any
MCAP reader (streaming: it has no summary).

The recorder streams: each message goes to the writer as it arrives and nothing decoded is
kept, so its memory is bounded (one unfinished chunk and the chunk index, ~100 bytes per
32 KiB chunk) however long the run. The analysis reads the finished file back
(:mod:`hybridauv.sil.readback`).
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

from ..runtime.messages import KINDS, MessageError, decode
from ..core.files import current_umask
from .channels import ChannelSet, LiveView

__all__ = ["CHUNK_BYTES", "Recorder"]


#: Bytes per MCAP chunk: what a kill -9 may lose (~1.5 s of a SIL run at 20x).
CHUNK_BYTES = 32 * 1024


class Recorder:
    """Receives ``(kind, payload)`` (any thread) and writes it to MCAP as it comes (module doc).

    Parameters
    ----------
    path : Path
        The MCAP file (written as ``<name>.partial`` until :meth:`close`).
    node_id : str
        The vehicle id of the topics (channel names are the Zenoh keys).
    live_port : int, optional
        Also serve the channels over the Foxglove WebSocket protocol (``foxglove-sdk``) on
        this port of 127.0.0.1.
    metadata : dict, optional
        The ``hybridauv`` metadata record (values written as strings).
    """

    def __init__(self, path: Path, node_id: str, live_port: int | None = None, metadata: dict | None = None):
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(self.path.name + ".partial")
        self._file = open(self._tmp, "wb")
        self._writer = Writer(self._file, chunk_size=CHUNK_BYTES)
        self._writer.start(profile="", library="hybridauv")
        if metadata:
            self._writer.add_metadata("hybridauv", {k: str(v) for k, v in metadata.items()})
        self.channel_set = ChannelSet(node_id)
        self._channels = {}
        for key, channel in self.channel_set.channels.items():
            schema = self._writer.register_schema(name=channel.schema_name, encoding="jsonschema",
                                                  data=channel.schema_bytes)
            self._channels[key] = self._writer.register_channel(topic=channel.topic, message_encoding="json",
                                                                schema_id=schema)
        self._sequence = dict.fromkeys(self._channels, 0)
        self._lock = threading.Lock()
        self._wall0_ns, self._monotonic0_ns = time.time_ns(), time.monotonic_ns()
        self.refused = 0
        self.written = 0  # MCAP messages written (all channels)
        self.latest_stamp = 0.0  # s, the latest stamp recorded (simulated time in sil: the run's progress)
        self._closed = False
        self._live = None if live_port is None else LiveView(self.channel_set, live_port)

    def receive(self, kind: str, payload: bytes) -> None:
        wall_ns = self._wall0_ns + (time.monotonic_ns() - self._monotonic0_ns)
        if kind not in KINDS:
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
            outputs = self.channel_set.outputs(kind, msg, payload)
            for key, data, stamp in outputs:
                self._writer.add_message(channel_id=self._channels[key], log_time=max(0, int(round(stamp * 1e9))),
                                         data=data, publish_time=wall_ns, sequence=self._sequence[key])
                self._sequence[key] = (self._sequence[key] + 1) & 0xFFFFFFFF
                self.written += 1
            self.latest_stamp = max(self.latest_stamp, msg["stamp"])
        if self._live is not None:
            for key, data, stamp in outputs:
                self._live.log(key, data, stamp)

    def close(self) -> Path:
        """Finish the file and move it to its name (fsync first)."""
        with self._lock:
            if self._closed:
                return self.path
            self._closed = True
            self._writer.finish()
            self._file.flush()
            os.chmod(self._tmp, 0o666 & ~current_umask())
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
