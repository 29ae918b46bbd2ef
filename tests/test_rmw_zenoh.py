"""rmw_zenoh_cpp's wire format as reproduced in hybridauv.runtime.rmw_zenoh, checked against
values ROS 2 itself wrote and against the Zenoh serialiser rmw_zenoh uses.

Every expected RIHS01 hash below was written by ROS 2 (rosidl's generated type hash, stored by
rosbag2 in the ``topic_type_hash`` channel metadata and ``metadata.yaml`` of its own test
bags, ros2/rosbag2 at 25304dd3, Oct 2024): ``rosbag2_cpp/test/rosbag2_cpp/bags/only_topics.mcap``
(``rcl_interfaces/msg/Log``, ``rcl_interfaces/msg/ParameterEvent``,
``rosbag2_interfaces/msg/WriteSplitEvent``) and
``rosbag2_tests/resources/mcap/bag_with_topics_and_service_events/metadata.yaml``
(``test_msgs/msg/Strings``). They are not ours to compute: a mismatch means our hashes
(rosbags' ``hash_rihs01``) are not ROS's.
"""

from __future__ import annotations

import re

import pytest
import zenoh
import zenoh.ext
from hypothesis import given
from hypothesis import strategies as st

from hybridauv.runtime import rmw_zenoh
from hybridauv.runtime.ros2 import MSG_PACKAGE, WIRE_INPUTS, RosMessages

#: (type, RIHS01 hash ROS 2 wrote): see the module doc for where.
ROS_WRITTEN_HASHES = {
    "rcl_interfaces/msg/Log": "RIHS01_e28ce254ca8abc06abf92773b74602cdbf116ed34fbaf294fb9f81da9f318eac",
    "rcl_interfaces/msg/ParameterEvent": "RIHS01_043e627780fcad87a22d225bc2a037361dba713fca6a6b9f4b869a5aa0393204",
    "rosbag2_interfaces/msg/WriteSplitEvent":
        "RIHS01_5ef58f7106a5cff8f5a794028c18117ee21015850ddcc567df449f41932960f8",
    "test_msgs/msg/Strings": "RIHS01_eee55533636293ac7c94c62432eedb5777eb849847d2a17b4dcead8c4a20ab32",
}

#: The fields of the two types not in rosbags' Jazzy store, as the bags' schemas give them
#: (their comments, default values and the constant left out: the hash has none of them).
_FIELDS_OF = {
    "rosbag2_interfaces/msg/WriteSplitEvent": "string closed_file\nstring opened_file\n",
    "test_msgs/msg/Strings": "".join(f"string {n}\n" for n in ["string_value"] + [
        f"string_value_default{i}" for i in range(1, 6)]) + "".join(
        f"string<=22 {n}\n" for n in ["bounded_string_value"] + [f"bounded_string_value_default{i}"
                                                                   for i in range(1, 6)]),
}


