#!/usr/bin/env python3
"""python-can's `socketcand` interface as a peer on a socketcand bus.

Usage: socketcand_peer.py PORT SEND RECV

Connects `can.Bus(interface="socketcand", host="127.0.0.1", port=PORT,
channel="vcan0")` (python-can 4.6 checks the `< hi >` / `< ok >` replies
exactly), prints {"ready": true}, then waits for a line on stdin (so the
other side can be ready too), sends the frames listed in SEND (a
comma-separated list of `ID#HEXDATA`, may be empty), receives RECV frames
(5 s timeout each) and prints one JSON object per frame:
{"id": int, "data": "hex", "extended": bool, "t": server time stamp}.
"""
import json
import sys

import can


def main() -> int:
    port, send, count = int(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="vcan0")
    try:
        print(json.dumps({"ready": True}), flush=True)
        sys.stdin.readline()
        for item in filter(None, send.split(",")):
            ident, data = item.split("#")
            bus.send(can.Message(arbitration_id=int(ident, 16), data=bytes.fromhex(data), is_extended_id=False))
        for _ in range(count):
            msg = bus.recv(5.0)
            if msg is None:
                print("timeout waiting for a frame", file=sys.stderr)
                return 1
            print(json.dumps({"id": msg.arbitration_id, "data": msg.data.hex(),
                              "extended": msg.is_extended_id, "t": msg.timestamp}), flush=True)
    finally:
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
