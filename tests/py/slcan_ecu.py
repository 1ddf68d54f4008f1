"""python-can's `slcan` interface against the headway ECU under QEMU.

Usage: slcan_ecu.py PORT FRAMES

Opens `socket://127.0.0.1:PORT` (pyserial URL) with python-can's slcan bus at
500 kbit/s, asks version and serial number, receives FRAMES frames and prints
one JSON object per line: {"version": [hw, sw], "serial": "..."} first, then
{"id": int, "dlc": int, "data": "hex", "t": seconds} per frame.
"""
import json
import sys
import time

import can


def main() -> int:
    port, count = int(sys.argv[1]), int(sys.argv[2])
    bus = can.Bus(
        interface="slcan",
        channel=f"socket://127.0.0.1:{port}",
        bitrate=500000,
        sleep_after_open=0,
    )
    try:
        hw, sw = bus.get_version(timeout=5)
        serial = bus.get_serial_number(timeout=5)
        print(json.dumps({"version": [hw, sw], "serial": serial}), flush=True)
        t0 = time.monotonic()
        got = 0
        while got < count:
            msg = bus.recv(timeout=5)
            if msg is None:
                print(json.dumps({"error": "no frame within 5 s"}), flush=True)
                return 1
            print(
                json.dumps(
                    {
                        "id": msg.arbitration_id,
                        "dlc": msg.dlc,
                        "data": bytes(msg.data).hex(),
                        "extended": msg.is_extended_id,
                        "t": time.monotonic() - t0,
                    }
                ),
                flush=True,
            )
            got += 1
    finally:
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
