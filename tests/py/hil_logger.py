#!/usr/bin/env python3
"""Join a hil-sim socketcand bus with python-can, log it to .asc and .blf,
and decode the logs with cantools.

Usage: hil_logger.py log PORT ASC BLF IDLE_S
       hil_logger.py decode DBC ASC BLF
       hil_logger.py decode-candump DBC LOG

log: connects `can.Bus(interface="socketcand", ...)` to 127.0.0.1:PORT,
channel vcan0, and writes every frame to ASC (can.ASCWriter) and BLF
(can.BLFWriter) until no frame came for IDLE_S seconds after the first one
(or 600 s passed); prints {"frames": N}.

decode: reads both logs back (can.ASCReader, can.BLFReader), decodes every
frame with cantools and headway.dbc, prints {"asc": [...], "blf": [...]}
where each item is {"id": int, "name": str, "signals": {name: value}}.

decode-candump: the same for a candump log (`(SEC.USEC) vcan0 110#...`, as
`candump -l` writes and hil-sim's bus.log is) read with
can.CanutilsLogReader: prints {"log": [...], "channels": [...]}.
"""
import json
import sys
import time

import can
import cantools


def log(port: int, asc: str, blf: str, idle_s: float) -> int:
    bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="vcan0")
    writers = [can.ASCWriter(asc), can.BLFWriter(blf)]
    n = 0
    last = None
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < 600:
            msg = bus.recv(0.2)
            now = time.monotonic()
            if msg is None:
                if last is not None and now - last > idle_s:
                    break
                continue
            last = now
            n += 1
            for w in writers:
                w.on_message_received(msg)
    finally:
        for w in writers:
            w.stop()
        bus.shutdown()
    print(json.dumps({"frames": n}), flush=True)
    return 0


def decode_messages(db, reader) -> list:
    items = []
    for msg in reader:
        if msg.is_error_frame or msg.is_remote_frame:
            continue
        try:
            m = db.get_message_by_frame_id(msg.arbitration_id)
        except KeyError:
            items.append({"id": msg.arbitration_id, "name": None, "signals": {}})
            continue
        sig = m.decode(bytes(msg.data), decode_choices=False, scaling=True)
        items.append({"id": msg.arbitration_id, "name": m.name,
                      "signals": {k: float(v) for k, v in sig.items()}})
    return items


def decode(dbc: str, asc: str, blf: str) -> int:
    db = cantools.database.load_file(dbc, strict=True)
    out = {}
    for key, reader in (("asc", can.ASCReader(asc)), ("blf", can.BLFReader(blf))):
        out[key] = decode_messages(db, reader)
    print(json.dumps(out))
    return 0


def decode_candump(dbc: str, log: str) -> int:
    db = cantools.database.load_file(dbc, strict=True)
    msgs = list(can.CanutilsLogReader(log))
    channels = sorted({str(m.channel) for m in msgs})
    print(json.dumps({"log": decode_messages(db, msgs), "channels": channels}))
    return 0


def main() -> int:
    if len(sys.argv) == 6 and sys.argv[1] == "log":
        return log(int(sys.argv[2]), sys.argv[3], sys.argv[4], float(sys.argv[5]))
    if len(sys.argv) == 5 and sys.argv[1] == "decode":
        return decode(sys.argv[2], sys.argv[3], sys.argv[4])
    if len(sys.argv) == 4 and sys.argv[1] == "decode-candump":
        return decode_candump(sys.argv[2], sys.argv[3])
    print(__doc__, file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
