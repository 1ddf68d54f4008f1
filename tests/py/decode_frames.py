#!/usr/bin/env python3
"""Decode headway CAN frames with cantools and headway.dbc; print JSON.

Usage: decode_frames.py DBC FRAMES
       decode_frames.py --encode DBC SPEC_JSON
       decode_frames.py --comments DBC

--encode: SPEC_JSON is a list of {"name": MESSAGE, "counter": N,
"signals": {SIGNAL: physical value, ...}} without Counter and Crc; each is
encoded by cantools (strict ranges), the Counter set and the Crc computed
here, and printed as one `ID#HEXDATA` line (the reverse direction).

--comments: prints {MESSAGE: {SIGNAL: comment or null}} as cantools reads
the DBC's CM_ SG_ lines (what a cantools or SavvyCAN user sees).

FRAMES has one frame per line: `ID#HEXDATA` (candump style, ID in hex).
Output (stdout): a JSON list, one object per frame:
  {"id": 272, "name": "RadarTarget",
   "signals": {...physical values, numbers...},
   "choices": {...value-table names for signals that have one...},
   "crc_ok": true}
`crc_ok` recomputes CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF)
over the message's E2EDataId attribute (low byte, high byte) and payload
bytes 0..6, independently of the Rust code.

Exit status 2 with a message on stderr when cantools is missing, 1 on any
other error.
"""
import json
import sys

try:
    import cantools
except ImportError as e:  # the Rust side turns this into skip-or-fail
    print(f"cantools not importable: {e}", file=sys.stderr)
    sys.exit(2)


def crc8_sae_j1850(data: bytes) -> int:
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def encode(dbc_path: str, spec_path: str) -> int:
    db = cantools.database.load_file(dbc_path, strict=True)
    with open(spec_path, encoding="utf-8") as f:
        spec = json.load(f)
    for i, item in enumerate(spec):
        msg = db.get_message_by_name(item["name"])
        values = dict(item["signals"])
        values["Counter"] = item["counter"] % 16
        values["Crc"] = 0
        try:
            payload = bytearray(msg.encode(values, strict=True, scaling=True))
        except Exception as e:  # name the item that failed
            print(f"{spec_path}: item {i} ({item['name']}): {e}", file=sys.stderr)
            return 1
        data_id = msg.dbc.attributes["E2EDataId"].value
        payload[7] = crc8_sae_j1850(bytes([data_id & 0xFF, data_id >> 8]) + bytes(payload[:7]))
        print(f"{msg.frame_id:03X}#{payload.hex().upper()}")
    return 0


def comments(dbc_path: str) -> int:
    db = cantools.database.load_file(dbc_path, strict=True)
    out = {m.name: {s.name: s.comment for s in m.signals} for m in db.messages}
    print(json.dumps(out))
    return 0


def main() -> int:
    if len(sys.argv) == 4 and sys.argv[1] == "--encode":
        return encode(sys.argv[2], sys.argv[3])
    if len(sys.argv) == 3 and sys.argv[1] == "--comments":
        return comments(sys.argv[2])
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 1
    db = cantools.database.load_file(sys.argv[1], strict=True)
    out = []
    with open(sys.argv[2], encoding="ascii") as f:
        for lineno, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                ident, data = line.split("#")
                frame_id = int(ident, 16)
                payload = bytes.fromhex(data)
            except ValueError as e:
                print(f"{sys.argv[2]}:{lineno}: bad frame {line!r}: {e}", file=sys.stderr)
                return 1
            msg = db.get_message_by_frame_id(frame_id)
            numeric = msg.decode(payload, decode_choices=False, scaling=True)
            named = msg.decode(payload, decode_choices=True, scaling=True)
            choices = {k: str(v) for k, v in named.items() if not isinstance(v, (int, float))}
            data_id = msg.dbc.attributes["E2EDataId"].value
            crc = crc8_sae_j1850(bytes([data_id & 0xFF, data_id >> 8]) + payload[:7])
            out.append({
                "id": frame_id,
                "name": msg.name,
                "signals": {k: float(v) for k, v in numeric.items()},
                "choices": choices,
                "crc_ok": crc == numeric["Crc"],
            })
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
