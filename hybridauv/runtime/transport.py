"""Zenoh transport of the onboard messages: a thin layer over ``eclipse-zenoh``.

A session is a Zenoh *peer* with explicit endpoints only: it listens where ``listen``
says and connects where ``connect`` says (``tcp/127.0.0.1:7447``); multicast and gossip
scouting are off, so two nodes find each other only through the endpoints given. Peers do
not route for each other: a third session (a recorder) connects to every node it records.
"""

from __future__ import annotations

import json
import re
import socket
import threading

from ..core.errors import ConfigError
from .messages import MAX_MESSAGE_BYTES, encode, topic

__all__ = ["check_endpoint", "session_config", "open_session", "report_unreachable", "free_tcp_port", "Link"]

_ENDPOINT = re.compile(r"^(tcp|udp|quic|tls|ws|unixsock-stream)/.+$")


def check_endpoint(endpoint: str) -> str:
    """A Zenoh endpoint ``proto/address:port`` (ConfigError otherwise)."""
    if not _ENDPOINT.match(endpoint):
        raise ConfigError(f"endpoint '{endpoint}': expected PROTOCOL/ADDRESS:PORT, e.g. tcp/127.0.0.1:7447")
    return endpoint


def session_config(listen=(), connect=()):
    """A peer configuration with only the given endpoints (no scouting)."""
    import zenoh

    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps([check_endpoint(e) for e in listen]))
    cfg.insert_json5("connect/endpoints", json.dumps([check_endpoint(e) for e in connect]))
    # keep retrying a connect endpoint that is not up yet (the other node may start later)
    cfg.insert_json5("connect/timeout_ms", "-1")
    cfg.insert_json5("connect/exit_on_failure", "false")
    return cfg


def open_session(listen=(), connect=()):
    """An open Zenoh session (see :func:`session_config`)."""
    import zenoh

    try:
        return zenoh.open(session_config(listen, connect))
    except zenoh.ZError as err:
        reason = re.sub(r" at \S+\.rs:\d+\.?", "", str(err))  # drop the Rust source locations
        raise ConfigError(f"cannot open a Zenoh session (listen {list(listen)}, connect {list(connect)}): "
                          f"{reason}") from None


def report_unreachable(session, connect, log, stop, first: float = 2.0, longest: float = 60.0) -> None:
    """Log while no peer is connected although ``connect`` endpoints were given: after
    ``first`` s, then at doubling intervals up to ``longest`` s (Zenoh keeps retrying;
    the log says so). Runs until ``stop`` is set; start it on a daemon thread."""
    if not connect:
        return
    waited, interval = 0.0, first
    while not stop.wait(interval):
        waited += interval
        try:
            peers = list(session.info.peers_zid())
        except Exception:  # noqa: BLE001 - a closed session: nothing left to watch
            return
        if peers:
            waited, interval = 0.0, first  # connected: watch again from the start
            continue
        log(f"no peer reachable on {list(connect)} after {waited:.0f} s; still retrying")
        interval = min(2.0 * interval, longest)


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that is free now (for tests and ``sil``)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Link:
    """Publishers and subscribers of one node's topics on a session.

    ``publish(kind, message)`` encodes (schema-checked) and sends; ``subscribe(kind,
    callback)`` calls ``callback(payload_bytes)`` on Zenoh's thread for every sample of at
    most ``max_bytes``; a larger one is not copied out of Zenoh: ``too_large(size)`` is
    called instead (if given).
    """

    def __init__(self, session, node_id: str):
        self.session = session
        self.node_id = node_id
        self._publishers = {}
        self._subscribers = []
        self._lock = threading.Lock()

    def publish(self, kind: str, message: dict) -> bytes:
        payload = encode(kind, message)
        self.publish_raw(kind, payload)
        return payload

    def publish_raw(self, kind: str, payload: bytes) -> None:
        with self._lock:
            pub = self._publishers.get(kind)
            if pub is None:
                pub = self._publishers[kind] = self.session.declare_publisher(topic(self.node_id, kind))
        pub.put(payload)

    def subscribe(self, kind: str, callback, too_large=None, max_bytes: int = MAX_MESSAGE_BYTES) -> None:
        def on_sample(sample):
            size = len(sample.payload)
            if size > max_bytes:
                if too_large is not None:
                    too_large(size)
                return
            callback(self._incoming(kind, sample.payload.to_bytes()))

        self._subscribers.append(self.session.declare_subscriber(self._key(kind), on_sample))

    def _key(self, kind: str) -> str:
        """The key a kind is read from (another wire reads it elsewhere)."""
        return topic(self.node_id, kind)

    def _incoming(self, kind: str, data: bytes) -> bytes:
        """A received sample as the payload handed to a subscriber (another wire converts it)."""
        return data

    def subscribe_all(self, callback, too_large=None, max_bytes: int = MAX_MESSAGE_BYTES) -> None:
        """``callback(kind, payload_bytes)`` for every topic of the node (``too_large(kind,
        size)`` for a sample over ``max_bytes``)."""
        prefix = topic(self.node_id, "")

        def on_sample(sample):
            key = str(sample.key_expr)
            size = len(sample.payload)
            if size > max_bytes:
                if too_large is not None:
                    too_large(key[len(prefix):], size)
                return
            callback(key[len(prefix):], sample.payload.to_bytes())

        self._subscribers.append(self.session.declare_subscriber(prefix + "*", on_sample))

    def close(self, timeout: float | None = None) -> bool:
        """Undeclare everything and close the session. With ``timeout`` (s) the teardown runs on
        a daemon thread and is left behind if it has not finished by then (False returned):
        a node that stops must not wait on a Zenoh call that does not return (the process
        exits next, which ends the thread)."""
        if timeout is None:
            self._close()
            return True
        closing = threading.Thread(target=self._close, daemon=True, name="zenoh-close")
        closing.start()
        closing.join(timeout)
        return not closing.is_alive()

    def _close(self) -> None:
        for s in self._subscribers:
            s.undeclare()
        self._subscribers.clear()
        with self._lock:
            for p in self._publishers.values():
                p.undeclare()
            self._publishers.clear()
        self.session.close()
