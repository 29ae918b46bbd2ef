"""What ``rmw_zenoh_cpp`` puts on Zenoh, for ``--wire rmw-zenoh`` (docs/onboard.md).

Reproduced from rmw_zenoh_cpp's source (read, not copied) as of the positional attachment
(rmw_zenoh PR #601, 2025; in Rolling, Kilted, Jazzy from 0.2.4 and Humble from 0.1.2 by
backport), with Zenoh 1.x:

- data key ``<domain id>/<topic name without one leading and one trailing "/">/<DDS type
  name>/<type hash>``, e.g. ``0/hybridauv/oid1/odometry/nav_msgs::msg::dds_::Odometry_/RIHS01_3cc9...``;
- DDS type name ``<package>::msg::dds_::<Name>_`` (the C++ type support's namespace and name);
- type hash REP-2011's RIHS01 (SHA-256 of the type description) as ``RIHS01_<64 hex>``,
  computed by ``rosbags`` (:meth:`Typestore.hash_rihs01`) and checked against values
  ROS 2 itself wrote (tests/test_rmw_zenoh.py);
- payload: CDR with its 4-byte encapsulation header (as on the ``ros2`` wire);
- attachment on every sample (an rmw_zenoh subscriber drops a sample without one): zenoh-ext
  serialisation of int64 sequence number (from 1, per publisher), int64 source timestamp
  (ns since the epoch, the publisher's system clock), and the 16-byte publisher GID as a
  sequence (length 16 as one LEB128 byte, then the bytes): 33 bytes, little endian;
- liveliness tokens (the ROS graph: ``ros2 topic list``, ``ros2 node list``), one per node
  ``@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<name>`` and one per
  publisher (``MP``) and subscription (``MS``), extended by
  ``/<topic>/<DDS type name>/<type hash>/<qos>``, every ``/`` inside a part written ``%``.

An entity's GID (in the attachment) is, as rmw_zenoh computes it, the XXH3-128 of its token
(seed 0, default secret): the low 64 bits then the high 64 bits, each little endian.
"""

from __future__ import annotations

import struct
from functools import lru_cache

import xxhash

from .ros2 import typestore

__all__ = ["ADMIN_SPACE", "QOS_DEFAULT", "dds_type_name", "type_hash", "data_key", "attachment",
           "read_attachment", "mangle", "node_token", "entity_token", "gid"]

#: The key prefix of rmw_zenoh's liveliness tokens.
ADMIN_SPACE = "@ros2_lv"
#: The QoS part of a token for rmw_zenoh's default QoS (reliable, volatile, keep last 42,
#: infinite deadline, lifespan and lease, automatic liveliness): every field left empty.
QOS_DEFAULT = "::,:,:,:,,"
_GID_BYTES = 16  # RMW_GID_STORAGE_SIZE from Iron on
_ATTACHMENT = struct.Struct("<qqB")  # sequence number, source timestamp, GID sequence length


def dds_type_name(typename: str) -> str:
    """``pkg/msg/Name`` -> ``pkg::msg::dds_::Name_``, the type name rmw_zenoh's keys carry."""
    package, kind, name = typename.split("/")
    return f"{package}::{kind}::dds_::{name}_"


@lru_cache(maxsize=None)
def type_hash(typename: str) -> str:
    """The RIHS01 type hash of a message type of :func:`~hybridauv.runtime.ros2.typestore`."""
    return typestore().hash_rihs01(typename)


def _strip_one_slash(name: str) -> str:
    """The topic name without one leading and one trailing ``/`` (as rmw_zenoh's keys)."""
    if name.startswith("/"):
        name = name[1:]
    return name[:-1] if name.endswith("/") else name


def data_key(domain_id: int, topic_name: str, typename: str) -> str:
    """The Zenoh key an rmw_zenoh publisher of ``topic_name`` (type ``typename``) puts on."""
    return f"{domain_id}/{_strip_one_slash(topic_name)}/{dds_type_name(typename)}/{type_hash(typename)}"


def attachment(sequence_number: int, source_timestamp_ns: int, publisher_gid: bytes) -> bytes:
    """The 33-byte attachment of one sample (module doc)."""
    if len(publisher_gid) != _GID_BYTES:
        raise ValueError(f"a GID has {_GID_BYTES} bytes, not {len(publisher_gid)}")
    return _ATTACHMENT.pack(sequence_number, source_timestamp_ns, _GID_BYTES) + publisher_gid


def read_attachment(data: bytes) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp in ns, GID) of an attachment (ValueError if it is not one)."""
    if len(data) != _ATTACHMENT.size + _GID_BYTES:
        raise ValueError(f"an attachment has {_ATTACHMENT.size + _GID_BYTES} bytes, not {len(data)}")
    seq, stamp, n = _ATTACHMENT.unpack_from(data)
    if n != _GID_BYTES:
        raise ValueError(f"GID length {n}, expected {_GID_BYTES}")
    return seq, stamp, bytes(data[_ATTACHMENT.size:])


def mangle(name: str) -> str:
    """A name as one part of a token: ``/`` written ``%`` (``/`` alone is ``%``)."""
    return name.replace("/", "%")


def node_token(domain_id: int, zid: str, node_number: int, namespace: str, name: str, enclave: str = "/") -> str:
    """The liveliness token of a ROS node (``NN``)."""
    return "/".join([ADMIN_SPACE, str(domain_id), zid, str(node_number), str(node_number), "NN", mangle(enclave),
                     mangle(namespace), mangle(name)])


def entity_token(domain_id: int, zid: str, node_number: int, entity_number: int, entity: str, namespace: str,
                 name: str, topic_name: str, typename: str, qos: str = QOS_DEFAULT, enclave: str = "/") -> str:
    """The liveliness token of a publisher (``entity='MP'``) or subscription (``'MS'``)."""
    if entity not in ("MP", "MS"):
        raise ValueError(f"entity {entity!r}: MP (publisher) or MS (subscription)")
    return "/".join([ADMIN_SPACE, str(domain_id), zid, str(node_number), str(entity_number), entity,
                     mangle(enclave), mangle(namespace), mangle(name), mangle(topic_name), dds_type_name(typename),
                     type_hash(typename), qos])


def gid(token: str) -> bytes:
    """The 16-byte GID of the entity of ``token`` (module doc)."""
    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(_GID_BYTES, "little")
