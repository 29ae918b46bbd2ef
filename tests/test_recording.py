"""What a recording holds besides the messages: the pose in Foxglove's schemas, the
reference in use, and a shipped layout whose paths name channels and fields that exist."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from hybridauv.runtime.messages import SCHEMAS, decode, encode
from hybridauv.sil.channels import LAYOUT, ChannelSet, layout_for

DOCS = Path(__file__).resolve().parent.parent / "docs"


def _field_exists(channels: ChannelSet, path: str) -> bool:
    """``<topic>.<field>[...]...`` names a channel and a top-level field of its schema."""
    for c in channels.channels.values():
        if path.startswith(c.topic + "."):
            field = re.match(r"[A-Za-z_]+", path[len(c.topic) + 1:]).group(0)
            return field in c.schema["properties"]
    return False


def test_layout_and_docs_name_channels_and_fields_that_exist():
    layout = json.loads(LAYOUT.read_text())
    paths = [p["value"] for cfg in layout["configById"].values() for p in cfg.get("paths", ())]
    channels = ChannelSet("sil")
    assert len(paths) >= 10 and all(_field_exists(channels, p) for p in paths), paths
    topics_3d = [t for cfg in layout["configById"].values() for t in cfg.get("topics", {})]
    assert topics_3d == ["hybridauv/sil/pose"]
    assert "hybridauv/oid1/measurement.eta[2]" in layout_for("oid1")
    # every message path the docs give for plotting, e.g. hybridauv/sil/measurement.eta[2]
    documented = re.findall(r"`/?(hybridauv/[a-z0-9_]+/(?:measurement|command|status|reference|clock|pose|tf)\.[^`\s]+)`", (DOCS / "onboard.md").read_text())
    documented = [p for p in documented if not p.endswith(".py")]  # a module, not a message path
    assert documented and all(_field_exists(channels, p) for p in documented), documented
    # no message path with a leading slash (our topics have none; the ROS 2 topics of a bag do)
    assert not re.search(r"`/hybridauv/\w+/\w+\.", (DOCS / "onboard.md").read_text())


def test_a_measurement_gives_the_pose_and_a_status_the_reference():
    channels = ChannelSet("v")
    meas = {"seq": 3, "stamp": 12.5, "eta": [10.0, 20.0, 5.0, 0.0, 0.0, np.pi / 2], "nu": [2.0, 0, 0, 0, 0, 0]}
    out = {k: json.loads(p) if k in ("tf", "pose") else p
           for k, p, t in channels.outputs("measurement", meas, encode("measurement", meas))}
    assert set(out) == {"measurement", "tf", "pose"}
    assert out["tf"]["parent_frame_id"] == "map" and out["tf"]["child_frame_id"] == "base_link"
    assert out["tf"]["translation"] == {"x": 20.0, "y": 10.0, "z": -5.0}  # ENU: east, north, up
    assert out["pose"]["timestamp"] == {"sec": 12, "nsec": 500_000_000}
    assert np.allclose(list(out["pose"]["pose"]["orientation"].values()), [0, 0, 0, 1])  # heading east
    assert channels.channels["tf"].schema_name == "foxglove.FrameTransform"
    assert channels.channels["pose"].schema_name == "foxglove.PoseInFrame"

    status = json.loads(encode("status", {**_status(), "seq": 7, "stamp": 3.0}))
    status.pop("schema_version")
    derived = [(k, p) for k, p, _ in channels.outputs("status", status, b"")]
    assert [k for k, _ in derived] == ["status", "reference"]
    ref = decode("reference", derived[1][1])
    assert (ref["stamp"], ref["u_d"], ref["psi_d"], ref["z_d"]) == (3.0, 2.0, 0.1, 7.5)
    # once references come on the wire, they are the channel (none derived)
    wire = {"seq": 0, "stamp": 3.5, "u_d": 1.0, "psi_d": 0.0, "z_d": 2.0}
    channels.outputs("reference", wire, encode("reference", wire))
    assert [k for k, _, _ in channels.outputs("status", status, b"")] == ["status"]


def _status():
    props = SCHEMAS["status"]["properties"]
    zeros = [0.0] * 6
    return {"node": "v", "state": "control", "health": "ok",
            "flags": dict.fromkeys(props["flags"]["properties"], False), "reference": [2.0, 0.1, 7.5],
            "eps": 0.5, "theta_d": 0.0, "errors": zeros, "demand": zeros, "residual": zeros,
            "counters": dict.fromkeys(props["counters"]["properties"], 0),
            "malformed": dict.fromkeys(props["malformed"]["properties"], 0), "last_error": "",
            "deadline": {"ticks": 1, "misses": 0, "lateness_p50_ms": 0.0, "lateness_max_ms": 0.0, "jitter_ms": 0.0,
                         "compute_p99_ms": 0.0}}