@pytest.mark.parametrize("typename", sorted(ROS_WRITTEN_HASHES))
def test_type_hashes_are_the_ones_ros_2_wrote(typename):
    """Nested types, sequences of them, byte/bool/number/string sequences and constants
    (ParameterEvent, Log), plain and bounded strings (Strings): the RIHS01 hash matches."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if typename in _FIELDS_OF:
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(_FIELDS_OF[typename], typename))
        assert store.hash_rihs01(typename) == ROS_WRITTEN_HASHES[typename]
    else:  # the Jazzy definitions our wire's standard types come from
        assert rmw_zenoh.type_hash(typename) == ROS_WRITTEN_HASHES[typename]


def _wire_types():
    ros = RosMessages("w")
    from hybridauv.runtime.ros2_transport import _example
    from hybridauv.runtime.messages import SCHEMAS

    return sorted({typ for kind in WIRE_INPUTS for _, typ, _ in ros.convert(kind, _example(SCHEMAS[kind]))})


def test_every_type_on_the_wire_has_a_key_of_rmw_zenohs_form():
    types = _wire_types()
    assert f"{MSG_PACKAGE}/msg/ActuatorCommand" in types and "nav_msgs/msg/Odometry" in types
    for typename in types:
        key = rmw_zenoh.data_key(3, "/hybridauv/w/x", typename)
        package, _, name = typename.split("/")
        assert re.fullmatch(rf"3/hybridauv/w/x/{package}::msg::dds_::{name}_/RIHS01_[0-9a-f]{{64}}", key), key
        assert zenoh.KeyExpr(key) is not None  # a valid Zenoh key expression
    assert len({rmw_zenoh.type_hash(t) for t in types}) == len(types)


def test_topic_names_lose_one_leading_and_one_trailing_slash():
    end = "/std_msgs::msg::dds_::String_/" + rmw_zenoh.type_hash("std_msgs/msg/String")
    assert rmw_zenoh.data_key(0, "/chatter", "std_msgs/msg/String") == "0/chatter" + end
    assert rmw_zenoh.data_key(2, "/robot1/chatter/", "std_msgs/msg/String") == "2/robot1/chatter" + end


@given(st.integers(1, 2**63 - 1), st.integers(0, 2**63 - 1), st.binary(min_size=16, max_size=16))
def test_the_attachment_is_what_zenoh_ext_serialises_for_rmw_zenoh(seq, stamp, gid):
    """rmw_zenoh serialises (int64, int64, std::array<uint8_t, 16>) with zenoh-ext: an array
    is a sequence (LEB128 length, items). zenoh's own Python serialiser must agree, both ways."""
    data = rmw_zenoh.attachment(seq, stamp, gid)
    assert len(data) == 33
    assert data == zenoh.ext.z_serialize((zenoh.ext.Int64(seq), zenoh.ext.Int64(stamp), gid)).to_bytes()
    back = zenoh.ext.z_deserialize(tuple[zenoh.ext.Int64, zenoh.ext.Int64, list[zenoh.ext.UInt8]], zenoh.ZBytes(data))
    assert (back[0], back[1], bytes(back[2])) == (seq, stamp, gid)
    assert rmw_zenoh.read_attachment(data) == (seq, stamp, gid)


def test_a_bad_attachment_or_gid_is_refused():
    with pytest.raises(ValueError, match="16 bytes"):
        rmw_zenoh.attachment(1, 0, b"short")
    with pytest.raises(ValueError, match="33 bytes"):
        rmw_zenoh.read_attachment(b"\x00" * 32)


def test_liveliness_tokens_have_rmw_zenohs_parts():
    """Node: 9 parts; publisher/subscription: 13 (the topic, type, hash and QoS added), every
    '/' inside a part written '%', no part empty."""
    node = rmw_zenoh.node_token(0, "1f2e", 0, "/hybridauv/w", "onboard")
    assert node == "@ros2_lv/0/1f2e/0/0/NN/%/%hybridauv%w/onboard"
    pub = rmw_zenoh.entity_token(5, "1f2e", 0, 3, "MP", "/hybridauv/w", "onboard", "/hybridauv/w/command",
                                 f"{MSG_PACKAGE}/msg/ActuatorCommand")
    parts = pub.split("/")
    assert len(parts) == 13 and all(parts)
    assert parts[:9] == ["@ros2_lv", "5", "1f2e", "0", "3", "MP", "%", "%hybridauv%w", "onboard"]
    assert parts[9:] == ["%hybridauv%w%command", "hybridauv_msgs::msg::dds_::ActuatorCommand_",
                         rmw_zenoh.type_hash(f"{MSG_PACKAGE}/msg/ActuatorCommand"), "::,:,:,:,,"]
    # rmw_zenoh reads the QoS part as 6 ':'-fields, history 2 and liveliness 3 ','-fields
    qos = parts[12].split(":")
    assert len(qos) == 6 and len(qos[2].split(",")) == 2 and len(qos[5].split(",")) == 3
    for token in (node, pub):
        assert zenoh.KeyExpr(token) is not None
    with pytest.raises(ValueError, match="MP .* or MS"):
        rmw_zenoh.entity_token(0, "z", 0, 1, "SS", "/", "n", "/t", "std_msgs/msg/String")
    assert rmw_zenoh.gid(pub) != rmw_zenoh.gid(node) and len(rmw_zenoh.gid(pub)) == 16


def test_a_gid_is_the_xxh3_128_of_the_token_low_half_first():
    """XXH3-128 of "abc" is 06b05ab6733a618578af5f94892f3950 (xxHash's canonical, big-endian
    form, a known answer); rmw_zenoh copies the low 64 bits, then the high 64, each as the
    machine (little endian) stores them."""
    assert rmw_zenoh.gid("abc") == bytes.fromhex("78af5f94892f3950")[::-1] + bytes.fromhex("06b05ab6733a6185")[::-1]

