#!/usr/bin/env python3
"""Peer for rig-io's foreign DBC parser and signal codec (rig-io/tests/foreign_dbc.rs).

    python3 tests/python/foreign_dbc_peer.py describe DBC
    python3 tests/python/foreign_dbc_peer.py encode DBC   < cases.json
    python3 tests/python/foreign_dbc_peer.py decode DBC   < frames.json

describe: prints the database as cantools reads it (every message and signal, with
the fields the Rust parser keeps). encode: reads [{"message": NAME, "values": {SIG:
VALUE}}] and prints [HEX] (cantools encode_message, scaling on, no padding, no range
check). decode: reads [{"message": NAME, "hex": HEX}] and prints [{SIG: VALUE}]
(cantools decode_message, scaling on, no choices). Floats are printed by Python's
repr (shortest round-trip), so the Rust side compares them exactly.

Exit status 2 when cantools is missing (pip install cantools).
"""
import json
import sys

try:
    import cantools
except ImportError as e:
    print(f"cantools is missing ({e}): pip install cantools", file=sys.stderr)
    sys.exit(2)


def describe(db):
    out = []
    for m in db.messages:
        sigs = []
        for s in m.signals:
            sigs.append(
                {
                    "name": s.name,
                    "start": s.start,
                    "length": s.length,
                    "byte_order": s.byte_order,
                    "is_signed": s.is_signed,
                    "is_float": s.is_float,
                    "scale": s.scale,
                    "offset": s.offset,
                    "minimum": s.minimum,
                    "maximum": s.maximum,
                    "unit": s.unit,
                    "receivers": list(s.receivers),
                    "is_multiplexer": s.is_multiplexer,
                    "multiplexer_ids": s.multiplexer_ids,
                    "choices": {str(k): str(v) for k, v in (s.choices or {}).items()},
                    "comment": s.comment,
                }
            )
        out.append(
            {
                "name": m.name,
                "frame_id": m.frame_id,
                "is_extended_frame": m.is_extended_frame,
                "length": m.length,
                "is_fd": m.is_fd,
                "cycle_time": m.cycle_time,
                "senders": list(m.senders),
                "comment": m.comment,
                "signals": sigs,
            }
        )
    return out


def main():
    mode, path = sys.argv[1], sys.argv[2]
    db = cantools.database.load_file(path, database_format="dbc")
    if mode == "describe":
        print(json.dumps(describe(db)))
    elif mode == "encode":
        cases = json.load(sys.stdin)
        print(
            json.dumps(
                [
                    db.encode_message(c["message"], c["values"], scaling=True,
                                      padding=False, strict=False).hex()
                    for c in cases
                ]
            )
        )
    elif mode == "decode":
        frames = json.load(sys.stdin)
        out = []
        for f in frames:
            d = db.decode_message(f["message"], bytes.fromhex(f["hex"]),
                                  decode_choices=False, scaling=True)
            out.append({k: v for k, v in d.items()})
        print(json.dumps(out))
    else:
        sys.exit(f"unknown mode {mode}")


main()
