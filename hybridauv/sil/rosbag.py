"""A recording (``sil.mcap``, JSON) as a ROS 2 bag: ``hybridauv export-rosbag`` and ``sil --rosbag``.

The bag is a rosbag2 folder (``metadata.yaml`` and one MCAP file, profile ``ros2``,
``ros2msg`` schemas, CDR messages) written with ``rosbags``: ``ros2 bag info/play`` and
Foxglove open it. Each of our messages becomes the ROS 2 messages of
:mod:`hybridauv.runtime.ros2` (standard types, ``hybridauv_msgs`` for the rest, REP-103/105
frames), at the recording's ``log_time`` (simulated time in a ``sil`` recording). The folder
is written under a temporary name and renamed when complete.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from ..core.errors import ConfigError
from ..runtime.messages import KINDS, MessageError, decode
from ..runtime.ros2 import RosMessages

__all__ = ["export_rosbag"]


def export_rosbag(recording: Path, out: Path) -> tuple[Path, int]:
    """Write the bag of ``recording`` to the folder ``out`` (replaced if it exists).

    Returns (out, number of ROS 2 messages written). Raises ConfigError if ``recording`` is
    not a hybridauv MCAP recording.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from rosbags.rosbag2 import StoragePlugin, Writer

    recording, out = Path(recording), Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    converters: dict[str, RosMessages] = {}
    connections = {}
    written = 0
    try:
        with open(recording, "rb") as f:
            reader = make_reader(f)
            with Writer(work / out.name, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
                for _, channel, message in reader.iter_messages(log_time_order=True):
                    prefix, _, kind = channel.topic.rpartition("/")
                    if not prefix.startswith("hybridauv/") or kind not in KINDS:
                        continue  # a derived channel (pose, tf): the bag has its own from the measurement
                    node_id = prefix.split("/", 1)[1]
                    msg = decode(kind, message.data)
                    ros = converters.setdefault(node_id, RosMessages(node_id))
                    for topic, typename, value in ros.convert(kind, msg):
                        if topic not in connections:
                            connections[topic] = writer.add_connection(topic, typename, typestore=ros.store)
                        writer.write(connections[topic], message.log_time, ros.serialize(typename, value))
                        written += 1
        if not connections:
            raise ConfigError(f"{recording}: no hybridauv message in this MCAP file (topics hybridauv/<id>/<kind>)")
        _replace_folder(work / out.name, out)
    except FileNotFoundError:
        raise ConfigError(f"{recording}: no such file") from None
    except (McapError, MessageError, json.JSONDecodeError, ValueError) as err:
        if isinstance(err, ConfigError):
            raise
        raise ConfigError(f"{recording}: not a readable hybridauv MCAP recording ({err})") from None
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out, written


def _replace_folder(new: Path, path: Path) -> None:
    """Move the complete folder ``new`` to ``path`` (an old one there is removed after)."""
    for f in new.iterdir():
        with open(f, "rb") as handle:
            os.fsync(handle.fileno())
    old = None
    if path.exists():
        old = path.with_name(f".{path.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        os.replace(path, old)
    os.replace(new, path)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
