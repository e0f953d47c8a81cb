#!/usr/bin/env python3
"""Peer check: decode a candump -L log with Python cantools and the committed DBC alone.

    python3 tests/python/decode_candump.py configs/can/amb-hil.dbc LOG

Prints one JSON line per frame of LOG, in order:

    {"line": N, "id": ID, "name": NAME, "fd": BOOL, "signals": {...},
     "crc_signal": C, "crc_computed": C2, "crc_ok": BOOL}

`signals` are cantools' physical values (scaling on, no choices, no truncation).
`crc_computed` is the E2E CRC recomputed here, independently of rig-io:
CRC-16/CCITT-FALSE over frame bytes 2.. then the id's low and high byte (CAN FD),
CRC-8 SAE J1850 over the id's low and high byte then bytes 1..7 (classic). A frame
cantools cannot decode gives {"line": N, "id": ID, "error": TEXT}. The Rust test
`rig-io/tests/cantools_peer.rs` fails on any error or CRC mismatch.

Exit status 2 when cantools is missing (pip install cantools).
"""
import json
import sys

try:
    import cantools
except ImportError as e:  # the Rust test turns this into a failure that says what to do
    print(f"cantools is missing ({e}): pip install cantools", file=sys.stderr)
    sys.exit(2)


def crc16_ccitt_false(data):
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final XOR."""
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def crc8_sae_j1850(data):
    """CRC-8 SAE J1850: poly 0x1D, init 0xFF, no reflection, final XOR 0xFF."""
    crc = 0xFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) if crc & 0x80 else (crc << 1)
            crc &= 0xFF
    return crc ^ 0xFF


# The catalogue check values, so a wrong CRC here cannot agree with a wrong one there.
assert crc16_ccitt_false(b"123456789") == 0x29B1
assert crc8_sae_j1850(b"123456789") == 0x4B


def parse_candump_line(text, n):
    """`(ts) iface III#DD..` or `III##FDD..` -> (id, extended, fd, data)."""
    parts = text.split()
    if len(parts) != 3 or not (parts[0].startswith("(") and parts[0].endswith(")")):
        raise SystemExit(f"line {n}: not a candump -L line: {text!r}")
    float(parts[0][1:-1])
    ident, sep, rest = parts[2].partition("#")
    if not sep or len(ident) not in (3, 8):
        raise SystemExit(f"line {n}: bad frame {parts[2]!r}")
    fd = rest.startswith("#")
    if fd:
        rest = rest[2:]  # '#' and the flags nibble
    return int(ident, 16), len(ident) == 8, fd, bytes.fromhex(rest)


def jsonable(v):
    if isinstance(v, (int, float)):
        return v
    return float(v)


def main(dbc_path, log_path):
    db = cantools.database.load_file(dbc_path)
    with open(log_path) as f:
        lines = f.read().splitlines()
    for n, text in enumerate(lines, start=1):
        if not text.strip():
            continue
        frame_id, extended, fd, data = parse_candump_line(text.strip(), n)
        out = {"line": n, "id": frame_id, "fd": fd}
        try:
            msg = db.get_message_by_frame_id(frame_id)
            if msg.is_fd != fd:
                raise ValueError(f"DBC says is_fd={msg.is_fd}, the log says fd={fd}")
            if msg.length != len(data):
                raise ValueError(f"DBC length {msg.length}, frame has {len(data)} bytes")
            sigs = db.decode_message(frame_id, data, decode_choices=False, scaling=True,
                                     allow_truncated=False)
        except Exception as e:  # reported, so the Rust test shows every failure
            out["error"] = f"{type(e).__name__}: {e}"
            print(json.dumps(out))
            continue
        out["name"] = msg.name
        out["signals"] = {k: jsonable(v) for k, v in sigs.items()}
        id_bytes = bytes([frame_id & 0xFF, (frame_id >> 8) & 0xFF])
        if fd:
            computed = crc16_ccitt_false(data[2:] + id_bytes)
            in_frame = data[0] | (data[1] << 8)
        else:
            computed = crc8_sae_j1850(id_bytes + data[1:8])
            in_frame = data[0]
        out["crc_signal"] = sigs.get("CRC")
        out["crc_frame"] = in_frame
        out["crc_computed"] = computed
        out["crc_ok"] = computed == in_frame and sigs.get("CRC") == computed
        print(json.dumps(out))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit("usage: decode_candump.py DBC CANDUMP_LOG")
    main(sys.argv[1], sys.argv[2])
