#!/usr/bin/env python3
"""Peer check: read a drop record with the Python `mcap` package alone (no project code).

    python3 tests/python/read_record.py drop-000001.mcap

Prints one JSON object: per topic the message count and the first and last t_s, the
cycles and t_s of /amb/position, the largest truth force per bearing, the recorded
operator commands (cycle, command, accepted), the metadata records, the attachment names, and the
JSON-Schema encoding of every channel's schema. Exit 2 when mcap is missing.
"""
import json
import sys

try:
    from mcap.reader import make_reader
except ImportError as e:
    print(f"mcap is missing ({e}): pip install mcap", file=sys.stderr)
    sys.exit(2)

path = sys.argv[1]
out = {"topics": {}, "position_t": [], "position_cycle": [], "metadata": {}, "attachments": [], "schemas": {}}
with open(path, "rb") as f:
    r = make_reader(f)
    for schema, ch, msg in r.iter_messages():
        d = json.loads(msg.data)
        t = out["topics"].setdefault(ch.topic, {"count": 0, "first_t": d.get("t_s"), "last_t": None})
        t["count"] += 1
        t["last_t"] = d.get("t_s")
        out["schemas"][ch.topic] = schema.encoding
        if ch.topic == "/plant/bearing_truth":
            mx = out.setdefault("truth_max_force_n", [0.0] * len(d["normal_force_n"]))
            for b, f in enumerate(d["normal_force_n"]):
                mx[b] = max(mx[b], f)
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
