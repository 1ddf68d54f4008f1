#!/usr/bin/env python3
"""Drive the native headway ECU through a short scenario over a socketcand
bus with python-can and cantools only: the path an outside test bench uses.

Usage: drive_native_ecu.py PORT DBC CYCLES

The bus: `hil-sim bus serve --listen 127.0.0.1:PORT`; the ECU on it:
`hil-sim ecu --bus socketcand://127.0.0.1:PORT/vcan0 --bus-clock lockstep`.
Each cycle k sends RadarTarget and EgoMotion (signals encoded by cantools
from headway.dbc, alive counter k mod 16, CRC-8/SAE-J1850 over the
E2EDataId and bytes 0..6 computed here) and waits for the AccelCommand
answering them. Prints one JSON object per cycle:
{"k": k, "sent": ["110#...", "111#..."], "command": "100#...",
 "accel": m/s^2, "mode": int, "crc_ok": bool}.
"""
import json
import sys

import can
import cantools


def crc8_sae_j1850(data: bytes) -> int:
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def protect(db, name: str, counter: int, signals: dict) -> can.Message:
    msg = db.get_message_by_name(name)
    values = dict(signals, Counter=counter % 16, Crc=0)
    payload = bytearray(msg.encode(values, strict=True, scaling=True))
    data_id = msg.dbc.attributes["E2EDataId"].value
    payload[7] = crc8_sae_j1850(bytes([data_id & 0xFF, data_id >> 8]) + bytes(payload[:7]))
    return can.Message(arbitration_id=msg.frame_id, data=bytes(payload), is_extended_id=False)


def main() -> int:
    port, dbc, cycles = int(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    db = cantools.database.load_file(dbc, strict=True)
    cmd_msg = db.get_message_by_name("AccelCommand")
    bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="vcan0")
    try:
        for k in range(cycles):
            gap = 35.0 - 0.2 * k
            radar = protect(db, "RadarTarget", k, {"Gap": round(gap, 2), "RelSpeed": -2.0, "TargetStatus": 1})
            ego = protect(db, "EgoMotion", k, {"EgoSpeed": 15.0, "EgoAccel": 0.0, "TimeGap": 1.5, "Engage": 1})
            bus.send(radar)
            bus.send(ego)
            while True:
                msg = bus.recv(5.0)
                if msg is None:
                    print(f"cycle {k}: no AccelCommand within 5 s", file=sys.stderr)
                    return 1
                if msg.arbitration_id == cmd_msg.frame_id:
                    break
            data = bytes(msg.data)
            sig = cmd_msg.decode(data, decode_choices=False)
            data_id = cmd_msg.dbc.attributes["E2EDataId"].value
            crc_ok = crc8_sae_j1850(bytes([data_id & 0xFF, data_id >> 8]) + data[:7]) == data[7]
            print(json.dumps({
                "k": k,
                "sent": [f"{m.arbitration_id:03X}#{bytes(m.data).hex().upper()}" for m in (radar, ego)],
                "command": f"{msg.arbitration_id:03X}#{data.hex().upper()}",
                "accel": float(sig["AccelCmd"]), "mode": int(sig["Mode"]), "crc_ok": crc_ok,
            }), flush=True)
    finally:
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
