#!/usr/bin/env python3
"""Peer check: read a drop record with the Python `mcap` package alone (no project code).

    python3 tests/python/read_record.py drop-000001.mcap

Decodes protobuf channels (the default) with `mcap-protobuf-support` from the schema
in the file, JSON channels with `json`. Prints one JSON object: per topic the message count and the first and last t_s, the
cycles and t_s of /amb/position, the largest truth force per bearing, the recorded
operator commands (cycle, command, accepted), the metadata records, the attachment names, the
encoding and name of every channel's schema, the topics with a field that is not a scalar
(Foxglove plots scalars: there should be none but the log's timestamp) and the
foxglove.Log messages (sec, nsec, level, message, name), and of /bus/health the first
message, the first with the fault set and the last (its integer fields). Exit 2 when
mcap is missing.
"""
import json
import sys

try:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    from google.protobuf.json_format import MessageToDict
except ImportError as e:
    print(f"mcap is missing ({e}): pip install mcap mcap-protobuf-support", file=sys.stderr)
    sys.exit(2)

UINT64 = ("cycle", "amb")  # MessageToDict gives 64-bit integers as strings


FACTORY = DecoderFactory()
DECODERS = {}


def as_dict(schema, ch, msg):
    """A message as a dict: JSON channels parsed, protobuf ones decoded from the
    FileDescriptorSet in the file's schema record (no project code)."""
    if ch.message_encoding == "json":
        return json.loads(msg.data)
    if ch.id not in DECODERS:
        DECODERS[ch.id] = FACTORY.decoder_for(ch.message_encoding, schema)
    m = DECODERS[ch.id](msg.data)
    if schema.name == "foxglove.Log":
        # Foxglove's own schema: the fields as Foxglove reads them (proto3 defaults too).
        return {"timestamp": {"sec": m.timestamp.seconds, "nsec": m.timestamp.nanos},
                "level": int(m.level), "message": m.message, "name": m.name,
                "file": m.file, "line": m.line}
    d = MessageToDict(m, preserving_proto_field_name=True)
    for k in UINT64:
        if k in d:
            d[k] = int(d[k])
    return d


path = sys.argv[1]
out = {"topics": {}, "position_t": [], "position_cycle": [], "metadata": {}, "attachments": [], "schemas": {}}
with open(path, "rb") as f:
    r = make_reader(f)
    for schema, ch, msg in r.iter_messages():
        d = as_dict(schema, ch, msg)
        t = out["topics"].setdefault(ch.topic, {"count": 0, "first_t": d.get("t_s"), "last_t": None})
        t["count"] += 1
        t["last_t"] = d.get("t_s")
        out["schemas"][ch.topic] = schema.encoding
        out.setdefault("schema_names", {})[ch.topic] = schema.name
        for k, v in d.items():
            if isinstance(v, (list, dict)) and not (schema.name == "foxglove.Log" and k == "timestamp"):
                bad = out.setdefault("non_scalar", {}).setdefault(ch.topic, [])
                if k not in bad:
                    bad.append(k)
        if ch.topic == "/plant/bearing_truth":
            mx = out.setdefault("truth_max_force_n", [])
            b = 0
            while f"bearing{b}_normal_force_n" in d:
                if len(mx) <= b:
                    mx.append(0.0)
                mx[b] = max(mx[b], d[f"bearing{b}_normal_force_n"])
                b += 1
        if schema.name == "foxglove.Log":
            out.setdefault("log", []).append([d["timestamp"]["sec"], d["timestamp"]["nsec"], d["level"], d["message"], d["name"], d["file"], d["line"]])
        if ch.topic == "/bus/health":
            b = {k: int(v) if k != "t_s" else v for k, v in d.items()}
            out.setdefault("bus_health_first", b)
            if b.get("fault"):
                out.setdefault("bus_health_first_fault", b)
            out["bus_health_last"] = b
        if ch.topic == "/amb/commands":
            out.setdefault("commands", []).append([d["cycle"], d["command"], d["accepted"]])
        if ch.topic == "/amb/position":
            out["position_t"].append(d["t_s"])
            out["position_cycle"].append(d["cycle"])
            if msg.log_time != round(d["t_s"] * 1e9):
                out.setdefault("log_time_mismatch", 0)
                out["log_time_mismatch"] += 1
with open(path, "rb") as f:
    r = make_reader(f)
    for m in r.iter_metadata():
        out["metadata"][m.name] = dict(m.metadata)
with open(path, "rb") as f:
    r = make_reader(f)
    for a in r.iter_attachments():
        out["attachments"].append(a.name)
print(json.dumps(out))
